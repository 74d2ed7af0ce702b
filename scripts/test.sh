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
# two workers (the CI machine's 2 cores; DUALARM_GYM_TEST_WORKERS to change), each test file on
# one worker (its module fixtures made once); pytest-xdist is in the [dev] extra
exec .venv/bin/python -m pytest -n "${DUALARM_GYM_TEST_WORKERS:-2}" --dist loadfile "$@"
