#!/usr/bin/env bash
# Installs what `make run` and `make test` need when it is missing:
# Debian packages (C compiler, EGL/GL headers, Mesa's llvmpipe, OSMesa) and a
# .venv with the pinned Python packages. Harmless to run twice.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
for pkg in build-essential libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri libosmesa6-dev python3-venv; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
    echo "setup: installing Debian packages: ${need[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt
# the project itself, editable: `surfpart` on the PATH of .venv, and the
# study commands registered as entry points (pyproject.toml)
.venv/bin/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
echo "setup: done"
