#!/usr/bin/env python3
"""Lists the functions in src/ longer than a limit (default 120 lines).

    scripts/long_functions.py [ROOT] [--limit N]

A function is a brace block opened at namespace level after a signature
(a line with a parenthesis before the brace); lambdas and blocks inside
functions count towards their function. Tests are left out.
"""
import argparse
import pathlib
import re


def strip(line):
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])*'", "''", line)
    return line.split("//")[0]


def functions(path):
    lines = path.read_text().splitlines()
    depth, namespaces, start, name = 0, [], None, None
    raw = False
    for n, line in enumerate(lines):
        if raw:  # inside a raw string literal
            if ')"' in line:
                raw = False
            continue
        if 'R"(' in line and ')"' not in line.split('R"(', 1)[1]:
            raw = True
        code = strip(line)
        for ch in code:
            if ch == "{":
                if start is None and depth == len(namespaces):
                    if re.match(r"\s*(namespace|extern)\b", code):
                        namespaces.append(depth)
                    else:
                        head = " ".join(lines[max(0, n - 8):n + 1])
                        sig = head[head.rfind(";") + 1:]
                        found = re.findall(r"([A-Za-z_~][\w:~<>]*)\s*\(", sig)
                        found = [f for f in found
                                 if f not in ("if", "for", "while", "switch")]
                        if found and not re.match(r"\s*(struct|class|enum)\b",
                                                  code):
                            start, name = n, found[0]
                depth += 1
            elif ch == "}":
                depth -= 1
                if namespaces and depth == namespaces[-1]:
                    namespaces.pop()
                elif start is not None and depth == len(namespaces):
                    yield name, start + 1, n - start + 1
                    start = None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", default=str(
        pathlib.Path(__file__).resolve().parents[1] / "src" / "diffustereo"))
    parser.add_argument("--limit", type=int, default=120)
    args = parser.parse_args()
    root = pathlib.Path(args.root)
    rows = []
    for path in sorted(root.rglob("*.cc")):
        if path.name.endswith("_test.cc"):
            continue
        for name, line, length in functions(path):
            if length > args.limit:
                rows.append((length, f"{path.relative_to(root)}:{line}", name))
    for length, where, name in sorted(rows, reverse=True):
        print(f"{length:5d}  {where:40s} {name}")


if __name__ == "__main__":
    main()
