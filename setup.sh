#!/usr/bin/env bash
# Installs what gcmp needs on a Debian machine without a GPU: the system libraries for
# offscreen MuJoCo rendering, Chromium (the test suite renders the HTML reports in it, headless)
# and a virtual environment .venv with gcmp and its test extras.
set -euo pipefail
cd "$(dirname "$0")"

SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
if command -v apt-get >/dev/null 2>&1; then
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends \
    libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libosmesa6 chromium >/dev/null
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch and torchvision first, pinned to a pair that imports together (timm needs torchvision).
python -m pip install -q "torch==2.14.1" "torchvision==0.29.1"
python -m pip install -q -e ".[dev]"
echo "gcmp installed in $(pwd)/.venv"
