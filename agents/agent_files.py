"""The files of a saved agent: their names, and writing them.

A saved agent is a folder holding three files: ``model.zip`` (the SB3 model), ``vecnormalize.pkl``
(its VecNormalize statistics) and ``agent.json`` (env id, env kwargs and training metadata). Every
write goes to a temporary file in the same folder and is moved into place with ``os.replace``, so
a reader (or a run killed mid-write) never sees half a file.

An agent is read once, whole (:class:`AgentSnapshot`): what is loaded, fingerprinted and scored is
the content read then, whatever happens to the folder afterwards (training replacing ``best/``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import pickle
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dualarm_gym.errors import CorruptFile, DualArmError
from dualarm_gym.storage import atomic_write_bytes, atomic_write_json

MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
META_FILE = "agent.json"
ADAPTATION_FILE = "adaptation.pt"  # an RMA student's adaptation module (dualarm_gym.agents.adaptation)
FALLBACK_FILE = "fallback.json"  # a policy's fallback to the zero action (dualarm_gym.agents.fallback)
CONSTANT_FILE = "constant.json"  # a constant residual's one file, by its role


class DamagedAgent(CorruptFile):
    """A saved agent's file that does not read, or does not hold what it should (an empty or
    truncated ``adaptation.pt``, a model of other spaces); the message names the file and what is
    wrong."""


class AgentMismatch(DualArmError):
    """An agent asked to act on an env other than the one it was trained for (another robot);
    the message names both."""


@dataclasses.dataclass(frozen=True, eq=False)
class AgentSnapshot:
    """A saved agent's files as read once: what is loaded, fingerprinted and scored.

    Attributes:
        source: where they were read from (the agent folder, or a constant residual's file).
        files: each file's role (``model.zip``, ``vecnormalize.pkl``, ``agent.json``,
            ``adaptation.pt``; ``constant.json`` for a constant residual) -> its bytes.
    """

    source: str
    files: Mapping[str, bytes]

    @property
    def sha256(self) -> str:
        """The digest of the files' contents, each under its role: the same for the same agent
        wherever it lies, another one for a policy retrained into the same folder."""
        h = hashlib.sha256()
        for role in sorted(self.files):
            data = self.files[role]
            h.update(f"{role}\0{len(data)}\0".encode())
            h.update(data)
        return h.hexdigest()

    def where(self, role: str) -> str:
        """The path of the file of ``role``, for messages."""
        if role == CONSTANT_FILE:
            return self.source
        return str(Path(self.source) / role)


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


def agent_files(path: str | Path) -> tuple[Path, Path, Path]:
    """``(model.zip, vecnormalize.pkl, agent.json)`` of a saved agent folder or model ``.zip``."""
    path = Path(path)
    if not path.exists():
        raise DualArmError(f"no saved agent at {str(path)!r}: the path does not exist")
    if path.is_dir():
        model_path = path / MODEL_FILE
        if not model_path.is_file():
            found = sorted(p.parent.relative_to(path).as_posix() for p in path.glob(f"*/**/{MODEL_FILE}"))
            hint = f"; folders below it that hold one: {found[:8]}" if found else ""
            raise DualArmError(f"folder {str(path)!r} holds no {MODEL_FILE}{hint}")
    else:
        if path.suffix != ".zip":
            raise DualArmError(f"expected a run folder or a model .zip, got the file {str(path)!r}")
        model_path = path
    folder = model_path.parent
    for sibling in (folder / VECNORM_FILE, folder / META_FILE):
        if not sibling.is_file():
            raise DualArmError(f"{str(model_path)!r} has no {sibling.name} next to it (expected {sibling})")
    return model_path, folder / VECNORM_FILE, folder / META_FILE


def read_agent(path: str | Path) -> AgentSnapshot:
    """The files of the saved agent at ``path`` (a run or agent folder, its ``model.zip``, or a
    constant residual's ``.json``), each read once, whole (:class:`AgentSnapshot`).

    Raises:
        DualArmError: the path is missing or holds no agent.
        DamagedAgent: a file of it cannot be read.
    """
    from dualarm_gym.agents.constant import is_constant

    if is_constant(path):
        files = {CONSTANT_FILE: Path(path)}
        source = str(Path(path).resolve())
    else:
        model_path, vecnorm_path, meta_path = agent_files(path)
        files = {MODEL_FILE: model_path, VECNORM_FILE: vecnorm_path, META_FILE: meta_path}
        for extra in (ADAPTATION_FILE, FALLBACK_FILE):
            if (model_path.parent / extra).is_file():
                files[extra] = model_path.parent / extra
        source = str(model_path.parent.resolve())
    data = {}
    for role, f in files.items():
        try:
            data[role] = f.read_bytes()
        except OSError as e:
            raise DamagedAgent(f"cannot read {str(f)!r} of the agent {str(path)!r}: {e}") from e
    return AgentSnapshot(source, data)


def read_meta(snap: AgentSnapshot) -> dict[str, Any]:
    """The ``agent.json`` of ``snap``: an object with an ``env_id`` string and an ``env_kwargs``
    object (:class:`DamagedAgent` otherwise, naming the file)."""
    where = snap.where(META_FILE)
    try:
        meta = json.loads(snap.files[META_FILE].decode("utf-8"))
        env_id, env_kwargs = meta["env_id"], meta["env_kwargs"]
    except (KeyError, ValueError, TypeError) as e:  # UnicodeDecodeError is a ValueError
        raise DamagedAgent(f"cannot read agent metadata {where!r}: {e!r}") from e
    if not isinstance(env_id, str) or not isinstance(env_kwargs, dict):
        raise DamagedAgent(
            f"agent metadata {where!r} must hold an env_id string and an env_kwargs object, "
            f"got env_id {env_id!r} and env_kwargs {env_kwargs!r}"
        )
    return meta


def read_vec_normalize(snap: AgentSnapshot):
    """The ``VecNormalize`` of ``snap`` (:class:`DamagedAgent` where it does not unpickle to one)."""
    where = snap.where(VECNORM_FILE)
    try:
        vec_normalize = pickle.loads(snap.files[VECNORM_FILE])
    except Exception as e:  # a corrupt pickle can raise almost anything
        raise DamagedAgent(f"cannot read VecNormalize statistics {where!r}: {e!r}") from e
    if not hasattr(vec_normalize, "normalize_obs"):
        raise DamagedAgent(f"{where!r} holds a {type(vec_normalize).__name__}, not a VecNormalize")
    return vec_normalize
