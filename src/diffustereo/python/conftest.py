"""Shared fixtures: one small synthetic capture per test session."""

import os
import shutil
import subprocess

import pytest

import diffustereo as ds


@pytest.fixture(scope="session")
def small_capture(tmp_path_factory):
    """8 views of a generated person at 192 px, with ground truth: enough
    for the matcher to decide about a quarter of the pixels."""
    out = tmp_path_factory.mktemp("capture") / "person"
    return ds.synth(out, seed=4, views=8, resolution=192,
                    person={"subdivisions": 1})


@pytest.fixture(scope="session")
def cli():
    """The diffustereo executable of the same build."""
    path = os.environ.get("DIFFUSTEREO_CLI") or shutil.which("diffustereo")
    if not path:
        pytest.skip("DIFFUSTEREO_CLI is not set")

    def run(*args):
        done = subprocess.run([path, "-q", *map(str, args)],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done.stdout

    return run
