#!/usr/bin/env bash
# Create .venv (if missing) and install dronedock with its test and bench extras.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test,bench,cluster]"
# Offscreen MuJoCo rendering (dock-render) needs EGL + Mesa's software driver; install them where we can.
gl_pkgs="libegl1 libopengl0 libgl1-mesa-dri"
if command -v dpkg >/dev/null 2>&1 && ! dpkg -s $gl_pkgs >/dev/null 2>&1 && [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $gl_pkgs >/dev/null) || echo "warning: EGL libraries not installed; dock-render needs them" >&2
fi
