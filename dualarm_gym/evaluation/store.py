"""Where episodes and results live: fingerprinted episode files in a results folder that one
evaluation at a time writes.

An evaluation writes, into its results folder, ``episodes/*.npz``: one file per episode (written
atomically; a rerun skips finished ones, so an interrupted evaluation resumes where it stopped).
Each file records its seed and contender and a fingerprint (:func:`fingerprint`) of the code, the
model files, the MuJoCo version, the backend, the env settings and, for a learned agent, its saved
files; a rerun recomputes any episode whose fingerprint differs, so results of other code are never
mixed in, and any file that does not hold a whole episode, or holds another seed's or contender's
(it is named in a warning). One evaluation at a time writes a results folder (:data:`LOCK_FILE`; a
second one is refused), and the summaries check every file again. An evaluation writes only into
a new or empty folder, or into a results folder of its own kind (:data:`RESULT_KINDS`), which it
resumes: its manifest (``.dualarm_results.json``) lists the files that evaluations wrote there, and
a folder holding any other file (a training run, a user's own files, another kind of evaluation's
results) is refused untouched, so that an evaluation never overwrites a file that it did not write.
"""

from __future__ import annotations

import hashlib
import io
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dualarm_gym import envs_assets, native
from dualarm_gym.errors import CorruptFile, choice_error
from dualarm_gym.evaluation.metrics import LOG_COLUMNS
from dualarm_gym.storage import (
    atomic_write_bytes,
    check_results_folder,
    claim_results_folder,
    folder_lock,
)

LOCK_FILE = ".dualarm-eval.lock"  # in the results folder, held while an evaluation writes it
# what a results folder holds, as its manifest (dualarm_gym.storage.RESULTS_MANIFEST) says: the
# J_R/J'_R comparison (dualarm-eval), the agent table (--agent), the ablation (--ablation), the
# held-out comparison (--heldout), or episodes alone (run_all called by itself)
RESULT_KINDS = ("eval", "agent_eval", "ablation", "heldout", "episodes")


# -- what an episode's numbers depend on -------------------------------------------------------


def _code_files() -> list[Path]:
    """The sources an episode's numbers depend on: this package's, its agents' and its models'."""
    from dualarm_gym import agents  # the agents' layer, above this one: only its file names

    root = Path(__file__).parent.parent  # all of dualarm_gym, not only the evaluation
    files = {*root.rglob("*.py"), *root.rglob("*.c"), *Path(agents.__file__).parent.glob("*.py")}
    files |= set(Path(envs_assets.__file__).parent.glob("*.xml"))
    return sorted(files)


def fingerprint(settings: str) -> str:
    """What an episode's numbers depend on: this package's sources and model files, the MuJoCo
    version, the step backend (numpy or compiled) and ``settings`` (the episode's env and agent)."""
    h = hashlib.sha256()
    for f in _code_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    backend = "native" if native.available()[0] else "numpy"
    h.update(f"mujoco {mujoco.__version__} backend {backend} {settings}".encode())
    return h.hexdigest()[:16]


# -- episode files -----------------------------------------------------------------------------


def episode_path(out_dir: Path, name: str, seed: int) -> Path:
    """The file of the episode of seed ``seed`` of the contender named ``name``."""
    return Path(out_dir) / "episodes" / f"{name}_s{seed}.npz"


EPISODE_ARRAYS = (
    "log",
    "diverged",
    "friction",
    "episode_return",
    "steps",
    "fingerprint",
    "seed",
    "contender",
)


class StaleEpisode(Exception):
    """An episode file made by other code or settings (another fingerprint), or by code that did
    not record its seed and contender; ``why`` completes "episode file <path> ..."."""

    def __init__(self, why: str):
        super().__init__(why)
        self.why = why


def _episode_problem(raw: dict[str, Any]) -> str | None:
    """What is wrong with the arrays of an episode file, or ``None``."""
    for name, value in raw.items():
        if not isinstance(value, np.ndarray):  # numpy hands back a member that is no .npy as bytes
            return f"{name!r} is not an array"
    log = raw["log"]
    if log.ndim != 2 or log.shape[1] != len(LOG_COLUMNS) or log.dtype.kind != "f":
        return f"'log' is a {log.dtype} array of shape {log.shape}, not (n, {len(LOG_COLUMNS)}) floats"
    if not np.isfinite(log).all():  # the step that diverged is never logged
        return f"'log' has {int((~np.isfinite(log)).sum())} non-finite values"
    if len(log) and not (log[0, 0] > 0 and (np.diff(log[:, 0]) > 0).all()):
        return "'log' times do not increase from above 0"
    kinds = {"diverged": "b", "friction": "f", "episode_return": "f", "steps": "iu", "fingerprint": "U",
             "seed": "iu", "contender": "U"}  # fmt: skip
    for name, kind in kinds.items():
        value = raw[name]
        if value.shape != () or value.dtype.kind not in kind:
            return f"{name!r} is a {value.dtype} array of shape {value.shape}, not a scalar of kind {kind!r}"
    if not np.isfinite(raw["friction"]) or int(raw["steps"]) < len(log):
        return f"friction {raw['friction']} or steps {raw['steps']} impossible for {len(log)} logged samples"
    return None


