#!/usr/bin/env bash
# The mesh table: the 10 evaluation people (seeds 1000-1009, 8 views,
# 1024^2), exact cameras and cameras.json off by 2 mm / 0.1 deg
# (--calib-noise 2,0.1), for
#   (a) the visual hull and the coarse mesh (matching inside it),
#   (b) fusion of the ground-truth depths (this stage's upper bound),
#   (c) fusion of the refined depths (bundled diffusion model),
# (b) and (c) with and without non-rigid ICP. Also the reconstruct timings.
# Usage: scripts/eval_mesh.sh [OUT] [STEPS] [COUNT] [PHASE]
# PHASE: all (default) | gt (rows a, b: no model needed) | refined | table
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_mesh}
STEPS=${2:-10}
COUNT=${3:-10}
PHASE=${4:-all}
BIN=build/bin/diffustereo
$BIN synth-set -q -o "$OUT/clean" --count "$COUNT" --seed 1000
$BIN synth-set -q -o "$OUT/noisy" --count "$COUNT" --seed 1000 --calib-noise 2,0.1
for set in clean noisy; do
  for cap in "$OUT/$set"/person_*; do
    [ "$PHASE" = table ] && break
    name=$(basename "$cap")
    run="$OUT/runs/$set/$name"
    echo "== $set/$name" >&2
    mkdir -p "$run"
    if [ "$PHASE" = all ] || [ "$PHASE" = gt ]; then
      [ -f "$run/work/coarse.json" ] ||
        $BIN coarse "$cap" -o "$run/work" >"$run.coarse.log" 2>&1
      cp "$run/work/coarse.ply" "$run/coarse.ply"
      [ -f "$run/work/hull.ply" ] && cp "$run/work/hull.ply" "$run/hull.ply"
      [ -f "$run/gt_icp.ply" ] ||
        $BIN fuse "$cap" "$run/work" --depth gt -o "$run/gt_icp.ply" >>"$run.gt.log" 2>&1
      [ -f "$run/gt_noicp.ply" ] ||
        $BIN fuse "$cap" "$run/work" --depth gt -o "$run/gt_noicp.ply" --no-icp >>"$run.gt.log" 2>&1
    fi
    if [ "$PHASE" = all ] || [ "$PHASE" = refined ]; then
      $BIN reconstruct "$cap" -o "$run" --method diffusion --steps "$STEPS" --no-report >"$run.log" 2>&1
      [ -f "$run/mesh_noicp.ply" ] && [ "$run/mesh_noicp.ply" -nt "$run/mesh.ply" ] ||
        $BIN fuse "$cap" "$run/work" --depth diffusion -o "$run/mesh_noicp.ply" --no-icp >>"$run.log" 2>&1
    fi
    for mesh in hull coarse gt_icp gt_noicp mesh mesh_noicp; do
      [ -f "$run/$mesh.ply" ] || continue
      [ -f "$run/eval_$mesh.json" ] && [ "$run/eval_$mesh.json" -nt "$run/$mesh.ply" ] ||
        $BIN eval-mesh "$run/$mesh.ply" "$cap/gt/mesh.ply" --json "$run/eval_$mesh.json" >/dev/null
    done
  done
done
python3 - "$OUT" "$STEPS" <<'PY'
import glob, json, os, statistics, sys
out, steps = sys.argv[1], sys.argv[2]
rows = [("hull", "(a) visual hull"),
        ("coarse", "(a) coarse: matching in the hull"),
        ("gt_noicp", "(b) GT depths, no ICP"),
        ("gt_icp", "(b) GT depths, ICP"),
        ("mesh_noicp", f"(c) refined ({steps} steps), no ICP"),
        ("mesh", f"(c) refined ({steps} steps), ICP")]
keys = ["chamfer_mm", "p2s_mm", "within_1mm", "within_2mm", "within_5mm"]
table = {}
for s in ("clean", "noisy"):
    for key, _ in rows:
        files = sorted(glob.glob(f"{out}/runs/{s}/person_*/eval_{key}.json"))
        ms = [json.load(open(f)) for f in files]
        if ms:
            table.setdefault(key, {})[s] = {k: statistics.mean(m[k] for m in ms) for k in keys}
            table[key][s]["people"] = len(ms)
head = f"{'':34}" + "".join(f"{'Chamfer':>9}{'P2S':>7}{'<1mm':>7}{'<2mm':>7}{'<5mm':>7}  " for _ in range(2))
print(f"{'':34}{'exact cameras':^39}  {'calib noise 2 mm / 0.1 deg':^39}")
print(head)
for key, label in rows:
    line = f"{label:34}"
    ns = []
    for s in ("clean", "noisy"):
        ns.append(str(table.get(key, {}).get(s, {}).get("people", 0)))
        m = table.get(key, {}).get(s)
        line += (f"{m['chamfer_mm']:9.2f}{m['p2s_mm']:7.2f}{m['within_1mm']:6.1f}%"
                 f"{m['within_2mm']:6.1f}%{m['within_5mm']:6.1f}%  ") if m else f"{'-':>39}  "
    print(line + " people " + "/".join(ns))
timings = {}
for f in glob.glob(f"{out}/runs/clean/person_*/timings.json"):
    t = json.load(open(f))
    total = 0
    for st in t["stages"]:
        if not st["skipped"]:
            timings.setdefault(st["name"], []).append(st["seconds"])
            total += st["seconds"]
    timings.setdefault("stereo + fusion", []).append(total)
    timings.setdefault("peak_memory_mib", []).append(t["peak_memory_mib"])
print("\nreconstruct (exact cameras), median over people:")
for k, v in timings.items():
    print(f"  {k:16} {statistics.median(v):8.1f}  (n={len(v)})")
json.dump({"rows": table, "timings_median": {k: statistics.median(v) for k, v in timings.items()}},
          open(f"{out}/mesh_table.json", "w"), indent=2)
PY
