#!/usr/bin/env bash
# The whole test suite, from a fresh machine: sets up .venv, then runs pytest (slow tests too).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
exec .venv/bin/python -m pytest "$@"
