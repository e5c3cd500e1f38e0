#!/usr/bin/env bash
# Installs what building and rendering need on a fresh Debian/Ubuntu machine (idempotent):
# Bevy's Linux build dependencies, a C++ compiler (for NVIDIA FLIP) and a Vulkan driver (Mesa's
# lavapipe, for machines without a GPU; a real GPU driver is used instead where one is installed).
set -euo pipefail
packages=(pkg-config g++ libasound2-dev libudev-dev libwayland-dev libxkbcommon-dev
          libvulkan1 mesa-vulkan-drivers)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "setup: installing ${missing[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust from rustup.rs" >&2; exit 1; }
