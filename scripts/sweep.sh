#!/usr/bin/env bash
# The speed-vs-accuracy sweep: every canonical scene under every method, scored against the
# committed Mitsuba references; writes bench/results/accuracy-<date>-<adapter>.csv and .png, and records
# the default method's FLIP for the regression test. Run it on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
reference_venv
DATE="$(date +%Y-%m-%d)"
EXTRA=()
[ -d /var/tmp/prism-seed1 ] && EXTRA+=(--noise-floor /var/tmp/prism-seed1)
cargo run --locked --all-features --example sweep -- \
    --csv "bench/results/accuracy-$DATE.csv" --record reference/images/expected.json "${EXTRA[@]}" "$@"
# Name the results after the adapter too (its first word: llvmpipe, NVIDIA, ...).
ADAPTER="$("$VENV/bin/python" -c 'import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["technique"] != "Mitsuba"]
print(rows[0]["adapter"].split()[0].lower() if rows else "unknown")' "bench/results/accuracy-$DATE.csv")"
OUT="bench/results/accuracy-$DATE-$ADAPTER"
mv "bench/results/accuracy-$DATE.csv" "$OUT.csv"
"$VENV/bin/python" reference/chart.py "$OUT.csv" "$OUT.png"
