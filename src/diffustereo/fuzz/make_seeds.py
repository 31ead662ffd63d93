#!/usr/bin/env python3
"""Writes the seed corpus of the fuzz targets (corpus/<target>/).

ok_* seeds are valid files the parser must accept, bad_* broken ones it must
refuse with an Error; fuzz_targets_test checks both. Small on purpose: the
fuzzer mutates them. Run from anywhere: python3 make_seeds.py
"""
import json
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
SEP = b"\n=====\n"  # kFuzzFileSeparator


def put(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def ring_cameras(n=3, size=(32, 24)):
    cams = []
    for i in range(n):
        a = 2 * math.pi * i / n
        # Looking at the origin from radius 2 on the x-z ring, y down.
        c = (2 * math.sin(a), 0.0, -2 * math.cos(a))
        z = [-c[0] / 2, 0.0, -c[2] / 2]
        y = [0.0, 1.0, 0.0]
        x = [y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2],
             y[0] * z[1] - y[1] * z[0]]
        R = [x, y, z]
        t = [-sum(R[r][k] * c[k] for k in range(3)) for r in range(3)]
        cams.append({"name": "cam%02d" % i, "width": size[0],
                     "height": size[1],
                     "K": [[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]],
                     "R": R, "t": t})
    return cams


# cameras.json
cams = ring_cameras()
put("cameras_json", "ok_ring3.json", json.dumps({"cameras": cams}))
dist = ring_cameras(2)
dist[0]["dist"] = [-0.1, 0.01, 0.001, -0.002, 0.0]
put("cameras_json", "ok_distortion.json", json.dumps({"cameras": dist}))
put("cameras_json", "bad_truncated.json",
    json.dumps({"cameras": cams})[:150])
skew = ring_cameras(2)
skew[1]["R"][1][1] = 1.5
put("cameras_json", "bad_not_rotation.json", json.dumps({"cameras": skew}))
dup = ring_cameras(2)
dup[1]["name"] = "cam00"
put("cameras_json", "bad_duplicate_name.json", json.dumps({"cameras": dup}))

# COLMAP text: cameras.txt SEP images.txt
cameras_txt = ("# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
               "1 SIMPLE_PINHOLE 100 80 120 50 40\n"
               "2 PINHOLE 100 80 110 115 49.5 40.25\n"
               "3 SIMPLE_RADIAL 100 80 120 50 40 -0.1\n"
               "4 RADIAL 100 80 120 50 40 -0.1 0.02\n"
               "5 OPENCV 100 80 120 121 50 40 -0.1 0.02 0.001 -0.002\n")
images_txt = ("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
              "7 0.7071 0 0.7071 0 0.5 -0.25 3 1 frames/front.jpg\n"
              "\n"
              "8 1 0 0 0 1 2 3 2 side.png\n"
              "10.5 20.25 -1 30 40 17\n"
              "9 1 0 0 0 0 0 1 5 c5.png\n")
put("colmap_text", "ok_five_models.txt",
    cameras_txt.encode() + SEP + images_txt.encode())
put("colmap_text", "bad_unknown_model.txt",
    b"1 FISHEYE 100 80 120 50 40\n" + SEP + images_txt.encode())
put("colmap_text", "bad_zero_quaternion.txt",
    cameras_txt.encode() + SEP + b"1 0 0 0 0 0 0 1 1 a.png\n\n")
put("colmap_text", "bad_unknown_camera.txt",
    cameras_txt.encode() + SEP + b"1 1 0 0 0 0 0 1 9 a.png\n\n")


# .npy
def npy(descr, shape, payload, fortran=False, version=1):
    dims = ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "")
    header = "{'descr': '%s', 'fortran_order': %s, 'shape': (%s), }" % (
        descr, "True" if fortran else "False", dims)
    head_len = 10 if version == 1 else 12
    pad = 64 - (head_len + len(header) + 1) % 64
    header = header + " " * pad + "\n"
    if version == 1:
        pre = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header))
    else:
        pre = b"\x93NUMPY\x02\x00" + struct.pack("<I", len(header))
    return pre + header.encode() + payload


f32 = struct.pack("<6f", *[0.5 * i for i in range(6)])
f64 = struct.pack("<8d", *[1.0 + i for i in range(8)])
put("npy", "ok_f32_2x3.npy", npy("<f4", (2, 3), f32))
put("npy", "ok_f64_2x2x2_v2.npy", npy("<f8", (2, 2, 2), f64, version=2))
put("npy", "ok_scalar_1d.npy", npy("<f4", (1,), struct.pack("<f", 3.0)))
put("npy", "bad_truncated.npy", npy("<f4", (2, 3), f32[:12]))
put("npy", "bad_fortran.npy", npy("<f4", (2, 3), f32, fortran=True))
put("npy", "bad_int32.npy", npy("<i4", (2,), struct.pack("<2i", 1, 2)))

