"""The package's shape: imports point one way (pyproject.toml [tool.importlinter], checked by
import-linter on the installed layout) and no module is longer than a reader can hold."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 600
# the folders whose Python files install as dualarm_gym (pyproject.toml [tool.setuptools.package-dir])
PACKAGE_FOLDERS = ("dualarm_gym", "agents", "train")


def test_the_import_contracts_are_kept():
    """The library imports nothing above it, the layers cli/train > experiments > evaluation >
    agents point one way, and no two modules or subpackages of one package import each other."""
    pytest.importorskip("importlinter")
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "lint_imports.py")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_no_module_is_longer_than_600_lines():
    lengths = {
        path.relative_to(ROOT).as_posix(): len(path.read_text(encoding="utf-8").splitlines())
        for folder in PACKAGE_FOLDERS
        for path in (ROOT / folder).rglob("*.py")
        if "__pycache__" not in path.parts
    }
    assert len(lengths) > 30  # the folders were found
    too_long = {name: n for name, n in sorted(lengths.items()) if n > MAX_LINES}
    assert not too_long, f"modules over {MAX_LINES} lines (split them by job): {too_long}"


def test_every_mutation_entry_still_applies():
    """Each entry of ``scripts/mutation_check.py`` finds its snippet exactly once in today's code: an
    entry whose code has moved on would break nothing, and docs/testing.md would count it caught."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "mutation_check.py"), "--snippets-only"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    out = proc.stdout[-2000:] + proc.stderr[-2000:]
    assert proc.returncode == 0 and "found exactly once" in proc.stdout, out
