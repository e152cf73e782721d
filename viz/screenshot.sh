#!/usr/bin/env bash
# Opens a recording in the real rerun viewer under a virtual X server and saves a screenshot.
#
#   viz/screenshot.sh RECORDING.rrd OUT.png
#
# Needs the rerun viewer (the `rerun` of `pip install rerun-sdk==0.36.3`; $RERUN, the CI venv at
# /root/.cache/swarm-ci/venv, or PATH) and Xvfb with a Vulkan driver (installed with apt-get when
# missing and running as root). rerun 0.36.3 writes the screenshot and then exits with a panic
# (code 102): the script checks the file, not the exit code.
set -euo pipefail

if [ $# -ne 2 ]; then
    echo "usage: $0 RECORDING.rrd OUT.png" >&2
    exit 2
fi
rrd=$1
out=$2
[ -f "$rrd" ] || { echo "$0: no recording at $rrd" >&2; exit 1; }

rerun=${RERUN:-}
if [ -z "$rerun" ]; then
    if [ -x /root/.cache/swarm-ci/venv/bin/rerun ]; then
        rerun=/root/.cache/swarm-ci/venv/bin/rerun
    elif command -v rerun >/dev/null; then
        rerun=$(command -v rerun)
    else
        echo "$0: no rerun viewer: python3 -m venv /root/.cache/swarm-ci/venv && /root/.cache/swarm-ci/venv/bin/pip install rerun-sdk==0.36.3" >&2
        exit 1
    fi
fi

if ! command -v Xvfb >/dev/null; then
    if [ "$(id -u)" = 0 ]; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb mesa-vulkan-drivers libvulkan1 >/dev/null
    else
        echo "$0: needs Xvfb: sudo apt-get install -y xvfb mesa-vulkan-drivers libvulkan1" >&2
        exit 1
    fi
fi

if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "$XDG_RUNTIME_DIR" ]; then
    XDG_RUNTIME_DIR=$(mktemp -d)
    chmod 700 "$XDG_RUNTIME_DIR"
    export XDG_RUNTIME_DIR
fi

# a free display number
display=99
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
status=0
env -u WAYLAND_DISPLAY DISPLAY=":$display" RERUN_ANALYTICS=false \
    timeout 180 "$rerun" "$rrd" --renderer vulkan --window-size 1600x1000 --screenshot-to "$out" >/dev/null 2>&1 || status=$?
if [ ! -s "$out" ]; then
    echo "$0: the viewer wrote no screenshot (exit $status)" >&2
    exit 1
fi
echo "$out (viewer exit $status)"
