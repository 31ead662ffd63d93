"""diffustereo: multi-view human reconstruction from ~8 calibrated photos.

The library from Python, numpy in and out. Stages run in C++ with the GIL
released; Ctrl-C stops them at their next safe point (KeyboardInterrupt);
bad input raises ValueError with the library's message, a bug RuntimeError.

    import diffustereo as ds
    cap = ds.synth("out/person", seed=1, resolution=512)
    result = ds.reconstruct(cap, "out/recon", method="classical")
    print(result.metrics["mesh"]["chamfer_mm"])

Options are keyword arguments named as the C++ option structs' fields
(``ds.CoarseOptions()`` etc. list them); nested ones take an options object
or a dict: ``ds.reconstruct(cap, out, fuse={"poisson_depth": 10})``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union

import numpy as _np  # noqa: F401  (the arrays the core hands out)

from . import _core
from ._core import (  # noqa: F401
    BodyFitOptions,
    BodyFitResult,
    BodyPriorOptions,
    Camera,
    Capture,
    ClassicalOptions,
    ClothedBodyOptions,
    CoarseOptions,
    CoarseResult,
    DepthPointsOptions,
    FuseOptions,
    InferenceOptions,
    MannequinOptions,
    Mesh,
    MeshEvalOptions,
    MvsOptions,
    NonRigidIcpOptions,
    PersonOptions,
    PhotoGateOptions,
    ReconstructOptions,
    ReconstructResult,
    RigRefinementOptions,
    SgmOptions,
    StereoEvalOptions,
    StereoOptions,
    StereoResult,
    SynthOptions,
    VisualHullOptions,
    color_by_error,
    eval_mesh,
    read_cameras,
    write_cameras,
    render_depth,
    set_log_level,
)

__version__ = "0.1.0"

PathLike = Union[str, "os.PathLike[str]"]
Progress = Union[None, str, Callable[[str, Optional[float]], Any]]

_OPTION_CLASSES = (
    BodyFitOptions, BodyPriorOptions, ClassicalOptions, ClothedBodyOptions,
    CoarseOptions, DepthPointsOptions, FuseOptions, InferenceOptions,
    MannequinOptions, MeshEvalOptions, MvsOptions, NonRigidIcpOptions,
    PersonOptions, PhotoGateOptions, ReconstructOptions, RigRefinementOptions,
    SgmOptions, StereoEvalOptions, StereoOptions, SynthOptions,
    VisualHullOptions,
)


def _set_options(options: Any, values: dict) -> Any:
    """Sets fields of `options` from `values`; dicts fill nested options."""
    cls = type(options)
    for name, value in values.items():
        if name not in cls._fields:
            raise TypeError(
                f"{cls.__name__} has no option '{name}' "
                f"(it has: {', '.join(cls._fields)})")
        current = getattr(options, name)
        if isinstance(current, _OPTION_CLASSES) and isinstance(value, dict):
            nested = current.copy()
            _set_options(nested, value)
            value = nested
        elif isinstance(value, os.PathLike):
            value = os.fspath(value)
        try:
            setattr(options, name, value)
        except TypeError as e:
            raise TypeError(f"{cls.__name__}.{name}: {e}") from None
    return options


def _options(cls: type, options: Any, values: dict) -> Any:
    if options is None:
        out = cls()
    elif isinstance(options, cls):
        out = options.copy()
    else:
        raise TypeError(f"options must be {cls.__name__}, not "
                        f"{type(options).__name__}")
    return _set_options(out, values)


def _add_keyword_init(cls: type) -> None:
    core_init = cls.__init__

    def __init__(self, **values: Any) -> None:
        core_init(self)
        _set_options(self, values)

    def to_dict(self) -> dict:
        out = {}
        for name in cls._fields:
            value = getattr(self, name)
            out[name] = value.to_dict() if isinstance(value, _OPTION_CLASSES) else value
        return out

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={getattr(self, k)!r}" for k in cls._fields)
        return f"{cls.__name__}({fields})"

    def __eq__(self, other: Any) -> bool:
        return type(other) is cls and to_dict(self) == to_dict(other)

    __init__.__doc__ = (cls.__doc__ or "") + "\n\nFields: " + ", ".join(cls._fields)
    cls.__init__ = __init__
    cls.to_dict = to_dict
    cls.__repr__ = __repr__
    cls.__eq__ = __eq__
    cls.__hash__ = None


for _cls in _OPTION_CLASSES:
    _add_keyword_init(_cls)


def _progress(progress: Progress) -> Optional[Callable]:
    """None: the library's own lines on stderr; "tqdm": a tqdm bar; a
    callable: progress(message, fraction or None)."""
    if progress is None or callable(progress):
        return progress
    if progress == "tqdm":
        try:
            from tqdm.auto import tqdm
        except ImportError:
            raise ImportError("progress='tqdm' needs the tqdm package "
                              "(apt install python3-tqdm)") from None
        bar = tqdm(total=100, bar_format="{l_bar}{bar}| {elapsed}<{remaining}")
        state = {"n": 0}

        def update(message: str, fraction: Optional[float]) -> None:
            bar.set_description_str(message[:60], refresh=False)
            if fraction is not None:
                n = int(round(100 * fraction))
                if n < state["n"]:  # a new stage starts again at 0
                    bar.reset(total=100)
                bar.update(n - bar.n)
                state["n"] = n
            else:
                bar.refresh()

        return update
    raise TypeError("progress must be None, 'tqdm' or a callable "
                    "(message, fraction)")


def _capture(capture: Union[Capture, PathLike]) -> Capture:
    if isinstance(capture, Capture):
        return capture
    return Capture.load(os.fspath(capture))


# ---------------------------------------------------------------- stages --


def synth(out: PathLike, options: Optional[SynthOptions] = None, *,
          progress: Progress = None, **values: Any) -> Capture:
    """Generates a synthetic capture with exact ground truth into `out` and
    returns it. Keywords are SynthOptions fields (seed, views, resolution,
    calib_noise_mm, calib_noise_deg, mannequin, backdrop, ...). The returned
    capture also has .description, .num_triangles and .true_cameras (the
    rig the images were rendered with)."""
    o = _options(SynthOptions, options, values)
    description, triangles, cameras = _core._synth(os.fspath(out), o,
                                                   _progress(progress))
    capture = Capture.load(os.fspath(out))
    capture.description = description
    capture.num_triangles = triangles
    capture.true_cameras = cameras
    return capture


def coarse(capture: Union[Capture, PathLike], workdir: PathLike,
           options: Optional[CoarseOptions] = None, *,
           progress: Progress = None, **values: Any) -> CoarseResult:
    """The coarse stage: visual hull, multi-view matching, body prior, coarse
    mesh, coarse depth per view and the pair maps, written to `workdir` (the
    CLI's `coarse`). Keywords are CoarseOptions fields."""
    o = _options(CoarseOptions, options, values)
    return _core._coarse(_capture(capture), os.fspath(workdir), o,
                         _progress(progress))


def stereo(capture: Union[Capture, PathLike], workdir: PathLike,
           options: Optional[StereoOptions] = None, *,
           progress: Progress = None, **values: Any) -> StereoResult:
    """The stereo stage over the coarse stage's `workdir`: each view refined
    against its partners (method classical by default, diffusion, nodiff or
    coarse; the learned ones with the bundled model unless model_path).
    Keywords are StereoOptions fields."""
    o = _options(StereoOptions, options, values)
    return _core._stereo(_capture(capture), os.fspath(workdir), o,
                         _progress(progress))


def fuse(capture: Union[Capture, PathLike], coarse: Mesh,
         depths: Optional[Sequence[Optional[Any]]] = None,
         confidences: Optional[Sequence[Optional[Any]]] = None, *,
         depth_dir: Optional[PathLike] = None,
         cameras: Optional[Sequence[Camera]] = None,
         options: Optional[FuseOptions] = None, progress: Progress = None,
         return_info: bool = False, **values: Any):
    """Fusion: depth maps (one H x W float32 per camera, None for none; or
    the depth/ and confidence/ of `depth_dir`) and the coarse mesh -> a
    watertight mesh. `cameras`: the undistorted cameras the depths obey
    (stereo(...).cameras: the refined rig when the coarse stage refined it);
    None: with depth_dir, the refined rig beside it or in its work directory
    (WORK/stereo/METHOD -> WORK/cameras_refined.json) where there is one,
    else the capture's. Keywords are FuseOptions fields. With return_info,
    returns (mesh, info)."""
    o = _options(FuseOptions, options, values)
    mesh, info = _core._fuse(
        _capture(capture), depths, confidences, coarse, o,
        None if depth_dir is None else os.fspath(depth_dir),
        None if cameras is None else list(cameras), _progress(progress))
    return (mesh, info) if return_info else mesh


def fit_body(capture: Union[Capture, PathLike], workdir: PathLike,
             options: Optional[BodyPriorOptions] = None, *,
             progress: Progress = None, **values: Any) -> BodyFitResult:
    """Fits the body model to the coarse stage's matches in `workdir` and the
    masks (the CLI's `fit-body`); writes body.json, body.ply, body.bvh and
    clothed_body.ply there. Keywords are BodyPriorOptions fields."""
    o = _options(BodyPriorOptions, options, values)
    return _core._fit_body(_capture(capture), os.fspath(workdir), o,
                           _progress(progress))


def reconstruct(capture: Union[Capture, PathLike], out: PathLike,
                options: Optional[ReconstructOptions] = None, *,
                progress: Progress = None, **values: Any) -> ReconstructResult:
    """The whole method, as the CLI's `reconstruct CAPTURE -o OUT`: coarse,
    stereo, fusion, evaluation against gt/mesh.ply when the capture has it,
    and the report. Keywords are ReconstructOptions fields."""
    o = _options(ReconstructOptions, options, values)
    return _core._reconstruct(_capture(capture), os.fspath(out), o,
                              _progress(progress))


def eval_stereo(data: Sequence[PathLike],
                options: Optional[StereoEvalOptions] = None, *,
                progress: Progress = None, **values: Any) -> dict:
    """The stereo evaluation table (the CLI's `eval-stereo`) over captures
    with ground truth, as a dict. Keywords are StereoEvalOptions fields."""
    o = _options(StereoEvalOptions, options, values)
    o.data = [os.fspath(d) for d in data]
    return _core._eval_stereo(o, _progress(progress))


def _cameras(rig: Any) -> list:
    if isinstance(rig, Capture):
        return rig.cameras
    if isinstance(rig, (str, os.PathLike)):
        return read_cameras(rig)
    return list(rig)


def eval_rig(estimated: Any, truth: Any) -> dict:
    """Pose error per camera (rotation_deg, center_mm) and their means and
    maxima, after the similarity that best aligns the estimated centres
    with the true ones (the CLI's eval-rig). Each rig is a list of cameras,
    a Capture or a cameras.json path."""
    return _core._eval_rig(_cameras(estimated), _cameras(truth))


# ------------------------------------------------------------- interop --


def _mesh_to_open3d(self: Mesh):
    """An open3d.geometry.TriangleMesh (needs the open3d package)."""
    try:
        import open3d as o3d
    except ImportError:
        raise ImportError("to_open3d needs the open3d package") from None
    out = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(_np.asarray(self.vertices)),
        o3d.utility.Vector3iVector(_np.asarray(self.faces)))
    if self.colors is not None:
        out.vertex_colors = o3d.utility.Vector3dVector(self.colors / 255.0)
    if self.normals is not None:
        out.vertex_normals = o3d.utility.Vector3dVector(self.normals)
    return out


def _mesh_to_trimesh(self: Mesh):
    """A trimesh.Trimesh (needs the trimesh package)."""
    try:
        import trimesh
    except ImportError:
        raise ImportError("to_trimesh needs the trimesh package") from None
    colors = None
    if self.colors is not None:
        colors = _np.hstack([self.colors,
                             _np.full((self.num_vertices, 1), 255, _np.uint8)])
    return trimesh.Trimesh(vertices=_np.array(self.vertices),
                           faces=_np.array(self.faces), vertex_colors=colors,
                           process=False)


Mesh.to_open3d = _mesh_to_open3d
Mesh.to_trimesh = _mesh_to_trimesh

__all__ = [
    "Camera", "Capture", "Mesh", "coarse", "stereo", "fuse", "fit_body",
    "reconstruct", "synth", "eval_mesh", "eval_rig", "render_depth", "eval_stereo", "color_by_error",
    "set_log_level", "read_cameras", "write_cameras",
] + [c.__name__ for c in _OPTION_CLASSES] + [
    "CoarseResult", "StereoResult", "BodyFitResult", "ReconstructResult"]
