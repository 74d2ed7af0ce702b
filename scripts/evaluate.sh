#!/usr/bin/env bash
# The main job, from a fresh machine: sets up .venv, then runs the evaluation of the analytic
# controllers (extra arguments are passed to `dualarm-eval`; see `--help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
exec .venv/bin/dualarm-eval "$@"
