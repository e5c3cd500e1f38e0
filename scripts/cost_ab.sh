#!/usr/bin/env bash
# Frame cost of the default method against the seed report's, measured in alternating pairs:
# on a shared or software-rendered machine a single run's ratio moves by ±10 %, and the
# machine's speed drifts over a sweep. Each pair renders a scene with both methods back to
# back (`render_scene`, 20 timed frames each, probes updating and paused), the order swapped
# every other pair, and the summary gives per scene the median of the pairs' ratios
# default ÷ seed. Run it on an otherwise idle machine.
#   scripts/cost_ab.sh [PAIRS] [SCENE ...]      (default: 8 pairs of mirror_glass and glass_suzanne)
#   BASELINE=<git revision> scripts/cost_ab.sh ...   the default method of this tree against the
#                                                    same method built from that revision
#   AGAINST=cubemap scripts/cost_ab.sh ...           the default against itself with every flat
#                                                    mirror on its cubemap (`--planar cubemap`)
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
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
# The path of the render_scene executable cargo built in the current directory.
build() {
    cargo build "${LOCKED:---locked}" --all-features --example render_scene --message-format=json-render-diagnostics |
        python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "render_scene" and m.get("executable"):
        print(m["executable"])'
}
BIN="$TMP/render_scene"
cp "$(build)" "$BIN"
A="${AGAINST:-seed}"
if [ -n "${BASELINE:-}" ]; then
    # The baseline's sources in a worktree (its binary reads the assets there); the shared
    # target directory keeps the dependencies. Its package is renamed (the library keeps its
    # name): cargo names a path package's artifacts without its path, so the baseline would
    # otherwise overwrite this tree's and leave them looking fresh.
    A=baseline
    git worktree add --detach "$TMP/baseline" "$BASELINE" > /dev/null
    trap 'git worktree remove --force "$TMP/baseline"; rm -rf "$TMP"' EXIT
    sed -i '0,/^name = "bevy_prism"$/s//name = "bevy_prism_baseline"/' "$TMP/baseline/Cargo.toml"
    grep -q '^\[lib\]' "$TMP/baseline/Cargo.toml" || printf '\n[lib]\nname = "bevy_prism"\n' >> "$TMP/baseline/Cargo.toml"
    # The renamed package changes its lock file's root entry: fetch what the baseline's lock
    # names, then build it offline.
    (cd "$TMP/baseline" && cargo fetch -q)
    BASE_BIN="$TMP/render_scene-baseline"
    cp "$(cd "$TMP/baseline" && LOCKED=--offline build)" "$BASE_BIN"
fi
ROWS="$TMP/rows.csv"
echo "date,adapter,scene,pair,method,frame_ms,frame_ms_probes_off" > "$ROWS"
for scene in "${SCENES[@]}"; do
    for pair in $(seq 1 "$PAIRS"); do
        order=("$A" default)
        [ $((pair % 2)) -eq 0 ] && order=(default "$A")
        for method in "${order[@]}"; do
            case "$method" in
                seed) run=("$BIN" --technique seed) ;;
                cubemap) run=("$BIN" --technique prism --planar cubemap) ;;
                baseline) run=("$BASE_BIN" --technique prism) ;;
                default) run=("$BIN" --technique prism) ;;
            esac
            "${run[@]}" "assets/scenes/$scene.json" --frames "$FRAMES" \
                --out "$TMP/$scene.png" --json "$TMP/$scene.json" > /dev/null
            python3 - "$TMP/$scene.json" "$scene" "$pair" "$method" >> "$ROWS" <<'EOF'
import json, sys, datetime
j = json.load(open(sys.argv[1]))
print(f'{datetime.date.today()},"{j["adapter"]}",{sys.argv[2]},{sys.argv[3]},{sys.argv[4]},'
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
a = next(m for m in ("baseline", "cubemap", "seed") if any(r["method"] == m for r in rows))
print(f"{rows[0]['adapter']}, frame time default ÷ {a} per pair (probes updating; with probes paused)")
for scene in dict.fromkeys(r["scene"] for r in rows):
    pairs = {}
    for r in rows:
        if r["scene"] == scene:
            pairs.setdefault(r["pair"], {})[r["method"]] = r
    on = [float(p["default"]["frame_ms"]) / float(p[a]["frame_ms"]) for p in pairs.values()]
    off = [float(p["default"]["frame_ms_probes_off"]) / float(p[a]["frame_ms_probes_off"]) for p in pairs.values()]
    print(f"{scene}: median {statistics.median(on):.3f} (range {min(on):.2f}–{max(on):.2f}, "
          f"{sum(r <= 1 for r in on)} of {len(on)} pairs ≤ 1); paused {statistics.median(off):.2f}")
EOF
echo "wrote $OUT"
