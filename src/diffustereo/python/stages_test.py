"""Every stage from Python on a small capture, against the CLI on the same
capture: the same meshes (Poisson and the matcher are deterministic on one
thread), errors as exceptions, Ctrl-C as KeyboardInterrupt."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import diffustereo as ds


def test_stages_give_the_cli_s_meshes(small_capture, cli, tmp_path):
    cap = small_capture
    gt = cap.gt_mesh()
    lines = []
    # Without the body prior: its fit takes 10 s here and is tested below.
    coarse = ds.coarse(cap, tmp_path / "py", body={"enabled": False},
                       progress=lambda m, f: lines.append(m))
    assert lines, "the coarse stage reports progress"
    assert len(coarse.depths) == 8 and coarse.depths[0].dtype == np.float32
    assert coarse.info["method"] == "mvs"
    # The coarse depth is the coarse mesh seen from the view.
    d = coarse.depths[0]
    assert (d > 0).mean() > 0.05
    stereo = ds.stereo(cap, tmp_path / "py", method="classical")
    assert stereo.info["method"] == "classical"
    assert sum(c is not None for c in stereo.confidences) == 8
    mesh = ds.fuse(cap, coarse.mesh, depth_dir=stereo.dir)

    cli("coarse", cap.dir, "-o", tmp_path / "cli", "--no-body-prior")
    cli("stereo", cap.dir, tmp_path / "cli", "--method", "classical")
    cli("fuse", cap.dir, tmp_path / "cli", "--depth", "classical",
        "-o", tmp_path / "cli" / "mesh.ply")
    cli_coarse = ds.Mesh.load(tmp_path / "cli" / "coarse.ply")
    cli_mesh = ds.Mesh.load(tmp_path / "cli" / "mesh.ply")
    for ours, theirs in [(coarse.mesh, cli_coarse), (mesh, cli_mesh)]:
        a = ds.eval_mesh(ours, gt, samples=20000)["chamfer_mm"]
        b = ds.eval_mesh(theirs, gt, samples=20000)["chamfer_mm"]
        assert a == pytest.approx(b, rel=0.01)
    # Fusing arrays gives what fusing the files gives; the cameras the depths
    # obey are the capture's here (its rig was kept).
    assert coarse.refined_cameras is None
    assert [c.name for c in stereo.cameras] == cap.names
    again = ds.fuse(cap, coarse.mesh, stereo.depths, stereo.confidences,
                    cameras=stereo.cameras)
    assert again.num_faces == mesh.num_faces
    with pytest.raises(ValueError, match="fuse: cameras: 7 cameras"):
        ds.fuse(cap, coarse.mesh, stereo.depths, cameras=stereo.cameras[1:])
    # Without cameras, the depths of a work directory are fused with the rig
    # its coarse stage refined, when there is one: read (a broken one named).
    import json
    rig = json.loads((cap.dir / "cameras.json").read_text())
    rig["cameras"] = rig["cameras"][1:]
    refined = tmp_path / "py" / "cameras_refined.json"
    refined.write_text(json.dumps(rig))
    with pytest.raises(ValueError, match="cameras_refined.json: 7 cameras"):
        ds.fuse(cap, coarse.mesh, depth_dir=stereo.dir)
    refined.unlink()


def test_reconstruct_from_arrays_matches_the_cli(small_capture, cli, tmp_path):
    cap = small_capture
    cli("reconstruct", cap.dir, "-o", tmp_path / "cli", "--method", "classical",
        "--no-body-prior", "--no-report", "--eval-samples", "20000")
    import json
    cli_metrics = json.loads((tmp_path / "cli" / "metrics.json").read_text())

    fractions = []
    result = ds.reconstruct(cap, tmp_path / "py", method="classical", report=False,
                            body_prior=False, eval={"samples": 20000},
                            progress=lambda m, f: fractions.append(f))
    assert result.metrics["mesh"]["chamfer_mm"] == pytest.approx(
        cli_metrics["mesh"]["chamfer_mm"], rel=0.01)
    assert [s["name"] for s in result.stages] == ["coarse", "stereo", "fusion"]
    assert any(f is not None and 0 < f <= 1 for f in fractions)

    mem = ds.Capture.from_arrays([cap.image(i) for i in range(len(cap))],
                                 [cap.mask(i) for i in range(len(cap))],
                                 cap.cameras)
    from_memory = ds.reconstruct(mem, tmp_path / "mem", method="classical",
                                 body_prior=False, report=False)
    assert from_memory.metrics is None  # no ground truth in memory
    chamfer = ds.eval_mesh(from_memory.mesh, cap.gt_mesh(), samples=20000)
    assert chamfer["chamfer_mm"] == pytest.approx(
        cli_metrics["mesh"]["chamfer_mm"], rel=0.01)


def test_fit_body_on_the_coarse_matches(small_capture, tmp_path):
    ds.coarse(small_capture, tmp_path, body={"enabled": False})
    fit = ds.fit_body(small_capture, tmp_path, fit={"yaw_starts": 2})
    assert fit.body.num_faces > 1000
    assert (tmp_path / "body.json").exists()
    assert 0 <= fit.outside_share <= 1 and fit.used == (fit.reason == "")


def test_bad_stage_input_raises_value_error(small_capture, tmp_path):
    with pytest.raises(ValueError, match="nowhere"):
        ds.reconstruct(tmp_path / "nowhere", tmp_path / "out")
    with pytest.raises(ValueError, match="missing.dsm: file not found"):
        ds.stereo(small_capture, tmp_path, method="diffusion",
                  model_path=str(tmp_path / "missing.dsm"))
    # The default method (classical) uses no model: one given is refused,
    # not silently ignored.
    with pytest.raises(ValueError, match="the classical method uses no model"):
        ds.stereo(small_capture, tmp_path, model_path="my.dsm")
    with pytest.raises(ValueError, match="the classical method uses no model"):
        ds.reconstruct(small_capture, tmp_path / "out", model_path="my.dsm")
    with pytest.raises(ValueError, match="fuse: 2 depth for 8 cameras"):
        ds.fuse(small_capture, small_capture.gt_mesh(), [None, None])


def test_sigint_stops_a_stage_with_keyboard_interrupt(small_capture, tmp_path):
    python_handler = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        ds.reconstruct(small_capture, tmp_path / "a", method="classical",
                       body_prior=False, force=True)
    timer.join()
    assert time.monotonic() - started < 60
    assert not (tmp_path / "a" / "mesh.ply").exists()
    # Python's own handler is back, and the library runs again.
    assert signal.getsignal(signal.SIGINT) is python_handler
    assert ds.coarse(small_capture, tmp_path / "b",
                     method="hull").mesh.num_faces > 0


def test_an_exception_in_the_progress_callback_stops_the_stage(small_capture,
                                                               tmp_path):
    def stop(message, fraction):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        ds.reconstruct(small_capture, tmp_path, method="classical",
                       body_prior=False, progress=stop)
    assert not (tmp_path / "mesh.ply").exists()


def test_the_gil_is_released_during_a_stage(small_capture, tmp_path):
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(1)
            time.sleep(0.01)

    thread = threading.Thread(target=count)
    thread.start()
    before = len(ticks)
    ds.coarse(small_capture, tmp_path, body={"enabled": False})
    during = len(ticks) - before
    done.set()
    thread.join()
    # Held, the counter could not run at all while the stage ran (seconds).
    assert during >= 10


def test_eval_stereo_returns_the_table_as_a_dict(tmp_path):
    ds.synth(tmp_path / "c", seed=3, views=8, resolution=128,
             extra_angles_deg=[30], person={"subdivisions": 1})
    table = ds.eval_stereo([tmp_path], methods=["coarse", "classical"])
    assert table["captures"] == 1
    rows = table["rows"]
    assert set(rows) == {"coarse", "classical"}
    for row in rows.values():
        r = row["30"]
        assert r["pixels"] == rows["coarse"]["30"]["pixels"] > 1000
        assert 0 <= r["lt_0.5"] <= r["lt_1"] <= r["lt_3"] <= 100
