"""The example scripts run as a user runs them and write what they promise."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def test_reconstruct_example_writes_its_plot(tmp_path):
    pytest.importorskip("matplotlib")
    cv2 = pytest.importorskip("cv2")
    out = tmp_path / "example"
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "reconstruct.py"), str(out),
         "--resolution", "192", "--seed", "4"],
        capture_output=True, text=True, env=dict(os.environ))
    assert done.returncode == 0, done.stderr

    plot = cv2.imread(str(out / "depth_error.png"))
    assert plot is not None, "the example wrote no readable plot"
    # figsize 13 x 4.5 inches at 100 dpi (tight_layout keeps the canvas).
    assert plot.shape[:2] == (450, 1300)
    # Three panels, not a blank canvas: many distinct colours.
    assert len({tuple(p) for p in plot.reshape(-1, 3)[::7]}) > 200

    # The figure it prints is the one the reconstruction wrote.
    printed = re.search(r"final mesh: Chamfer ([0-9.]+) mm", done.stdout)
    assert printed, done.stdout
    metrics = json.loads((out / "recon" / "metrics.json").read_text())
    assert float(printed.group(1)) == pytest.approx(
        metrics["mesh"]["chamfer_mm"], abs=0.006)
