#!/usr/bin/env bash
# Opens a recording in the real rerun viewer under a virtual X server and saves a screenshot;
# or makes one of the documentation's pictures from a new run, with one command.
#
#   viz/screenshot.sh RECORDING.rrd OUT.png   a screenshot of a recording, as the viewer draws it
#   viz/screenshot.sh leader [OUT.png]        docs/recording.png: the default scenario's leader
#                                             (models/default-seed0.json), two arenas, one episode
#   viz/screenshot.sh team [OUT.png]          docs/recording-team.png: scenarios/leaders-3.toml's
#                                             team (models/leaders-3-seed0.json), two arenas
#
# The pictures run `swarm run` (the `swarm` of $SWARM, else of $CARGO_TARGET_DIR/release or
# target/release, with its swarm-recorder beside it; build them with `cargo build --release
# --workspace`) into a temporary folder, take the screenshot and halve it (the viewer draws at
# twice the window's size under Xvfb) with Pillow into a PNG of 256 colours.
#
# Needs the rerun viewer (the `rerun` of `pip install rerun-sdk==0.36.3`; $RERUN, the CI venv at
# /root/.cache/swarm-ci/venv, or PATH), Pillow for the pictures (in that venv or the system's
# python3) and Xvfb with a Vulkan driver (installed with apt-get when missing and running as
# root). rerun 0.36.3 writes the screenshot and then exits with a panic (code 102): the script
# checks the file, not the exit code.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
venv=/root/.cache/swarm-ci/venv

usage() {
    sed -n '5,9p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
}

find_rerun() {
    rerun=${RERUN:-}
    if [ -z "$rerun" ]; then
        if [ -x "$venv/bin/rerun" ]; then
            rerun=$venv/bin/rerun
        elif command -v rerun >/dev/null; then
            rerun=$(command -v rerun)
        else
            echo "$0: no rerun viewer: python3 -m venv $venv && $venv/bin/pip install rerun-sdk==0.36.3" >&2
            exit 1
        fi
    fi
}

need_xvfb() {
    command -v Xvfb >/dev/null && return
    if [ "$(id -u)" = 0 ]; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb mesa-vulkan-drivers libvulkan1 >/dev/null
    else
        echo "$0: needs Xvfb: sudo apt-get install -y xvfb mesa-vulkan-drivers libvulkan1" >&2
        exit 1
    fi
}

# screenshot RECORDING.rrd OUT.png: the viewer's own picture of the recording
screenshot() {
    local rrd=$1 out=$2
    [ -f "$rrd" ] || { echo "$0: no recording at $rrd" >&2; exit 1; }
    find_rerun
    need_xvfb
    if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "$XDG_RUNTIME_DIR" ]; then
        XDG_RUNTIME_DIR=$(mktemp -d)
        chmod 700 "$XDG_RUNTIME_DIR"
        export XDG_RUNTIME_DIR
    fi
    # a free display number
    local display=99
    while [ -e "/tmp/.X11-unix/X$display" ] || [ -e "/tmp/.X$display-lock" ]; do
        display=$((display + 1))
    done
    Xvfb ":$display" -screen 0 1600x1000x24 -nolisten tcp >/dev/null 2>&1 &
    xvfb=$!
    trap 'kill "$xvfb" 2>/dev/null || true' EXIT
    for _ in $(seq 100); do
        [ -e "/tmp/.X11-unix/X$display" ] && break
        sleep 0.1
    done
    rm -f "$out"
    local status=0
    env -u WAYLAND_DISPLAY DISPLAY=":$display" RERUN_ANALYTICS=false \
        timeout 180 "$rerun" "$rrd" --new --bind 127.0.0.1 --renderer vulkan --window-size 1600x1000 --screenshot-to "$out" >/dev/null 2>&1 || status=$?
    kill "$xvfb" 2>/dev/null || true
    trap - EXIT
    if [ ! -s "$out" ]; then
        echo "$0: the viewer wrote no screenshot (exit $status)" >&2
        exit 1
    fi
    echo "$out (viewer exit $status)"
}

# shrink PNG: halved, 256 colours, in place
shrink() {
    local py=python3
    if "$venv/bin/python" -c 'import PIL' 2>/dev/null; then
        py=$venv/bin/python
    elif ! python3 -c 'import PIL' 2>/dev/null; then
        echo "$0: needs Pillow: $venv/bin/pip install pillow" >&2
        exit 1
    fi
    "$py" - "$1" <<'EOF'
import sys
from PIL import Image
path = sys.argv[1]
im = Image.open(path).convert("RGB")
im = im.resize((im.width // 2, im.height // 2), Image.LANCZOS)
im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(path, optimize=True)
print(f"{path}: {im.width}x{im.height}")
EOF
}

# picture OUT.png SWARM-RUN-ARGUMENTS...: a new run of `swarm run`, its screenshot, shrunk
picture() {
    local out=$1
    shift
    local swarm=${SWARM:-${CARGO_TARGET_DIR:-$root/target}/release/swarm}
    [ -x "$swarm" ] || { echo "$0: no swarm binary at $swarm: cargo build --release --workspace (or set SWARM)" >&2; exit 1; }
    local run
    run=$(mktemp -d)
    (cd "$root" && "$swarm" run "$@" --out "$run/run" >"$run/summary.txt")
    screenshot "$run/run/recording.rrd" "$out"
    shrink "$out"
    rm -rf "$run"
}

case "${1:-}" in
    leader)
        picture "${2:-$root/docs/recording.png}" --policy models/default-seed0.json --arenas 2 --episodes 1 --seed 0
        ;;
    team)
        picture "${2:-$root/docs/recording-team.png}" scenarios/leaders-3.toml --policy models/leaders-3-seed0.json --arenas 2 --episodes 1 --seed 0
        ;;
    "" | -h | --help)
        usage
        ;;
    *)
        [ $# -eq 2 ] || usage
        screenshot "$1" "$2"
        ;;
esac
