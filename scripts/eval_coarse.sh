#!/usr/bin/env bash
# The "coarse" row: visual hull vs ground truth for the 10 evaluation people
# (seeds 1000-1009, 8 views, 1024^2). Usage: scripts/eval_coarse.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_coarse}
BIN=build/bin/diffustereo
$BIN synth-set -q -o "$OUT/captures" --count 10 --seed 1000
printf "%-12s %10s %8s %8s %7s %7s %7s\n" person chamfer_mm p2s_mm s2p_mm "<1mm" "<2mm" "<5mm"
for dir in "$OUT"/captures/person_*; do
  name=$(basename "$dir")
  [ -f "$OUT/work/$name/coarse.json" ] ||
    $BIN coarse -q "$dir" -o "$OUT/work/$name" --no-maps >/dev/null
  $BIN eval-mesh "$OUT/work/$name/coarse.ply" "$dir/gt/mesh.ply" \
    --json "$OUT/work/$name/eval.json" >/dev/null
  python3 - "$name" "$OUT/work/$name/eval.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[2]))
print(f"{sys.argv[1]:<12} {m['chamfer_mm']:10.3f} {m['p2s_mm']:8.3f} {m['s2p_mm']:8.3f} "
      f"{m['within_1mm']:6.1f}% {m['within_2mm']:6.1f}% {m['within_5mm']:6.1f}%")
PY
done | tee "$OUT/rows.txt"
python3 - "$OUT/rows.txt" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1])]
cols = list(zip(*[[float(x.rstrip('%')) for x in r[1:]] for r in rows]))
mean = [sum(c) / len(c) for c in cols]
print(f"{'mean':<12} {mean[0]:10.3f} {mean[1]:8.3f} {mean[2]:8.3f} {mean[3]:6.1f}% {mean[4]:6.1f}% {mean[5]:6.1f}%")
PY
