#!/usr/bin/env bash
# Frame cost of the default method against the seed report's, measured in alternating pairs:
# on a shared or software-rendered machine a single run's ratio moves by ±10 %, and the
# machine's speed drifts over a sweep. Each pair renders a scene with both methods back to
# back (`render_scene`, 20 timed frames each, probes updating and paused), the order swapped
# every other pair, and the summary gives per scene the median of the pairs' ratios
# default ÷ seed. Run it on an otherwise idle machine.
#   scripts/cost_ab.sh [PAIRS] [SCENE ...]      (default: 8 pairs of mirror_glass and glass_suzanne)
# Writes bench/results/cost-ab-<date>-<adapter>.csv (or -2, -3, ... beside an earlier one of
# the day) and prints the summary.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
PAIRS="${1:-8}"
shift || true
SCENES=("$@")
[ ${#SCENES[@]} -gt 0 ] || SCENES=(mirror_glass glass_suzanne)
FRAMES="${FRAMES:-20}"
cargo build --locked --all-features --example render_scene
BIN="$CARGO_TARGET_DIR/debug/examples/render_scene"
TMP="$(mktemp -d)"
ROWS="$TMP/rows.csv"
echo "date,adapter,scene,pair,method,frame_ms,frame_ms_probes_off" > "$ROWS"
for scene in "${SCENES[@]}"; do
    for pair in $(seq 1 "$PAIRS"); do
        order=(seed prism)
        [ $((pair % 2)) -eq 0 ] && order=(prism seed)
        for technique in "${order[@]}"; do
            "$BIN" "assets/scenes/$scene.json" --technique "$technique" --frames "$FRAMES" \
                --out "$TMP/$scene.png" --json "$TMP/$scene.json" > /dev/null
            python3 - "$TMP/$scene.json" "$scene" "$pair" "$technique" >> "$ROWS" <<'EOF'
import json, sys, datetime
j = json.load(open(sys.argv[1]))
method = "default" if sys.argv[4] == "prism" else "seed"
print(f'{datetime.date.today()},"{j["adapter"]}",{sys.argv[2]},{sys.argv[3]},{method},'
      f'{j["median_frame_ms"]:.3f},{j["median_frame_ms_probes_off"]:.3f}')
EOF
        done
    done
done
ADAPTER="$(python3 -c 'import csv, sys; print(next(csv.DictReader(open(sys.argv[1])))["adapter"].split()[0].lower())' "$ROWS")"
# A day's earlier file (committed figures) is kept: later runs get -2, -3, ...
OUT="bench/results/cost-ab-$(date +%Y-%m-%d)-$ADAPTER.csv"
n=2
while [ -e "$OUT" ]; do
    OUT="bench/results/cost-ab-$(date +%Y-%m-%d)-$ADAPTER-$n.csv"
    n=$((n + 1))
done
cp "$ROWS" "$OUT"
python3 - "$OUT" <<'EOF'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"{rows[0]['adapter']}, frame time default ÷ seed per pair (probes updating; with probes paused)")
for scene in dict.fromkeys(r["scene"] for r in rows):
    pairs = {}
    for r in rows:
        if r["scene"] == scene:
            pairs.setdefault(r["pair"], {})[r["method"]] = r
    on = [float(p["default"]["frame_ms"]) / float(p["seed"]["frame_ms"]) for p in pairs.values()]
    off = [float(p["default"]["frame_ms_probes_off"]) / float(p["seed"]["frame_ms_probes_off"]) for p in pairs.values()]
    print(f"{scene}: median {statistics.median(on):.3f} (range {min(on):.2f}–{max(on):.2f}, "
          f"{sum(r <= 1 for r in on)} of {len(on)} pairs ≤ 1); paused {statistics.median(off):.2f}")
EOF
echo "wrote $OUT"
