"""Camera, Mesh, mesh files and metrics: numpy round trips with known answers."""

import numpy as np
import pytest

import diffustereo as ds


def make_camera(name="cam00"):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    angle = np.deg2rad(30)
    R = np.array([[np.cos(angle), 0, -np.sin(angle)], [0, 1, 0],
                  [np.sin(angle), 0, np.cos(angle)]])
    return ds.Camera(name, 640, 480, K, R, np.array([0.1, -0.2, 3.0]))


def test_camera_projects_and_unprojects_in_the_opencv_convention():
    cam = make_camera()
    points = np.array([[0.0, 0.0, 0.0], [0.3, -0.5, 0.2], [-0.4, 0.1, -0.3]])
    pixels = cam.project(points)
    # x_cam = R x + t, pixel = K x_cam / z.
    x_cam = points @ cam.R.T + cam.t
    expected = (x_cam @ cam.K.T)[:, :2] / x_cam[:, 2:3]
    np.testing.assert_allclose(pixels, expected, atol=1e-9)
    back = cam.unproject(pixels, x_cam[:, 2])
    np.testing.assert_allclose(back, points, atol=1e-9)
    np.testing.assert_allclose(cam.center, -cam.R.T @ cam.t, atol=1e-12)
    # Behind the camera: NaN, not a wrong pixel.
    behind = cam.center - 2 * cam.view_direction
    assert np.isnan(cam.project(behind[None])).all()


def test_camera_matrices_are_writable_views():
    cam = make_camera()
    cam.K[0, 0] = 600.0
    assert cam.K[0, 0] == 600.0
    cam.t = np.zeros(3)
    assert np.all(cam.t == 0)


def test_camera_with_a_non_rotation_is_refused():
    with pytest.raises(ValueError, match="cam00"):
        ds.Camera("cam00", 64, 64, np.eye(3), 2 * np.eye(3), np.zeros(3))


def plane(z=0.0, n=20):
    """A 1 m square at height z, n x n quads."""
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    vertices = np.stack([u.ravel(), v.ravel(), np.full(u.size, z)], axis=1)
    faces = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return ds.Mesh(vertices, np.array(faces, dtype=np.int64))


def test_mesh_arrays_round_trip_through_ply_and_obj(tmp_path):
    mesh = plane()
    colors = np.random.default_rng(0).integers(0, 256, (mesh.num_vertices, 3),
                                               dtype=np.uint8)
    mesh.colors = colors
    assert mesh.vertices.dtype == np.float64 and mesh.vertices.shape == (441, 3)
    assert mesh.faces.dtype == np.int32 and mesh.faces.shape == (800, 3)
    for name in ["m.ply", "m.obj"]:
        mesh.save(tmp_path / name)
        back = ds.Mesh.load(tmp_path / name)
        np.testing.assert_array_equal(back.vertices, mesh.vertices)
        np.testing.assert_array_equal(back.faces, mesh.faces)
        np.testing.assert_array_equal(back.colors, colors)
    assert mesh.surface_area == pytest.approx(1.0)


def test_mesh_vertices_are_a_view_of_the_mesh():
    mesh = plane()
    mesh.vertices[:, 2] += 0.5
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.5) and hi[2] == pytest.approx(0.5)


def test_bad_meshes_and_files_raise_value_errors_naming_them(tmp_path):
    with pytest.raises(ValueError, match=r"outside \[0, 3\)"):
        ds.Mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="missing.ply"):
        ds.Mesh.load(tmp_path / "missing.ply")
    (tmp_path / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex x\n")
    with pytest.raises(ValueError, match="broken.ply"):
        ds.Mesh.load(tmp_path / "broken.ply")


def test_eval_mesh_of_a_plane_2_mm_off_is_2_mm():
    metrics = ds.eval_mesh(plane(0.002), plane(0.0), samples=20000)
    assert metrics["chamfer_mm"] == pytest.approx(2.0, abs=1e-6)
    assert metrics["within_1mm"] == 0.0 and metrics["within_5mm"] == 100.0
    same = ds.eval_mesh(plane(), plane(), samples=20000)
    assert same["chamfer_mm"] < 1e-9


def test_render_depth_of_a_plane_2_m_ahead():
    cam = ds.Camera("c", 64, 64, np.array([[100.0, 0, 31.5], [0, 100, 31.5], [0, 0, 1]]),
                    np.eye(3), np.array([-0.5, -0.5, 0.0]))
    depth = ds.render_depth(plane(2.0), cam)
    assert depth.shape == (64, 64) and depth.dtype == np.float32
    # The 1 m square covers +-25 px around the centre at 2 m.
    assert depth[32, 32] == pytest.approx(2.0, abs=1e-5)
    assert depth[0, 0] == 0 and (depth > 0).sum() == pytest.approx(50 * 50, rel=0.05)


def test_float_maps_cross_unchanged_and_nan_is_refused():
    depth = np.random.default_rng(1).uniform(1, 3, (48, 64)).astype(np.float32)
    np.testing.assert_array_equal(ds._core._float_map_round_trip(depth), depth)
    # float64 is converted; other shapes and NaN are errors naming the map.
    np.testing.assert_allclose(ds._core._float_map_round_trip(depth.astype(np.float64)),
                               depth)
    with pytest.raises(ValueError, match=r"map: shape \(48 x 64 x 1\) is not H x W"):
        ds._core._float_map_round_trip(depth[:, :, None])
    depth[3, 4] = np.nan
    with pytest.raises(ValueError, match="map: NaN"):
        ds._core._float_map_round_trip(depth)


def test_eval_rig_names_a_turned_camera_after_a_similarity(tmp_path):
    truth = [make_camera(f"cam{i}") for i in range(4)]
    for i, cam in enumerate(truth):  # spread the centres
        cam.t = cam.t + np.array([0.5 * i, 0.2 * (i % 2), 0.1 * i])
    # The same rig scaled by 2 (a similarity: no error) ...
    estimated = [ds.Camera(c.name, c.width, c.height, c.K, c.R, 2 * c.t) for c in truth]
    same = ds.eval_rig(estimated, truth)
    assert same["scale"] == pytest.approx(0.5) and same["max_rotation_deg"] < 1e-9
    # ... and camera 2 turned by 0.3 degrees about its centre.
    cam = estimated[2]
    center = cam.center
    a = np.deg2rad(0.3)
    turn = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    cam.R = turn @ cam.R
    cam.t = -cam.R @ center
    ds.write_cameras(estimated, tmp_path / "estimated.json")
    errors = ds.eval_rig(tmp_path / "estimated.json", truth)
    assert [c["name"] for c in errors["cameras"]] == ["cam0", "cam1", "cam2", "cam3"]
    assert errors["cameras"][2]["rotation_deg"] == pytest.approx(0.3, abs=1e-9)
    assert errors["mean_center_mm"] < 1e-6
