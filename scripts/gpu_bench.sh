#!/usr/bin/env bash
# GPU figures on demand: builds here what a machine with a GPU needs to run the benchmarks, in
# one folder of at most 60 MiB, and runs them there.
#
#   bash scripts/gpu_bench.sh build [DIR]   # here: DIR (default target/gpu-bench)
#   bash DIR/run.sh [OUT]                   # there: CSVs and a log into OUT (default $OUT or .)
#
# `build` compiles bench_probes, bench_budget and sweep (profile `PROFILE`: `dev`, the
# default, has every dependency at opt-level 3 and this crate at 1, and reuses the warm dev
# build; `release` is a full optimised build, 30-50 min on 2 cores), strips them, compresses
# them with the assets, scenes and Mitsuba references into DIR/bundle.tar.xz, and writes
# DIR/run.sh. `run.sh` unpacks into a temporary folder and runs, each once: bench_probes at
# 4 face sizes (with the fit of the fixed cost per capture view), its attribution and filter
# cost modes, bench_budget (the showcase, whose `ProbeLight` is a `LightVolume::Cube`: the path
# lavapipe cannot run), and the sweep's default and seed methods (cost columns and FLIP). Each CSV
# is named `<benchmark>-<date>-<adapter>.csv`, the adapter's name as wgpu reports it.
#
# With the crate's device tool: `run` with `carry: ["target/gpu-bench"]` and the command
# `bash target/gpu-bench/run.sh "$OUT"`.
set -euo pipefail

cmd="${1:-}"
if [ "$cmd" != build ]; then
    echo "usage: bash scripts/gpu_bench.sh build [DIR]" >&2
    exit 2
fi
DIR="${2:-target/gpu-bench}"
PROFILE="${PROFILE:-dev}"
source scripts/env.sh
BINS=(bench_probes bench_budget sweep)
ARGS=()
for b in "${BINS[@]}"; do ARGS+=(--example "$b"); done
cargo build --profile "$PROFILE" --all-features "${ARGS[@]}"
case "$PROFILE" in dev) OUTDIR=debug ;; *) OUTDIR="$PROFILE" ;; esac

STAGE="$(mktemp -d)"
trap 'rm -rf "$STAGE"' EXIT
mkdir -p "$STAGE/bin"
for b in "${BINS[@]}"; do
    strip -o "$STAGE/bin/$b" "$CARGO_TARGET_DIR/$OUTDIR/examples/$b"
done
cp -r assets "$STAGE/assets"
mkdir -p "$STAGE/reference"
cp -r reference/images "$STAGE/reference/images"
mkdir -p "$DIR"
tar -C "$STAGE" -cf - bin assets reference | xz -T0 -9e > "$DIR/bundle.tar.xz"

cat > "$DIR/run.sh" <<'RUN'
#!/usr/bin/env bash
# Runs the benchmarks of bundle.tar.xz (beside this script); CSVs and log into $1 (or $OUT, or .).
set -uo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
DEST="$(mkdir -p "${1:-${OUT:-.}}" && cd "${1:-${OUT:-.}}" && pwd)"
WORK="$(mktemp -d)"
tar -C "$WORK" -xJf "$HERE/bundle.tar.xz"
cd "$WORK"
export CARGO_MANIFEST_DIR="$WORK"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
DATE="$(date +%F)"
ADAPTER="$(./bin/bench_probes --passes 1 --resolutions 8 --frames 1 2>/dev/null | sed -n 's/^adapter: //p' | head -1)"
SLUG="$(echo "${ADAPTER:-unknown}" | tr 'A-Z' 'a-z' | tr -cs 'a-z0-9' '-' | sed 's/^-//; s/-$//' | cut -c1-40)"
echo "adapter: $ADAPTER ($SLUG)" | tee "$DEST/gpu-bench-$DATE-$SLUG.log"
run() { echo "== $*" | tee -a "$DEST/gpu-bench-$DATE-$SLUG.log"; "$@" 2>&1 | grep -v " INFO " | tee -a "$DEST/gpu-bench-$DATE-$SLUG.log"; }
run ./bin/bench_probes --resolutions 32,64,128,256 --frames 31 --csv "$DEST/probes-$DATE-$SLUG.csv"
run ./bin/bench_probes --passes 7 --resolutions 32,128 --frames 31 --csv "$DEST/probes-passes-$DATE-$SLUG.md"
run ./bin/bench_probes --filter-cost --resolutions 64,128 --frames 31 --csv "$DEST/probes-filter-$DATE-$SLUG.md"
run ./bin/bench_budget --csv "$DEST/budget-$DATE-$SLUG.csv"
run ./bin/sweep --frames 31 --methods "seed,prism default" --csv "$DEST/accuracy-$DATE-$SLUG.csv"
rm -rf "$WORK"
RUN
chmod +x "$DIR/run.sh"
SIZE=$(du -cb "$DIR/bundle.tar.xz" "$DIR/run.sh" | tail -1 | cut -f1)
echo "wrote $DIR ($((SIZE / 1024 / 1024)) MiB)"
if [ "$SIZE" -gt $((60 * 1024 * 1024)) ]; then
    echo "error: the bundle is over 60 MiB" >&2
    exit 1
fi
