#!/usr/bin/env bash
# The coarse stage against ground truth on the 10 evaluation people (seeds
# 1000-1009, 8 views, 1024^2), with exact cameras and with cameras.json off by
# 2 mm / 0.1 deg (--calib-noise 2,0.1): the visual hull and the coarse mesh
# (multi-view matching inside it), per person and the mean, and the coarse
# stage's time. Usage: scripts/eval_coarse.sh [OUT] [COUNT] [SEED]
# (SEED 2000: validation people, for choosing settings; EXTRA_ARGS are passed
# to `coarse`; ERROR_MESH=1 also writes coarse_error.ply.)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_coarse}
COUNT=${2:-10}
SEED=${3:-1000}
BIN=${BIN:-build/bin/diffustereo}
$BIN synth-set -q -o "$OUT/clean" --count "$COUNT" --seed "$SEED"
$BIN synth-set -q -o "$OUT/noisy" --count "$COUNT" --seed "$SEED" --calib-noise 2,0.1
for set in clean noisy; do
  for cap in "$OUT/$set"/person_*; do
    name=$(basename "$cap")
    work="$OUT/work/$set/$name"
    [ -f "$work/coarse.json" ] ||
      $BIN coarse -q "$cap" -o "$work" --no-maps ${EXTRA_ARGS:-} >/dev/null
    for mesh in hull coarse; do
      [ -f "$work/eval_$mesh.json" ] ||
        $BIN eval-mesh "$work/$mesh.ply" "$cap/gt/mesh.ply" \
          --json "$work/eval_$mesh.json" >/dev/null
    done
    if [ -n "${ERROR_MESH:-}" ] && [ ! -f "$work/coarse_error.ply" ]; then
      $BIN eval-mesh "$work/coarse.ply" "$cap/gt/mesh.ply" --samples 20000 \
        --error-mesh "$work/coarse_error.ply" >/dev/null
    fi
  done
done
python3 - "$OUT" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
keys = ["chamfer_mm", "p2s_mm", "s2p_mm", "within_1mm", "within_2mm", "within_5mm", "beyond_20mm"]
head = f"{'':22}{'Chamfer':>9}{'P2S':>8}{'S2P':>8}{'<1mm':>8}{'<2mm':>8}{'<5mm':>8}{'>20mm':>8}"
summary = {}
for s in ("clean", "noisy"):
    print(f"\n{s}: {'exact cameras' if s == 'clean' else 'calib noise 2 mm / 0.1 deg'}")
    print(head)
    rows = {"hull": [], "coarse": []}
    for work in sorted(glob.glob(f"{out}/work/{s}/person_*")):
        for mesh in rows:
            m = json.load(open(f"{work}/eval_{mesh}.json"))
            rows[mesh].append(m)
            print(f"{os.path.basename(work) + ' ' + mesh:22}" +
                  "".join(f"{m[k]:8.2f}" + ("%" if "in" in k or "beyond" in k else " ") for k in keys))
    for mesh, ms in rows.items():
        mean = {k: statistics.mean(m[k] for m in ms) for k in keys}
        summary.setdefault(s, {})[mesh] = mean
        print(f"{'mean ' + mesh:22}" +
              "".join(f"{mean[k]:8.2f}" + ("%" if "in" in k or "beyond" in k else " ") for k in keys))
secs = []
for f in glob.glob(f"{out}/work/clean/person_*/coarse.json"):
    t = json.load(open(f))["seconds"]
    secs.append(t)
if secs:
    med = {k: statistics.median(t[k] for t in secs) for k in secs[0]}
    print("\ncoarse stage (median over people, s): " +
          ", ".join(f"{k} {v:.1f}" for k, v in med.items()))
    summary["seconds_median"] = med
json.dump(summary, open(f"{out}/summary.json", "w"), indent=2)
PY
