#!/usr/bin/env bash
# Install (scripts/setup.sh) and run the whole test suite. pytest's "no tests collected" (exit 5) is a failure.
# With no arguments: the in-process tests on both cores (pytest-xdist), then tests/integration one at a time (they
# start real processes, and the PX4 ones own PX4's fixed ports). With arguments: one pytest run on exactly those.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1

run_pytest() {
  .venv/bin/python -m pytest -q "$@"
  local rc=$?
  if [ "$rc" -eq 5 ]; then
    echo "pytest collected no tests: failing" >&2
    return 1
  fi
  return "$rc"
}

if [ "$#" -gt 0 ]; then
  run_pytest "$@"
  exit $?
fi
run_pytest -n 2 tests --ignore=tests/integration
unit_rc=$?
run_pytest --durations=12 tests/integration   # the slowest, for CI's time budget
integration_rc=$?
if [ "$unit_rc" -ne 0 ]; then exit "$unit_rc"; fi
exit "$integration_rc"
