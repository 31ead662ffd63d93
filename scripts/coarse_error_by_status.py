"""Where the coarse depth is wrong, by why each pixel has or has no match.

Usage: python3 scripts/coarse_error_by_status.py CAPTURE WORKDIR [BAND_MM]
CAPTURE: a generated capture (gt/depth: the true depth per view);
WORKDIR: its `coarse` work directory (depth/: the coarse mesh's depth,
mvs/status/: the matcher's status per pixel, at the same size as the images).
Prints, per status of the person's pixels (coarse/mvs.h MatchStatus: plain,
band end, poor ZNCC, speckle, inconsistent, consistent), its share of the
person, the mean absolute error of the coarse depth (clipped at BAND_MM, 25 by
default), the share within 2 mm, between 2 mm and BAND_MM (what a search
within +-BAND_MM of the coarse depth could recover) and beyond, and its share
of the summed error. Needs numpy, tifffile and Pillow.
"""
import os
import sys

import numpy as np
import tifffile
from PIL import Image

STATUS = ["no search", "plain", "band end", "poor ZNCC", "speckle",
          "inconsistent", "consistent"]


def views(workdir):
    depth_dir = os.path.join(workdir, "depth")
    if not os.path.isdir(depth_dir):
        sys.exit(f"{depth_dir}: not found (WORKDIR is a coarse work directory)")
    names = sorted(f[:-5] for f in os.listdir(depth_dir) if f.endswith(".tiff"))
    if not names:
        sys.exit(f"{workdir}/depth: no coarse depth maps (run coarse first)")
    return names


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    cap, work = sys.argv[1], sys.argv[2]
    band_mm = float(sys.argv[3]) if len(sys.argv) == 4 else 25.0
    rows = np.zeros((len(STATUS), 5))  # pixels, error sum, <2, 2..band, >band
    for name in views(work):
        gt_path = os.path.join(cap, "gt", "depth", name + ".tiff")
        status_path = os.path.join(work, "mvs", "status", name + ".png")
        for p in (gt_path, status_path):
            if not os.path.exists(p):
                sys.exit(f"{p}: not found")
        gt = tifffile.imread(gt_path).astype(np.float64)
        coarse = tifffile.imread(
            os.path.join(work, "depth", name + ".tiff")).astype(np.float64)
        status = np.array(Image.open(status_path))
        if not (gt.shape == coarse.shape == status.shape):
            sys.exit(f"{name}: true depth {gt.shape}, coarse depth "
                     f"{coarse.shape} and status {status.shape} differ in size")
        person = (np.isfinite(gt) & (gt > 0) & np.isfinite(coarse) &
                  (coarse > 0))
        err_mm = np.abs(coarse - gt) * 1000
        for s in range(1, len(STATUS)):
            m = person & (status == s)
            e = err_mm[m]
            rows[s] += [m.sum(), np.minimum(e, band_mm).sum(), (e < 2).sum(),
                        ((e >= 2) & (e < band_mm)).sum(), (e >= band_mm).sum()]
    total_px, total_err = rows[:, 0].sum(), rows[:, 1].sum()
    if total_px == 0:
        sys.exit("no pixel of the person has both a true and a coarse depth")
    print(f"{'status':14s} {'share':>6s} {'mean mm':>8s} {'<2mm':>6s} "
          f"{'2-' + format(band_mm, 'g') + 'mm':>7s} {'beyond':>6s} "
          f"{'of error':>8s}")
    for s in range(1, len(STATUS)):
        n, err, near, mid, far = rows[s]
        if n == 0:
            continue
        print(f"{STATUS[s]:14s} {100 * n / total_px:5.1f}% {err / n:8.2f} "
              f"{100 * near / n:5.1f}% {100 * mid / n:6.1f}% "
              f"{100 * far / n:5.1f}% {100 * err / total_err:7.1f}%")


if __name__ == "__main__":
    main()
