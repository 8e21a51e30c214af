#!/usr/bin/env bash
# Install (scripts/setup.sh) and run the demo: SITL + target companion + offboard on loopback.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/dock-demo "$@"
