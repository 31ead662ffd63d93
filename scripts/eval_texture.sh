#!/usr/bin/env bash
# Texture fidelity on held-out views (issue 30): one generated person with
# two extra cameras, reconstructed and textured without them, rendered into
# them (unlit) and compared with their photos inside the mask:
#   - the textured mesh, full and decimated to 100 k faces,
#   - the mesh with fusion's vertex colours,
#   - the mesh with vertex colours from the same photos, full and decimated
#     to 100 k faces;
# then the texturing time of a ~200 k-face mesh at 8 x RES^2 (median of 3).
# Usage: scripts/eval_texture.sh [OUT=out/eval_texture] [SEED=1000] [RES=1024]
#        [METHOD=diffusion] (BIN=build/bin/diffustereo)
set -euo pipefail
OUT=${1:-out/eval_texture}
SEED=${2:-1000}
RES=${3:-1024}
METHOD=${4:-diffusion}
BIN=${BIN:-build/bin/diffustereo}
PY=/usr/bin/python3
mkdir -p "$OUT"
cap="$OUT/capture" ring="$OUT/ring" rec="$OUT/reconstruction_$METHOD"

[ -f "$cap/cameras.json" ] ||
  "$BIN" -q synth --seed "$SEED" --views 8 --resolution "$RES" \
    --extra-angles 20,30 -o "$cap"
# The ring alone: reconstruct must not see the held-out cameras either.
if [ ! -f "$ring/cameras.json" ]; then
  mkdir -p "$ring/images" "$ring/masks"
  "$PY" - "$cap" "$ring" <<'PYEOF'
import json, os, sys
cap, ring = sys.argv[1], sys.argv[2]
rig = json.load(open(os.path.join(cap, "cameras.json")))
keep = lambda name: not name.startswith("extra")
if isinstance(rig, dict) and "cameras" in rig:
    rig["cameras"] = [c for c in rig["cameras"] if keep(c["name"])]
    names = [c["name"] for c in rig["cameras"]]
else:
    rig = {k: v for k, v in rig.items() if keep(k)}
    names = list(rig)
for n in names:
    for d in ("images", "masks"):
        os.symlink(os.path.abspath(os.path.join(cap, d, n + ".png")),
                   os.path.join(ring, d, n + ".png"))
os.symlink(os.path.abspath(os.path.join(cap, "gt")), os.path.join(ring, "gt"))
json.dump(rig, open(os.path.join(ring, "cameras.json"), "w"), indent=2)
PYEOF
fi
[ -f "$rec/mesh.ply" ] ||
  "$BIN" -q reconstruct "$ring" -o "$rec" --method "$METHOD" --no-report \
    --eval-samples 100000
held=extra20,extra30
"$BIN" -q texture "$cap" "$rec/mesh.ply" -o "$OUT/textured_full" \
  --exclude-views "$held"
"$BIN" -q texture "$cap" "$rec/mesh.ply" -o "$OUT/textured_100k" \
  --exclude-views "$held" --texture-faces 100000
echo "== held-out PSNR inside the mask (dB) =="
# The textured meshes, and the mesh with the colours fusion gave it (renders
# named 0_, 1_, 2_<stem>_<view>.png: both textured meshes share a stem).
"$BIN" -q eval-texture "$cap" "$OUT/textured_full/mesh_textured.obj" \
  "$OUT/textured_100k/mesh_textured.obj" "$rec/mesh.ply" --views "$held" \
  --json "$OUT/psnr_textured.json" --renders "$OUT/renders"
# Vertex colours from the same 8 photos (ColorVerticesFromViews), full and
# on the mesh decimated to 100 k faces: the baselines of the issue.
"$BIN" -q eval-texture "$cap" "$rec/mesh.ply" --views "$held" --recolor \
  --json "$OUT/psnr_colors_full.json" --renders "$OUT/renders_colors"
"$BIN" -q eval-texture "$cap" "$rec/mesh.ply" --views "$held" --recolor \
  --decimate 100000 --json "$OUT/psnr_colors_100k.json"
echo "== texturing time, ~200 k faces, 8 views (3 runs) =="
# The decimated mesh once, then textured as it is (no decimation in the time).
"$BIN" -q texture "$cap" "$rec/mesh.ply" -o "$OUT/decimated_200k" \
  --exclude-views "$held" --texture-faces 200000 >/dev/null
for i in 1 2 3; do
  /usr/bin/time -f "%e s wall, %M KiB peak" "$BIN" -q texture "$cap" \
    "$OUT/decimated_200k/mesh_textured.obj" -o "$OUT/textured_200k" \
    --exclude-views "$held" >/dev/null
  "$PY" -c "import json,sys; j=json.load(open(sys.argv[1])); print(j['faces'], 'faces', j['seconds'])" \
    "$OUT/textured_200k/texture.json"
done
