"""Where episodes and results live: fingerprinted episode files in a results folder that one
evaluation at a time writes.

An evaluation writes, into its results folder, ``episodes/*.npz``: one file per episode (written
atomically; a rerun skips finished ones, so an interrupted evaluation resumes where it stopped).
Each file records its seed and contender and a fingerprint (:func:`fingerprint`) of the code, the
model files (every file under ``envs_assets``, and every file a user's scene loads:
:func:`scene_settings`), the MuJoCo version, the backend, the env settings and, for a learned agent, its saved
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
import json
import os
import sys
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import mujoco
import numpy as np

from dualarm_gym import envs_assets, native
from dualarm_gym.errors import CorruptFile, DualArmError, choice_error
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
RESULT_KINDS = ("eval", "agent_eval", "ablation", "heldout", "insertion", "episodes")


# -- what an episode's numbers depend on -------------------------------------------------------


def _code_files() -> list[Path]:
    """The sources an episode's numbers depend on: this package's, its agents' and its models'
    (every file under ``envs_assets``: the scenes, the arm models under ``robots/`` and their
    meshes)."""
    from dualarm_gym import agents  # the agents' layer, above this one: only its file names

    root = Path(__file__).parent.parent  # all of dualarm_gym, not only the evaluation
    files = {*root.rglob("*.py"), *root.rglob("*.c"), *Path(agents.__file__).parent.glob("*.py")}
    assets = Path(envs_assets.__file__).parent
    files |= {f for f in assets.rglob("*") if f.is_file() and "__pycache__" not in f.parts}
    return sorted(files)


_DIGESTS: dict[tuple[str, int, int], str] = {}  # (path, mtime [ns], size [bytes]) -> sha256


def file_digest(path: Path) -> str:
    """The sha256 of the file at ``path``, read again only when its time or size changed."""
    st = os.stat(path)
    key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _DIGESTS[key]


def fingerprint(settings: str) -> str:
    """What an episode's numbers depend on: this package's sources and model files, the MuJoCo
    version, the step backend (numpy or compiled) and ``settings`` (the episode's env and agent)."""
    h = hashlib.sha256()
    for f in _code_files():
        h.update(f.name.encode())
        h.update(file_digest(f).encode())
    backend = "native" if native.available()[0] else "numpy"
    h.update(f"mujoco {mujoco.__version__} backend {backend} {settings}".encode())
    return h.hexdigest()[:16]


# the attributes of MJCF elements that name a file MuJoCo reads (textures: also a cube's six)
_FILE_ATTRIBUTES = ("file", *(f"file{side}" for side in ("right", "left", "up", "down", "front", "back")))


def mjcf_files(path: str | Path) -> list[Path]:
    """Every file that MuJoCo reads to compile the MJCF file ``path``: itself, its ``<include>``
    files (recursively) and the files its elements name (meshes, textures, height fields, skins,
    attached models), resolved as MuJoCo resolves them (against the including file's folder and
    the main file's, and for assets the compiler's ``meshdir`` / ``texturedir`` / ``assetdir``).
    A name found in more than one place gives every file found: more than is read, never less.
    """
    main = Path(path).resolve()
    found: dict[Path, None] = {}
    dirs: dict[str, str] = {}

    def visit(file: Path) -> None:
        if file in found:
            return
        found[file] = None
        try:
            root = ElementTree.parse(file).getroot()
        except (OSError, ElementTree.ParseError):  # MuJoCo's own error says what is wrong
            return
        for compiler in root.iter("compiler"):
            for key in ("meshdir", "texturedir", "assetdir"):
                if compiler.get(key) is not None:
                    dirs[key] = str(compiler.get(key))
        for element in root.iter():
            for attribute in _FILE_ATTRIBUTES:
                name = element.get(attribute)
                if not name:
                    continue
                bases = {file.parent, main.parent}
                if element.tag not in ("include", "model"):  # an asset: the compiler's folders
                    bases |= {main.parent / d for d in dirs.values()} | {
                        file.parent / d for d in dirs.values()
                    }
                for base in bases:
                    candidate = (base / name).resolve()
                    if candidate.is_file():
                        if element.tag in ("include", "model"):
                            visit(candidate)
                        else:
                            found[candidate] = None

    visit(main)
    return [f for f in found if f.is_file()]


def scene_files(env_id: str, env_kwargs: Mapping[str, Any]) -> list[Path]:
    """The MJCF files (and what they take in, :func:`mjcf_files`) of the scene that
    ``gym.make(env_id, **env_kwargs)`` compiles: the task's scene on the LWR pair, or the scene
    file of a registered robot (:func:`dualarm_gym.robots.register_robot`: a user's own MJCF).
    The shipped arm models lie under ``envs_assets``, which :func:`fingerprint` covers whole."""
    import gymnasium as gym

    from dualarm_gym import robots
    from dualarm_gym.model import scene_path
    from dualarm_gym.tasks import get_task

    try:
        task_name = env_kwargs.get("task", gym.spec(env_id).kwargs.get("task"))
        task = get_task(task_name)
        robot_model = env_kwargs.get("robot_model", robots.LWR)
        robot = robots.get_robot(str(getattr(robot_model, "name", robot_model)))
        return mjcf_files(scene_path(task.scene if robot is None else robot.scenes[task.scene]))
    except (gym.error.Error, DualArmError, KeyError, TypeError):  # the env refuses it when made
        return []


def scene_settings(env_id: str, env_kwargs: Mapping[str, Any]) -> str:
    """What of an episode's scene is not in the package's files: the content of every model file
    the scene loads (:func:`scene_files`, a user's own MJCF among them) and, for a registered
    robot, its start poses and description (held in this process, not in a file)."""
    from dualarm_gym import robots

    assets = Path(envs_assets.__file__).parent.resolve()
    parts = [  # by name and content, not by where the package lies (the shipped ones are code files)
        f"{f.name} {file_digest(f)}" for f in scene_files(env_id, env_kwargs) if assets not in f.parents
    ]
    robot_model = env_kwargs.get("robot_model", robots.LWR)
    try:
        robot = robots.get_robot(str(getattr(robot_model, "name", robot_model)))
    except DualArmError:
        robot = None
    if robot is not None:
        poses = {
            t: {side: [float(x) for x in q] for side, q in p.items()} for t, p in robot.start_poses.items()
        }
        parts.append(f"start poses {json.dumps(poses, sort_keys=True)} description {robot.description!r}")
    return "; ".join(parts)


# -- episode files -----------------------------------------------------------------------------


def episode_path(out_dir: Path, name: str, seed: int) -> Path:
    """The file of the episode of seed ``seed`` of the contender named ``name``."""
    return Path(out_dir) / "episodes" / f"{name}_s{seed}.npz"


MAX_SEED = int(np.iinfo(np.int64).max)  # an episode file records its seed as an int64


def check_seeds(seeds) -> list[int]:
    """``seeds`` as ints, each in ``[0, MAX_SEED]`` (:class:`~dualarm_gym.errors.DualArmError`
    naming the first one outside, and the range)."""
    out = [int(s) for s in seeds]
    for s in out:
        if not 0 <= s <= MAX_SEED:
            raise DualArmError(f"seed {s} is outside the seeds an episode file records: 0 to {MAX_SEED}")
    return out


EPISODE_ARRAYS = (
    "log",
    "diverged",
    "friction",
    "episode_return",
    "steps",
    "success",
    "end_time",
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
    kinds = {"diverged": "b", "friction": "f", "episode_return": "f", "steps": "iu", "success": "b",
             "end_time": "f", "fingerprint": "U", "seed": "iu", "contender": "U"}  # fmt: skip
    for name, kind in kinds.items():
        value = raw[name]
        if value.shape != () or value.dtype.kind not in kind:
            return f"{name!r} is a {value.dtype} array of shape {value.shape}, not a scalar of kind {kind!r}"
    if raw["success"] and (raw["diverged"] or not np.isfinite(raw["end_time"]) or raw["end_time"] <= 0):
        return f"a success of a diverged episode or at time {raw['end_time']}"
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
        "success": bool(raw["success"]),
        "end_time": float(raw["end_time"]),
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


CONFIG_FILE = "config.json"  # a results folder's settings and fingerprints, written before its episodes


def settings_key(config: Mapping[str, Any]) -> str:
    """The digest of a run's ``config`` (its settings and fingerprints; not the command that gave
    them), which each of its summaries records: a summary whose key is not its folder's
    ``config.json``'s is another run's."""
    kept = {k: v for k, v in config.items() if k not in ("command", "key")}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:16]


def start_run(out_dir: Path, kind: str, config: Mapping[str, Any]) -> dict[str, Any]:
    """Record ``config`` (with its :func:`settings_key` as ``"key"``) as ``out_dir``'s
    ``config.json``, before any episode runs; returns what was written.

    Where the folder holds the summaries of a run of other settings or code (its ``config.json``
    records another key, or none), they are removed first (every file the manifest lists outside
    ``episodes/``; the episodes stay, checked by their fingerprints), and a note on stderr names
    the settings that differ: an interrupted run never leaves a summary that disagrees with its
    ``config.json``. The caller holds the folder (:func:`results_folder`).
    """
    out_dir = Path(out_dir)
    doc = {**config, "key": settings_key(config)}
    try:
        old = json.loads((out_dir / CONFIG_FILE).read_text())
    except (OSError, ValueError):
        old = None
    own = check_results_folder(out_dir, kind, (LOCK_FILE,))
    stale = [n for n in own if not n.startswith("episodes/") and n != CONFIG_FILE and (out_dir / n).exists()]
    if stale and (not isinstance(old, dict) or old.get("key") != doc["key"]):
        if isinstance(old, dict):
            changed = sorted(k for k in {*old, *doc} - {"command", "key"} if old.get(k) != doc.get(k))
            why = f"its settings differ in {changed}"
        else:
            why = f"it records no settings ({CONFIG_FILE})"
        for name in stale:
            (out_dir / name).unlink(missing_ok=True)
        print(
            f"{out_dir}: the summaries of an earlier run removed ({', '.join(stale)}): {why}; "
            "this run writes its own",
            file=sys.stderr,
        )
    write_results(out_dir, kind, {CONFIG_FILE: json.dumps(doc, indent=2, default=str)})
    return doc
