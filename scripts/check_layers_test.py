"""The layering checker finds a planted upward include, and only that."""

import subprocess
import sys
from pathlib import Path

CHECKER = Path(__file__).with_name("check_layers.py")


def make_tree(root: Path, files: dict) -> None:
    (root / "src" / "diffustereo").mkdir(parents=True)
    (root / "src" / "diffustereo" / "CMakeLists.txt").write_text(
        "set(DIFFUSTEREO_LAYERS\n  low high)\n")
    for name, text in files.items():
        path = root / "src" / "diffustereo" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def run(root: Path):
    return subprocess.run([sys.executable, str(CHECKER), str(root)],
                          capture_output=True, text=True)


def test_downward_includes_pass(tmp_path):
    make_tree(tmp_path, {
        "low/a.h": "#pragma once\n",
        "high/b.cc": '#include "diffustereo/low/a.h"\n#include "diffustereo/high/b.h"\n',
    })
    done = run(tmp_path)
    assert done.returncode == 0 and done.stdout == ""


def test_a_planted_upward_include_fails_naming_file_and_line(tmp_path):
    make_tree(tmp_path, {
        "high/b.h": "#pragma once\n",
        "low/a_test.cc": '#include <vector>\n\n#include "diffustereo/high/b.h"\n',
    })
    done = run(tmp_path)
    assert done.returncode == 1
    assert done.stdout.strip() == (
        f"{tmp_path}/src/diffustereo/low/a_test.cc:3: module low includes high "
        "(above it in DIFFUSTEREO_LAYERS)")


def test_unlisted_modules_are_errors(tmp_path):
    make_tree(tmp_path, {"extra/c.cc": '#include "diffustereo/nowhere/d.h"\n',
                         "low/a.cc": '#include "diffustereo/nowhere/d.h"\n'})
    done = run(tmp_path)
    assert done.returncode == 1
    assert "module 'extra' is not in DIFFUSTEREO_LAYERS" in done.stdout
    assert "a.cc:1: includes unknown module 'nowhere'" in done.stdout


def test_the_source_tree_is_layered():
    done = run(Path(__file__).resolve().parent.parent)
    assert done.returncode == 0, done.stdout
