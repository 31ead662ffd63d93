"""Generate a capture, reconstruct it, and plot where its depth is wrong.

    PYTHONPATH=build/python python3 examples/reconstruct.py [OUT] [--resolution N]

Writes OUT/capture (the generated person), OUT/recon (the reconstruction and
its report) and OUT/depth_error.png: for one view, the image, the final
mesh's depth error against the ground truth, and its histogram (needs
matplotlib; without it the figures are printed instead).
"""

import argparse
from pathlib import Path

import numpy as np

import diffustereo as ds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/python_example")
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--method", default="classical",
                        help="diffusion | nodiff | classical | coarse")
    args = parser.parse_args()
    out = Path(args.out)

    capture = ds.synth(out / "capture", seed=args.seed, resolution=args.resolution)
    print(f"generated {capture.description}, {len(capture)} views")
    result = ds.reconstruct(capture, out / "recon", method=args.method,
                            progress="tqdm" if _has_tqdm() else None)
    for stage in result.stages:
        print(f"  {stage['name']:<8} {stage['seconds']:6.1f} s")
    m = result.metrics["mesh"]
    print(f"final mesh: Chamfer {m['chamfer_mm']:.2f} mm, "
          f"{m['within_5mm']:.1f} % within 5 mm")

    view = 0
    camera = capture.undistorted_cameras[view]
    truth = capture.gt_depth(view)
    depth = ds.render_depth(result.mesh, camera)
    both = (truth > 0) & (depth > 0)
    error_mm = np.where(both, 1e3 * (depth - truth), np.nan)
    print(f"{camera.name}: median |depth error| "
          f"{np.nanmedian(np.abs(error_mm)):.2f} mm over {both.sum()} pixels")

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.5))
    axes[0].imshow(capture.image(view))
    axes[0].set_title(f"{camera.name}: input")
    shown = axes[1].imshow(error_mm, cmap="coolwarm", vmin=-10, vmax=10)
    axes[1].set_title("final depth - true depth (mm)")
    fig.colorbar(shown, ax=axes[1], fraction=0.046)
    axes[2].hist(error_mm[both], bins=100, range=(-20, 20))
    axes[2].set_xlabel("depth error (mm)")
    axes[2].set_title(f"Chamfer {m['chamfer_mm']:.2f} mm")
    for ax in axes[:2]:
        ax.axis("off")
    fig.tight_layout()
    path = out / "depth_error.png"
    fig.savefig(path, dpi=100)
    print(f"plot: {path}")


def _has_tqdm() -> bool:
    try:
        import tqdm  # noqa: F401
        return True
    except ImportError:
        return False


if __name__ == "__main__":
    main()
