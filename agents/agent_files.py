"""The files of a saved agent: their names, and writing them.

A saved agent is a folder holding three files: ``model.zip`` (the SB3 model), ``vecnormalize.pkl``
(its VecNormalize statistics) and ``agent.json`` (env id, env kwargs and training metadata). Every
write goes to a temporary file in the same folder and is moved into place with ``os.replace``, so
a reader (or a run killed mid-write) never sees half a file.
"""

from __future__ import annotations

import io
import os
import pickle
import shutil
import tempfile
from pathlib import Path
from typing import Any

from dualarm_gym.storage import atomic_write_bytes, atomic_write_json

MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
META_FILE = "agent.json"


def model_bytes(model) -> bytes:
    """An SB3 model's ``.zip`` archive as bytes."""
    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def write_agent_files(folder: Path, model, vec_normalize, meta: dict[str, Any]) -> None:
    """Write model, VecNormalize statistics and metadata into ``folder``, each file atomically."""
    folder = Path(folder)
    # VecNormalize's __getstate__ leaves out the wrapped envs, as VecNormalize.save does.
    atomic_write_bytes(folder / VECNORM_FILE, pickle.dumps(vec_normalize))
    atomic_write_json(folder / META_FILE, meta)
    atomic_write_bytes(folder / MODEL_FILE, model_bytes(model))


def write_agent_folder(folder: Path, model, vec_normalize, meta: dict[str, Any]) -> None:
    """Create ``folder`` with the three agent files as one unit: built aside, then renamed into place."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    try:
        # mkdtemp makes a private folder (0o700); the agent folder is made as mkdir would make it
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)
        write_agent_files(tmp, model, vec_normalize, meta)
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
