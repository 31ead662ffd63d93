#!/usr/bin/env python3
"""Chamfer of a reconstruction after removing what no image can tell: where the whole rig sits.

A refined rig keeps the given cameras' similarity frame (their centres' mean position, scale and
orientation). With a miscalibrated rig that frame is off by the mean of the cameras' errors, and
the whole mesh with it. This moves WORK/coarse.ply and WORK/mesh.ply by the similarity that best
aligns WORK/cameras_refined.json's centres with CAPTURE/gt/cameras_true.json's (eval-rig's) and
evaluates them against CAPTURE/gt/mesh.ply.

Usage: PYTHONPATH=build/python python3 scripts/gauge_aligned_chamfer.py WORK CAPTURE [--cli BIN]
"""
import argparse
import json
import os
import subprocess
import tempfile

import numpy as np

import diffustereo as ds


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('work')
    p.add_argument('capture')
    p.add_argument('--cli', default='build/bin/diffustereo')
    a = p.parse_args()
    rig = ds.eval_rig(os.path.join(a.work, 'cameras_refined.json'),
                      os.path.join(a.capture, 'gt', 'cameras_true.json'))
    true_from_est = np.array(rig['true_from_estimated'])
    est = np.array([c.center for c in ds.read_cameras(os.path.join(a.work, 'cameras_refined.json'))])
    moved = est @ true_from_est[:3, :3].T + true_from_est[:3, 3]
    out = {'centre_shift_mm': 1e3 * float(np.linalg.norm((moved - est).mean(0))),
           'scale': rig['scale']}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ('coarse', 'mesh'):
            path = os.path.join(a.work, name + '.ply')
            if not os.path.exists(path):
                continue
            m = ds.Mesh.load(path)
            m.vertices = np.asarray(m.vertices) @ true_from_est[:3, :3].T + true_from_est[:3, 3]
            aligned = os.path.join(tmp, name + '.ply')
            m.save(aligned)
            report = os.path.join(tmp, name + '.json')
            subprocess.run([a.cli, 'eval-mesh', aligned, os.path.join(a.capture, 'gt', 'mesh.ply'),
                            '--json', report], check=True, capture_output=True)
            out[name + '_chamfer_mm'] = json.load(open(report))['chamfer_mm']
    print(json.dumps(out))


if __name__ == '__main__':
    main()
