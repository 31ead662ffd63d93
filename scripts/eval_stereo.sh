#!/usr/bin/env bash
# The stereo table on the 10 evaluation people (seeds 1000-1009, 8 ring
# views + cameras at 20/30/45 degrees from cam00, 1024^2).
# Usage: scripts/eval_stereo.sh [OUT] [METHODS] [STEPS] [NAME]
# (writes OUT/NAME.json and .txt; NAME defaults to table_<STEPS>steps)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_stereo}
METHODS=${2:-coarse,classical,nodiff,diffusion}
STEPS=${3:-10}
NAME=${4:-table_${STEPS}steps}
BIN=build/bin/diffustereo
$BIN synth-set -q -o "$OUT/captures" --count 10 --seed 1000 --extra-angles 20,30,45
$BIN eval-stereo -q --data "$OUT/captures" --methods "$METHODS" --steps "$STEPS" \
  --json "$OUT/$NAME.json" | tee "$OUT/$NAME.txt"
