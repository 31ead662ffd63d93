#!/usr/bin/env bash
# Masks from clean plates: COUNT generated captures (seeds SEED.., 8 views,
# 1024^2) with random backdrops and the person's soft floor shadows
# (`synth --backdrop random` also writes the plates, gt/background/).
#   - IoU of `masks --background` against the exact masks;
#   - the final mesh of `reconstruct --background` on the capture without its
#     masks, against `reconstruct` with the exact masks (defaults otherwise).
# Usage: scripts/eval_masks.sh [OUT] [COUNT] [SEED]   (~7 min per capture)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/eval_masks}
COUNT=${2:-10}
SEED=${3:-1000}
BIN=${BIN:-build/bin/diffustereo}
$BIN synth-set -q -o "$OUT/captures" --count "$COUNT" --seed "$SEED" --backdrop random
for cap in "$OUT/captures"/person_*; do
  name=$(basename "$cap")
  echo "== $name" >&2
  # The capture as a rig without segmentation delivers it: no masks/.
  bare="$OUT/bare/$name"
  if [ ! -f "$bare/cameras.json" ]; then
    mkdir -p "$bare"
    cp "$cap/cameras.json" "$bare/"
    ln -sfn "$(realpath "$cap/images")" "$bare/images"
    ln -sfn "$(realpath "$cap/gt")" "$bare/gt"
  fi
  mkdir -p "$OUT/logs"
  [ -f "$OUT/iou/$name.json" ] ||
    $BIN masks "$bare" --background "$cap/gt/background" -o "$OUT/iou/$name" \
      --compare "$cap/masks" --json "$OUT/iou/$name.json" --force \
      >"$OUT/logs/$name.masks.log" 2>&1
  [ -f "$OUT/exact/$name/metrics.json" ] ||
    $BIN reconstruct "$cap" -o "$OUT/exact/$name" --no-report \
      >"$OUT/logs/$name.exact.log" 2>&1
  [ -f "$OUT/plates/$name/metrics.json" ] ||
    $BIN reconstruct "$bare" -o "$OUT/plates/$name" --background "$cap/gt/background" \
      --no-report >"$OUT/logs/$name.plates.log" 2>&1
done
python3 - "$OUT" <<'PY'
import glob, json, os, sys
out = sys.argv[1]
rows = []
for f in sorted(glob.glob(os.path.join(out, "iou", "*.json"))):
    name = os.path.basename(f)[:-5]
    iou = json.load(open(f))["mean_iou"]
    row = {"capture": name, "iou": iou}
    for kind in ("exact", "plates"):
        m = os.path.join(out, kind, name, "metrics.json")
        if os.path.exists(m):
            j = json.load(open(m))
            row[kind] = {k: j[k]["chamfer_mm"] for k in ("hull", "coarse", "mesh") if k in j}
    rows.append(row)
print("| capture | mean IoU | final Chamfer, exact masks (mm) | final Chamfer, masks from plates | ratio | coarse, exact | coarse, plates |")
print("| --- | --- | --- | --- | --- | --- | --- |")
done = [r for r in rows if "exact" in r and "plates" in r]
for r in rows:
    e, p = r.get("exact", {}), r.get("plates", {})
    ratio = p["mesh"] / e["mesh"] if "mesh" in e and "mesh" in p else float("nan")
    print(f"| {r['capture']} | {r['iou']:.4f} | {e.get('mesh', float('nan')):.2f} | "
          f"{p.get('mesh', float('nan')):.2f} | {ratio:.3f} | {e.get('coarse', float('nan')):.2f} | "
          f"{p.get('coarse', float('nan')):.2f} |")
if rows:
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")
    me = mean([r["exact"]["mesh"] for r in done])
    mp = mean([r["plates"]["mesh"] for r in done])
    print(f"| **mean** ({len(rows)} / {len(done)}) | {mean([r['iou'] for r in rows]):.4f} | {me:.2f} | {mp:.2f} | "
          f"{mp / me if done else float('nan'):.3f} | "
          f"{mean([r['exact']['coarse'] for r in done]):.2f} | {mean([r['plates']['coarse'] for r in done]):.2f} |")
    json.dump({"rows": rows}, open(os.path.join(out, "masks_table.json"), "w"), indent=2)
PY