# PLY
ply_ascii = ("ply\nformat ascii 1.0\ncomment TextureFile tex.png\n"
             "element vertex 4\nproperty float x\nproperty float y\n"
             "property float z\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\nelement face 2\n"
             "property list uchar int vertex_indices\nend_header\n"
             "0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 9 9 9\n"
             "3 0 1 2\n3 0 2 3\n")
put("ply", "ok_ascii_colors.ply", ply_ascii)
verts = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)]


def ply_binary(endian):
    fmt = "<" if endian == "little" else ">"
    head = ("ply\nformat binary_%s_endian 1.0\nelement vertex %d\n"
            "property double x\nproperty double y\nproperty double z\n"
            "property float nx\nproperty float ny\nproperty float nz\n"
            "element face 2\nproperty list uchar int vertex_indices\n"
            "property list uchar float texcoord\nend_header\n" % (
                endian, len(verts)))
    body = b""
    for v in verts:
        body += struct.pack(fmt + "3d3f", *v, 0, 0, 1)
    body += struct.pack(fmt + "B4i", 4, 0, 1, 2, 3)  # a quad: two triangles
    body += struct.pack(fmt + "B8f", 8, 0, 0, 1, 0, 1, 1, 0, 1)
    body += struct.pack(fmt + "B3i", 3, 0, 1, 4)
    body += struct.pack(fmt + "B6f", 6, 0, 0, 1, 0, 0.5, 0.5)
    return head.encode() + body


put("ply", "ok_binary_le_quad.ply", ply_binary("little"))
put("ply", "ok_binary_be.ply", ply_binary("big"))
put("ply", "bad_index.ply", ply_ascii.replace("3 0 2 3\n", "3 0 2 7\n"))
put("ply", "bad_truncated.ply", ply_binary("little")[:-30])
put("ply", "bad_nan.ply", ply_ascii.replace("1 1 0 0 0 255", "1 nan 0 0 0 255"))

# OBJ SEP MTL
obj = ("mtllib mesh.mtl\n# a square and a triangle\nv 0 0 0\nv 1 0 0\n"
       "v 1 1 0 0.5 0.5 0.5\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
       "vn 0 0 1\ng square\nusemtl skin\nf 1/1/1 2/2/1 3/3/1 4/4/1\n"
       "o tri\nf -4//1 -3//1 -1//1\n")
mtl = "newmtl skin\nKd 0.8 0.6 0.5\nmap_Kd skin.png\n"
put("obj", "ok_square_and_triangle.obj", obj.encode() + SEP + mtl.encode())
put("obj", "ok_plain.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
put("obj", "bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
put("obj", "bad_number.obj", "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n")


# Model file (format version 1): the container only.
def fnv1a(data):
    h = 1469598103934665603
    for b in data:
        h ^= b
        h = (h * 1099511628211) % (1 << 64)
    return h


def model(tensors, payload, config=None, checksum=None):
    cfg = {"method": "diffusion", "base_channels": 12, "levels": 3,
           "global_channels": 8, "global_size": 128, "time_dim": 32, "T": 30,
           "schedule": "quadratic", "residual_scale_px": 16.0,
           "max_residual_px": 40.0, "trained_on": {}, "train_steps": 0}
    cfg.update(config or {})
    header = json.dumps({
        "format_version": 1, "config": cfg, "parameters": 6,
        "tensors": [{"name": n, "shape": s} for n, s in tensors],
        "payload_bytes": len(payload),
        "checksum_fnv1a64": checksum or "%016x" % fnv1a(payload)},
        separators=(",", ":")).encode()
    return (b"DSTEREO\x00" + struct.pack("<IQ", 1, len(header)) + header +
            payload)


weights = struct.pack("<6f", *[0.1 * i for i in range(6)])
put("model_file", "ok_two_tensors.dsm",
    model([("stem.weight", [2, 2]), ("stem.bias", [2])], weights))
put("model_file", "ok_nodiff.dsm",
    model([("w", [3, 2])], weights, {"method": "nodiff", "levels": 2}))
put("model_file", "bad_checksum.dsm",
    model([("w", [3, 2])], weights, checksum="0123456789abcdef"))
put("model_file", "bad_truncated.dsm",
    model([("w", [3, 2])], weights)[:-8])
put("model_file", "bad_shape.dsm", model([("w", [4, 2])], weights))
put("model_file", "bad_config.dsm",
    model([("w", [3, 2])], weights, {"levels": 40}))
