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
# Byte-compile the project once: where PYTHONDONTWRITEBYTECODE is set (this machine's image sets it), an editable
# install never caches its bytecode, and every process the demo and the tests start compiled the packages again
# (imports of the three entry points 0.62-0.74 s, against 0.37-0.51 s compiled, in two measurements). A stale .pyc is recompiled in memory.
.venv/bin/python -m compileall -q -j 0 offboard sitl experiments dockconfig >/dev/null || true
# The PX4 SITL build for autopilot = "px4" (dock-sitl --autopilot px4): unpacked once into .px4/px4-sitl.
PX4_TAR=../shared/px4/px4-sitl-x86_64.tar.xz
if [ -f "$PX4_TAR" ] && [ ! -x .px4/px4-sitl/bin/px4 ]; then
  mkdir -p .px4
  tar -xJf "$PX4_TAR" -C .px4
  echo "PX4 SITL build unpacked into .px4/px4-sitl" >&2
fi
# Offscreen MuJoCo rendering (dock-render) needs EGL + Mesa's software driver; install them where we can.
gl_pkgs="libegl1 libopengl0 libgl1-mesa-dri"
if command -v dpkg >/dev/null 2>&1 && ! dpkg -s $gl_pkgs >/dev/null 2>&1 && [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $gl_pkgs >/dev/null) || echo "warning: EGL libraries not installed; dock-render needs them" >&2
fi
