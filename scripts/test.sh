#!/usr/bin/env bash
# The whole test suite, from a fresh machine: sets up .venv, then runs pytest (slow tests too).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
# a test that would skip for a missing [train] extra fails here instead (tests/conftest.py)
export DUALARM_GYM_REQUIRE_EXTRAS=${DUALARM_GYM_REQUIRE_EXTRAS:-1}
.venv/bin/mypy  # the package's types (files and settings: pyproject.toml [tool.mypy])
.venv/bin/python scripts/lint_imports.py  # the import contracts (pyproject.toml [tool.importlinter])
exec .venv/bin/python -m pytest "$@"
