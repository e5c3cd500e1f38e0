#!/usr/bin/env bash
# Sets up a fresh machine and renders the showcase headlessly to a PNG (no window, no GPU
# needed). Arguments go to the example; the default writes showcase.png:
#   [--screenshot FILE.png] [--sky sky|sunset|studio|city] [--size 512] [--frames 8] [--resolution 128]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
if [[ " $* " != *" --screenshot "* ]]; then set -- --screenshot showcase.png "$@"; fi
cargo run --locked --all-features --example showcase -- --headless "$@"
