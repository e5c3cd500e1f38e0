#!/usr/bin/env bash
# Sets up a fresh machine and runs every test (unit, doc and render tests through wgpu).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Reuse one target directory across clones (a clean build of every target takes 25-50 min on 2 cores).
# Mesa's Vulkan WSI complains on headless machines without it.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_prism-target}"
# Render tests share one adapter; the harness lets one test at a time use it.
cargo test --locked --all-features "$@"
