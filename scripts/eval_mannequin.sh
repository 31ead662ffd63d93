#!/usr/bin/env bash
# The body prior on people that are not the body model: COUNT mannequins
# (synth --mannequin, every third in a skirt), the coarse stage with and
# without the prior, against ground truth. Usage:
# scripts/eval_mannequin.sh [OUT] [COUNT] [SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_mannequin}
COUNT=${2:-3}
SEED=${3:-1}
BIN=${BIN:-build/bin/diffustereo}
for ((i = 0; i < COUNT; i++)); do
  s=$((SEED + i)) cap="$OUT/mannequin_$((SEED + i))"
  skirt=""; [ $((i % 3)) -eq 2 ] && skirt="--skirt"
  [ -f "$cap/cameras.json" ] || $BIN synth -q --mannequin $skirt --seed $s -o "$cap"
  for mode in prior no_prior; do
    work="$OUT/work/$mode/$(basename "$cap")"
    args=""; [ $mode = no_prior ] && args="--no-body-prior"
    [ -f "$work/coarse.json" ] || $BIN coarse -q "$cap" -o "$work" --no-maps $args
    [ -f "$work/eval.json" ] ||
      $BIN eval-mesh "$work/coarse.ply" "$cap/gt/mesh.ply" --json "$work/eval.json" >/dev/null
  done
done
python3 - "$OUT" <<'PY'
import glob, json, os, sys
out = sys.argv[1]
print(f"{'':16}{'':10}{'Chamfer':>9}{'P2S':>8}{'<5mm':>8}{'>20mm':>8}  body prior")
for cap in sorted(glob.glob(f"{out}/mannequin_*")):
    for mode in ("prior", "no_prior"):
        w = f"{out}/work/{mode}/{os.path.basename(cap)}"
        e = json.load(open(f"{w}/eval.json")); b = json.load(open(f"{w}/coarse.json")).get("body_prior", {})
        note = "used" if b.get("used") else "not used: " + b.get("reason", "")
        print(f"{os.path.basename(cap):16}{mode:10}{e['chamfer_mm']:9.3f}{e['p2s_mm']:8.3f}"
              f"{e['within_5mm']:7.1f}%{e['beyond_20mm']:7.2f}%  {note}")
PY
