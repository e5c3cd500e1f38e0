#!/usr/bin/env bash
# Regenerates the Mitsuba 3 ground truth: reference/images/<scene>.exr for every scene in
# assets/scenes/, and (with --noise-floor) a second seed of each under /var/tmp/prism-seed1 to
# measure the references' noise floor. CPU only; about 12 minutes on 2 cores (twice that with
# --noise-floor).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
reference_venv
"$VENV/bin/python" reference/make_axes_hdri.py
"$VENV/bin/python" reference/render.py assets/scenes/*.json --out-dir reference/images
if [ "${1:-}" = "--noise-floor" ]; then
    "$VENV/bin/python" reference/render.py assets/scenes/*.json --seed 1 --suffix .seed1 --out-dir /var/tmp/prism-seed1
fi
