#!/usr/bin/env python3
"""Fails on an upward #include between the modules of src/diffustereo/.

The order is DIFFUSTEREO_LAYERS in src/diffustereo/CMakeLists.txt, low to
high: a file of module M may include "diffustereo/N/..." only where N is M
or listed before M. Tests (*_test.cc) obey the same rule.

    python3 scripts/check_layers.py [SOURCE_ROOT]

Prints FILE:LINE: module M includes N (above it) for each violation and
exits 1; exits 0, silent, when there is none.
"""

import re
import sys
from pathlib import Path

INCLUDE = re.compile(r'^\s*#\s*include\s+"diffustereo/([A-Za-z0-9_]+)/')


def read_layers(root: Path) -> list:
    cmake = root / "src" / "diffustereo" / "CMakeLists.txt"
    text = cmake.read_text()
    found = re.search(r"set\(DIFFUSTEREO_LAYERS\s+([^)]*)\)", text)
    if not found:
        raise SystemExit(f"{cmake}: no set(DIFFUSTEREO_LAYERS ...)")
    layers = found.group(1).split()
    if len(set(layers)) != len(layers):
        raise SystemExit(f"{cmake}: a module is listed twice in DIFFUSTEREO_LAYERS")
    return layers


def violations(root: Path) -> list:
    layers = read_layers(root)
    rank = {m: i for i, m in enumerate(layers)}
    base = root / "src" / "diffustereo"
    out = []
    for module_dir in sorted(p for p in base.iterdir() if p.is_dir()):
        module = module_dir.name
        if module not in rank:
            out.append(f"{module_dir}: module '{module}' is not in DIFFUSTEREO_LAYERS")
            continue
        for path in sorted(module_dir.rglob("*")):
            if path.suffix not in (".h", ".cc") or not path.is_file():
                continue
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                target = m.group(1)
                if target not in rank:
                    out.append(f"{path}:{number}: includes unknown module '{target}'")
                elif rank[target] > rank[module]:
                    out.append(f"{path}:{number}: module {module} includes {target} "
                               f"(above it in DIFFUSTEREO_LAYERS)")
    return out


def main() -> int:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent
    found = violations(root)
    for v in found:
        print(v)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
