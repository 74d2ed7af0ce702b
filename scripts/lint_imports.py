"""Check the import contracts of pyproject.toml ([tool.importlinter]) on the package as it installs.

The checkout keeps agents/ and train/ beside dualarm_gym/; they install as dualarm_gym.agents and
dualarm_gym.train ([tool.setuptools.package-dir]), which import-linter cannot see in the checkout.
So the package's Python files are copied, in their installed layout, into a temporary folder, and
``lint-imports`` runs there. Exit status: that of ``lint-imports`` (0: every contract kept).

    .venv/bin/python scripts/lint_imports.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, as a package (pip's own dependency)
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parent.parent


def stage(target: Path) -> Path:
    """Copy every ``.py`` file of the package into ``target`` as the wheel lays it out; returns
    the folder that holds ``dualarm_gym``."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for package, folder in config["package-dir"].items():
        source = ROOT / folder
        dest = target.joinpath(*package.split("."))
        for path in source.rglob("*.py"):
            relative = path.relative_to(source)
            if "__pycache__" in relative.parts:
                continue
            (dest / relative).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, dest / relative)
    return target


def main(argv: list[str] | None = None) -> int:
    """``lint-imports`` (with ``argv``, e.g. ``--contract layers``) on a staged copy of the package."""
    lint = Path(sys.executable).with_name("lint-imports")
    with tempfile.TemporaryDirectory(prefix="dualarm-imports-") as tmp:
        staged = stage(Path(tmp))
        env = {**os.environ, "PYTHONPATH": str(staged)}
        command = [str(lint), "--no-cache", "--no-logo", *(argv or []), str(ROOT / "pyproject.toml")]
        return subprocess.run(command, cwd=staged, env=env).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
