"""The comparisons with recorded data hold where the CPU rounds differently.

``tests/recorded.py`` holds the recorded data sets and their tolerances; here the tests marked
``recorded`` run again in a child process under every variation of
``scripts/cross_cpu_drift.py`` at once (torch's and numpy's SIMD kernels off, OpenBLAS's SSE4
kernels, glibc's libm without FMA, the compiled step at ``-O0``), which stands in for another CPU
in CI.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from cross_cpu_drift import VARIATIONS  # noqa: E402


@pytest.mark.slow
def test_recorded_data_holds_under_the_variations_that_stand_in_for_another_cpu(tmp_path):
    env = {**os.environ, **VARIATIONS["all at once"], "DUALARM_GYM_CACHE_DIR": str(tmp_path / "cache")}
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "recorded", "tests"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert " passed" in result.stdout.splitlines()[-1] and "failed" not in result.stdout.splitlines()[-1]
