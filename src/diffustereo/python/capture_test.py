"""Captures from files and from arrays: the same views either way."""

import json

import numpy as np
import pytest

import diffustereo as ds


def test_synth_writes_a_capture_with_ground_truth(small_capture):
    cap = small_capture
    assert len(cap) == 8 and cap.names[0] == "cam00"
    image = cap.image(0)
    assert image.shape == (192, 192, 3) and image.dtype == np.uint8
    mask = cap.mask("cam03")
    assert mask.shape == (192, 192) and set(np.unique(mask)) <= {0, 255}
    depth = cap.gt_depth(0)
    assert depth.dtype == np.float32
    # The person stands about 2-3 m from the ring cameras, where its mask is.
    inside = depth[cap.mask(0) > 0]
    assert 1.0 < np.median(inside[inside > 0]) < 5.0
    assert cap.gt_mesh().num_faces > 1000
    assert cap.num_triangles > 1000 and len(cap.true_cameras) == 8


def test_images_are_rgb_like_the_files(small_capture):
    cv2 = pytest.importorskip("cv2")  # Debian python3-opencv
    bgr = cv2.imread(str(small_capture.dir / "images" / "cam00.png"))
    np.testing.assert_array_equal(small_capture.image(0), bgr[:, :, ::-1])


def test_from_arrays_holds_the_same_views(small_capture, tmp_path):
    cap = small_capture
    images = [cap.image(i) for i in range(len(cap))]
    masks = [cap.mask(i) > 0 for i in range(len(cap))]  # bool masks work
    mem = ds.Capture.from_arrays(images, masks, cap.cameras)
    assert mem.in_memory and mem.dir is None and mem.gt_mesh() is None
    for i in range(len(cap)):
        np.testing.assert_array_equal(mem.image(i), images[i])
        np.testing.assert_array_equal(mem.mask(i), cap.mask(i))
    # The capture owns its copy: changing the caller's array changes nothing.
    images[0][:] = 0
    assert mem.image(0).max() > 0
    mem.save(tmp_path / "saved")
    again = ds.Capture.load(tmp_path / "saved")
    np.testing.assert_array_equal(again.image(2), cap.image(2))
    np.testing.assert_allclose(again.cameras[2].R, cap.cameras[2].R, atol=1e-12)


def test_bad_arrays_name_the_camera_and_the_problem(small_capture):
    cap = small_capture
    images = [cap.image(i) for i in range(len(cap))]
    masks = [cap.mask(i) for i in range(len(cap))]
    with pytest.raises(ValueError, match="7 images and 8 masks for 8 cameras"):
        ds.Capture.from_arrays(images[:7], masks, cap.cameras)
    wrong = list(images)
    wrong[2] = images[2][:96]
    with pytest.raises(ValueError, match="cam02"):
        ds.Capture.from_arrays(wrong, masks, cap.cameras)
    wrong[2] = images[2].astype(np.float32)
    with pytest.raises(ValueError, match="image of cam02: dtype float32"):
        ds.Capture.from_arrays(wrong, masks, cap.cameras)
    wrong[2] = images[2][:, :, 0]
    with pytest.raises(ValueError, match="H x W x 3"):
        ds.Capture.from_arrays(wrong, masks, cap.cameras)


def test_missing_and_broken_captures_raise_value_errors(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        ds.Capture.load(tmp_path / "nowhere")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "cameras.json").write_text("{ not json")
    with pytest.raises(ValueError, match="cameras.json"):
        ds.Capture.load(tmp_path / "broken")
    (tmp_path / "nan").mkdir()
    (tmp_path / "nan" / "cameras.json").write_text(json.dumps({"cameras": []}))
    with pytest.raises(ValueError):
        ds.Capture.load(tmp_path / "nan")
