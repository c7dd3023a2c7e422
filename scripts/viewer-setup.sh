#!/usr/bin/env bash
# Installs what the headless viewer test (tests/it/trace.rs) and `brainsad view` need:
# the Rerun viewer matching the recordings (PyPI rerun-sdk 0.36.3, in the per-user cache) and,
# as root on Debian, Xvfb with mesa's software Vulkan driver (lavapipe). Safe to run again.
set -euo pipefail
cache="${BRAINSAD_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/brainsad}"
venv="$cache/rerun-sdk-0.36.3"
if [ ! -x "$venv/bin/rerun" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q rerun-sdk==0.36.3
fi
"$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
if ! command -v xvfb-run >/dev/null || [ ! -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        apt-get update -q
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q xvfb xauth mesa-vulkan-drivers
    else
        echo "xvfb and mesa-vulkan-drivers are missing: as root, apt-get install xvfb xauth mesa-vulkan-drivers" >&2
        exit 1
    fi
fi
echo "viewer: $("$venv/bin/rerun" --version | head -1 | cut -d' ' -f1-2) at $venv/bin/rerun; xvfb-run: $(command -v xvfb-run)"
