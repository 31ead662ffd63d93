#!/usr/bin/env python3
"""Chamfer of a reconstruction after removing what no image can tell: where the whole rig sits.

A refined rig keeps the given cameras' similarity frame (their centres' mean position, scale and
orientation). With a miscalibrated rig that frame is off by the mean of the cameras' errors, and
the whole mesh with it. This moves WORK/coarse.ply and WORK/mesh.ply by the similarity that best
aligns WORK/cameras_refined.json's centres with CAPTURE/gt/cameras_true.json's (Umeyama) and
evaluates them against CAPTURE/gt/mesh.ply.

Usage: PYTHONPATH=build/python python3 scripts/gauge_aligned_chamfer.py WORK CAPTURE [--cli BIN]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

import diffustereo as ds


def similarity(src, dst):
    """s, R, t minimising |s R src + t - dst|^2 (rows are points)."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    u, sv, vt = np.linalg.svd(b.T @ a / len(src))
    d = np.eye(3)
    if np.linalg.det(u @ vt) < 0:
        d[2, 2] = -1
    r = u @ d @ vt
    s = np.trace(np.diag(sv) @ d) / (a ** 2).sum(1).mean()
    return s, r, md - s * r @ ms


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('work')
    p.add_argument('capture')
    p.add_argument('--cli', default='build/bin/diffustereo')
    a = p.parse_args()
    est = np.array([c.center for c in ds.read_cameras(os.path.join(a.work, 'cameras_refined.json'))])
    tru = np.array([c.center for c in ds.read_cameras(os.path.join(a.capture, 'gt', 'cameras_true.json'))])
    if len(est) != len(tru):
        sys.exit(f'{a.work}: {len(est)} refined cameras, {len(tru)} true ones')
    s, r, t = similarity(est, tru)
    moved = s * est @ r.T + t
    out = {'centre_shift_mm': 1e3 * float(np.linalg.norm((moved - est).mean(0))),
           'scale': float(s)}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ('coarse', 'mesh'):
            path = os.path.join(a.work, name + '.ply')
            if not os.path.exists(path):
                continue
            m = ds.Mesh.load(path)
            m.vertices = s * np.asarray(m.vertices) @ r.T + t
            aligned = os.path.join(tmp, name + '.ply')
            m.save(aligned)
            report = os.path.join(tmp, name + '.json')
            subprocess.run([a.cli, 'eval-mesh', aligned, os.path.join(a.capture, 'gt', 'mesh.ply'),
                            '--json', report], check=True, capture_output=True)
            out[name + '_chamfer_mm'] = json.load(open(report))['chamfer_mm']
    print(json.dumps(out))


if __name__ == '__main__':
    main()
