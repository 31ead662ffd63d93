"""Cost of moving arrays between numpy and the library (the Python API).

    PYTHONPATH=build/python python3 bench/python_transfer.py [--size 1024]

Prints, per operation, the median and the spread of 15 runs:
8 RGB images and masks in (Capture.from_arrays: one copy each, RGB->BGR),
one mask out of a capture (the capture's copy, handed out as a view), and
a depth map in and out (one copy in, a view out: what the stages' depth
maps cost).
"""

import argparse
import statistics
import time

import numpy as np

import diffustereo as ds


def timed(fn, runs=15):
    seconds = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        seconds.append(time.perf_counter() - start)
    return statistics.median(seconds), min(seconds), max(seconds)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--views", type=int, default=8)
    args = parser.parse_args()
    n, s = args.views, args.size
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (s, s, 3), dtype=np.uint8) for _ in range(n)]
    masks = [np.zeros((s, s), np.uint8) for _ in range(n)]
    K = np.array([[1.2 * s, 0, (s - 1) / 2], [0, 1.2 * s, (s - 1) / 2], [0, 0, 1]])
    cameras = []
    for i in range(n):
        a = 2 * np.pi * i / n
        R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
        cameras.append(ds.Camera(f"cam{i:02d}", s, s, K, R, np.array([0, 0, 3.0])))
    depth = rng.uniform(2, 3, (s, s)).astype(np.float32)

    held = ds.Capture.from_arrays(images, masks, cameras)
    rows = [
        (f"{n} x {s}^2 images + masks in", lambda: ds.Capture.from_arrays(images, masks, cameras)),
        (f"one {s}^2 mask out (copy + view)", lambda: held.mask(0)),
        (f"one {s}^2 depth map in and out", lambda: ds._core._float_map_round_trip(depth)),
    ]
    print(f"{'operation':<36} {'median ms':>10} {'min':>8} {'max':>8}")
    for name, fn in rows:
        med, lo, hi = timed(fn)
        print(f"{name:<36} {1e3 * med:>10.2f} {1e3 * lo:>8.2f} {1e3 * hi:>8.2f}")


if __name__ == "__main__":
    main()
