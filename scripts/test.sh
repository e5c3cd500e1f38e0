#!/usr/bin/env bash
# Sets up a fresh machine and runs every test (unit, doc and render tests through wgpu).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
# Render tests share one adapter; the harness lets one test at a time use it.
cargo test --locked --all-features "$@"