def read_episode(
    path: Path, key: str | None = None, contender: str | None = None, seed: int | None = None
) -> dict[str, Any]:
    """The checked contents of an episode file (:data:`EPISODE_ARRAYS`, scalars as Python values).

    Raises:
        FileNotFoundError: there is no such file.
        StaleEpisode: its fingerprint is not ``key``, or it records no seed and contender (when ``key``
            is given).
        CorruptFile: it does not read, or holds something that no episode leaves (wrong shapes
            or kinds, non-finite samples, times that do not increase), or the episode of another
            seed or contender than ``seed`` and ``contender`` (when given: a file copied over
            another); the message names it.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            if key is not None and "fingerprint" in z.files:
                found = z["fingerprint"]
                if isinstance(found, np.ndarray) and found.shape == () and str(found) != key:
                    raise StaleEpisode(
                        f"was made by other code or settings (fingerprint {found}, expected {key})"
                    )
            if key is not None and not {"seed", "contender"} <= set(z.files):
                raise StaleEpisode("was made by code that did not record its seed and contender")
            raw = {name: z[name] for name in EPISODE_ARRAYS}
    except (FileNotFoundError, StaleEpisode):
        raise
    except Exception as e:  # zipfile, numpy's format reader and the OS raise many kinds
        raise CorruptFile(f"episode file {path} is damaged: it does not read ({e!r})") from e
    problem = _episode_problem(raw)
    if problem is not None:
        raise CorruptFile(f"episode file {path} is damaged: {problem}")
    found = (str(raw["contender"]), int(raw["seed"]))
    if (contender is not None and found[0] != contender) or (seed is not None and found[1] != int(seed)):
        raise CorruptFile(
            f"episode file {path} holds the episode of seed {found[1]} of {found[0]!r}, not of seed "
            f"{seed} of {contender!r}: a file copied or renamed over it"
        )
    return {
        "log": raw["log"].astype(float),
        "diverged": bool(raw["diverged"]),
        "friction": float(raw["friction"]),
        "episode_return": float(raw["episode_return"]),
        "steps": int(raw["steps"]),
        "fingerprint": str(raw["fingerprint"]),
        "seed": found[1],
        "contender": found[0],
    }


def is_done(out_dir: Path, name: str, seed: int, key: str) -> bool:
    """An episode file of the contender ``name`` and ``seed`` that exists, reads, holds an episode
    and was made by the same code and settings. A damaged one, or one of another seed or contender,
    is named in a warning (it is then computed again)."""
    try:
        read_episode(episode_path(out_dir, name, seed), key, name, seed)
    except (FileNotFoundError, StaleEpisode):
        return False
    except CorruptFile as e:
        warnings.warn(f"{e}; computing it again", RuntimeWarning, stacklevel=2)
        return False
    return True


def atomic_savez(path: Path, **arrays) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


# -- the results folder ----------------------------------------------------------------------


@contextmanager
def results_folder(out_dir: str | Path, kind: str) -> Iterator[Path]:
    """Hold ``out_dir`` for an evaluation of ``kind`` (:data:`RESULT_KINDS`) while the block runs.

    A folder that holds files that no evaluation of ``kind`` wrote (a training run, a user's own
    files, another kind of evaluation) is refused before anything is made in it
    (:class:`~dualarm_gym.errors.StateError`, naming the folder and a few of those files); a
    second evaluation of the same folder is refused (:class:`~dualarm_gym.errors.FolderInUse`,
    naming the first one's pid) while this one runs, rather than mixing their episodes and
    summaries (:data:`LOCK_FILE`). Nested use by one thread is allowed.
    """
    if kind not in RESULT_KINDS:
        raise choice_error("results folder kind", kind, RESULT_KINDS)
    out_dir = Path(out_dir)
    check_results_folder(out_dir, kind, (LOCK_FILE,))  # a foreign folder: refused untouched
    with folder_lock(out_dir, LOCK_FILE, "evaluation"):
        claim_results_folder(out_dir, kind, (), (LOCK_FILE,))
        yield out_dir


def write_results(out_dir: str | Path, kind: str, contents: Mapping[str, bytes | str]) -> None:
    """Write ``contents`` (name relative to ``out_dir`` -> bytes, or text as UTF-8) into the
    results folder ``out_dir`` of ``kind``, each file atomically, recording them in its manifest
    first (:func:`results_folder`: a folder of other files is refused)."""
    with results_folder(out_dir, kind) as out:
        claim_results_folder(out, kind, list(contents), (LOCK_FILE,))
        for name, data in contents.items():
            atomic_write_bytes(out / name, data.encode("utf-8") if isinstance(data, str) else data)
