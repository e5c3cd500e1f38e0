# Sourced (from the repository root) by the scripts that build, render or score: sets up a
# fresh machine and the environment they share. `reference_venv` makes (once) and names the
# Python environment of the Mitsuba reference and the FLIP scoring.
bash scripts/setup.sh
# One target directory across clones: a clean build of every target takes 25-50 min on 2 cores.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/bevy_prism-target}"
# Mesa's Vulkan WSI complains on headless machines without it.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
mkdir -p "$XDG_RUNTIME_DIR"

reference_venv() {
    VENV="${PRISM_REF_VENV:-/var/tmp/prism-ref-venv}"
    if [ ! -x "$VENV/bin/python" ]; then
        python3 -m venv "$VENV"
        "$VENV/bin/pip" install -q -r reference/requirements.txt
    fi
}
