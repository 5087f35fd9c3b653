#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian machine with Python 3.11:
#   1. Debian packages for headless EGL rendering of MuJoCo;
#   2. a virtual environment in .venv with torch==2.13.0 (CPU) installed first, then b2m.
set -euo pipefail
cd "$(dirname "$0")/.."

PKGS="libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri"
missing=""
for p in $PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "[setup] installing Debian packages:$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv"
  "$PY" -m venv .venv
fi
# torch first and pinned: an unpinned torch would pull a multi-GB CUDA build.
if ! .venv/bin/python -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '2.13.0')" 2>/dev/null; then
  echo "[setup] installing torch==2.13.0"
  .venv/bin/pip install -q --disable-pip-version-check torch==2.13.0
fi
if ! .venv/bin/python -c "import b2m, pytest" 2>/dev/null || [ pyproject.toml -nt .venv/.b2m-installed ]; then
  echo "[setup] installing b2m and its dependencies"
  .venv/bin/pip install -q --disable-pip-version-check -e ".[test]"
  touch .venv/.b2m-installed
fi
