#!/usr/bin/env bash
# Sets up a fresh machine and renders the built-in probe scene to a PNG, headless.
# Arguments go to the example: [--out render.png] [--size 256] [--frames 8] [--resolution 128]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Mesa's Vulkan WSI complains on headless machines without it.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_prism-target}"
cargo run --locked --example render_probe -- "$@"
