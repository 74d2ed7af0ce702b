"""The run folder of a training run: what it holds, who may write it, and its record of sessions.

A run folder holds::

    config.json        every setting of the run (env id and kwargs, PPO hyperparameters, seed,
                       total timesteps) and the history of its training sessions
    command.txt        the command line of each session, one a line
    tb/                TensorBoard logs
    checkpoints/step_<n>/   model.zip + vecnormalize.pkl + agent.json, every ``checkpoint_every``
                       steps, on Ctrl-C / SIGTERM / SIGHUP and at the end (the newest ``keep_checkpoints``)
    best/              the same three files for the best evaluation so far
    eval/evaluations.npz   every evaluation's step and episode returns (SB3's EvalCallback log)
    model.zip, vecnormalize.pkl, agent.json   the final model
    .dualarm-train.lock   locked while a session trains the run (a second session is refused)

Every writer and every cleaner of a run folder holds its lock (:func:`holding_run`): a training
session for its whole length, a sweep's trial while it decides whether to start, resume or clean
the folder, and each function here that writes or removes something takes it too (a nested hold
by the same thread is free). So nothing deletes a folder that a live session is training, even
before its first checkpoint. The kernel releases the lock of a killed session, so a session
recorded as ``"running"`` in a folder whose lock is free died without recording its end: the
next one to hold the folder marks it ``"crashed"`` (:func:`mark_crashed_sessions`).

Every file is written atomically (temporary file, then ``os.replace``), and a checkpoint folder is
renamed into place only once complete, so a killed run never leaves half a checkpoint; the
temporary files and folders a killed session leaves (``.<name>.<random>.tmp``) are removed by the
next session of the run.
"""

from __future__ import annotations

import datetime
import errno
import json
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

from dualarm_gym.agents.agent_files import META_FILE, MODEL_FILE, VECNORM_FILE
from dualarm_gym.agents.run_config import RunConfig
from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json, atomic_write_text, folder_lock, temporary_target

CHECKPOINT_PREFIX = "step_"
CONFIG_FILE = "config.json"
COMMAND_FILE = "command.txt"
RUN_LOCK_FILE = ".dualarm-train.lock"  # in the run folder, held while a session trains it


def default_run_dir(config: RunConfig, root: str | Path = "runs") -> Path:
    """``runs/<env>_<jacobian>_<seed>_<timestamp>``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    jac = config.env_kwargs.get("jacobian", "JR")
    return Path(root) / f"{config.env_id}_{jac}_{config.seed}_{stamp}"


def checkpoint_dirs(run_dir: str | Path) -> list[Path]:
    """The run's complete checkpoint folders, oldest first."""
    folder = Path(run_dir) / "checkpoints"
    found = []
    for p in folder.glob(f"{CHECKPOINT_PREFIX}*"):
        suffix = p.name[len(CHECKPOINT_PREFIX) :]
        if p.is_dir() and suffix.isdigit():
            found.append((int(suffix), p))
    return [p for _, p in sorted(found)]


def latest_checkpoint(run_dir: str | Path) -> Path:
    """The newest complete checkpoint folder of a run; an error if there is none."""
    found = checkpoint_dirs(run_dir)
    if not found:
        raise DualArmError(f"run {str(run_dir)!r} has no checkpoint to resume from (no checkpoints/step_*)")
    return found[-1]


def check_new_run_folder(run_dir: Path) -> None:
    """Nothing, where ``run_dir`` is new, empty or a run killed before its ``config.json``; else
    an error: the folder holds a run (continue it with ``--resume``) or is no training run folder
    (an evaluation's results, say)."""
    config = run_dir / CONFIG_FILE
    if config.exists():
        try:
            problem = _not_run_settings(json.loads(config.read_text(encoding="utf-8")))
        except (OSError, ValueError):  # a damaged config.json of a run: read_config names it
            problem = None
        if problem is not None:
            raise DualArmError(
                f"{str(run_dir)!r} is not a training run folder: {problem}; give another --run-dir"
            )
        _refuse_existing_run(run_dir)
    if run_dir.is_dir():
        foreign = sorted(p.name for p in run_dir.iterdir() if p.name not in _RUN_ENTRIES and p.name[0] != ".")
        if foreign:
            raise DualArmError(
                f"{str(run_dir)!r} is not a training run folder: it holds {foreign[:8]}, which a training "
                f"run does not write (a run writes {sorted(_RUN_ENTRIES)}); give a new or empty --run-dir"
            )


# What a run folder holds (the module's docstring), besides temporary files
_RUN_ENTRIES = frozenset({CONFIG_FILE, COMMAND_FILE, RUN_LOCK_FILE, MODEL_FILE, VECNORM_FILE, META_FILE,
                          "tb", "checkpoints", "best", "eval"})  # fmt: skip


def _not_run_settings(data: Any) -> str | None:
    """Why the parsed ``config.json`` ``data`` is not a training run's (``None``: it is one)."""
    if isinstance(data, dict) and {"env_id", "ppo"} <= set(data):
        return None
    has = (
        f"it has the keys {sorted(data)[:12]}"
        if isinstance(data, dict)
        else f"it is a JSON {type(data).__name__}"
    )
    return f"its {CONFIG_FILE} holds no training settings (no 'env_id' and 'ppo'; {has})"


def _refuse_existing_run(run_dir: Path) -> NoReturn:
    # a live session's folder: FolderInUse names its pid; else its unrecorded ends are crashes
    with holding_run(run_dir):
        crashed = mark_crashed_sessions(run_dir)
    state = "" if checkpoint_dirs(run_dir) else " (stopped before its first checkpoint: it starts again)"
    ended = f"; its session(s) {crashed} had crashed (marked so in its {CONFIG_FILE})" if crashed else ""
    raise DualArmError(
        f"{str(run_dir)!r} already holds a run{ended}; continue it with --resume {run_dir}{state}"
    )


def remove_stale_temp_files(run_dir: Path) -> None:
    """Remove what a killed session of the run left mid-write: the temporary files of
    :func:`~dualarm_gym.storage.atomic_write_bytes` and the folders of
    :func:`~dualarm_gym.agents.agent_files.write_agent_folder` (``.<name>.<random>.tmp``) for the names
    a run writes. Holds the run, so none of them is being written."""
    with holding_run(run_dir):
        _remove_stale_temp_files(run_dir)


def _remove_stale_temp_files(run_dir: Path) -> None:
    names = "|".join(re.escape(n) for n in sorted(_RUN_ENTRIES - {RUN_LOCK_FILE, "tb", "checkpoints"}))
    patterns = {run_dir: re.compile(rf"\.({names})\..+\.tmp"),
                run_dir / "checkpoints": re.compile(rf"\.{CHECKPOINT_PREFIX}\d+\..+\.tmp")}  # fmt: skip
    removed = []
    for folder, pattern in patterns.items():
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            if not pattern.fullmatch(p.name):
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p.relative_to(run_dir).as_posix())
    if removed:
        say(f"removed the temporary files of an interrupted session from {run_dir}: {sorted(removed)}")


def holding_run(run_dir: Path):
    """One training session at a time per run folder (:func:`dualarm_gym.storage.folder_lock` on
    :data:`RUN_LOCK_FILE`): a second one would write its checkpoints and config.json beside the
    first's."""
    return folder_lock(run_dir, RUN_LOCK_FILE, "training session")


# what a full disk, a read-only or a foreign folder gives a write
_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG})


@contextmanager
def naming_write_errors(run_dir: Path) -> Iterator[None]:
    """An ``OSError`` of writing the run folder (a full disk, a read-only folder, one of another
    user) raised in the block, as a :class:`~dualarm_gym.errors.DualArmError` naming the folder,
    the file and the system's error; other errors pass as they are."""
    try:
        yield
    except OSError as e:
        inside = e.filename is not None and os.path.abspath(e.filename).startswith(
            os.path.join(os.path.abspath(run_dir), "")
        )
        if e.errno not in _WRITE_ERRNOS and not inside:
            raise
        where = f" ({e.filename})" if e.filename else ""
        again = (
            f"; then continue it with: dualarm-train --resume {run_dir}"
            if (Path(run_dir) / CONFIG_FILE).is_file()
            else ""
        )
        raise DualArmError(
            f"cannot write the run folder {str(run_dir)!r}: {e.strerror or e}{where}; free space "
            f"on its disk or give a --run-dir this user can write{again}"
        ) from e


def mark_crashed_sessions(run_dir: Path) -> list[Any]:
    """Mark the sessions that ``config.json`` records as ``"running"`` as ``"crashed"``; return
    their ids.

    Holds the run (a live session's folder: :class:`~dualarm_gym.errors.FolderInUse`), so no
    session of it is running now: a ``"running"`` record is one whose process died (SIGKILL, a
    power cut, a disk that could not take its last record) before recording its end.
    """
    path = Path(run_dir) / CONFIG_FILE
    with holding_run(Path(run_dir)):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):  # none yet, or damaged (read_config names it)
            return []
        sessions = data.get("sessions") if isinstance(data, dict) else None
        if not isinstance(sessions, list):
            return []
        seen = datetime.datetime.now().isoformat(timespec="seconds")
        crashed = []
        for s in sessions:
            if isinstance(s, dict) and s.get("status") == "running":
                s.update(status="crashed", crash_seen=seen)
                crashed.append(s.get("session"))
        if crashed:
            atomic_write_json(path, data)
            say(f"{run_dir}: session(s) {crashed} ended unrecorded (the process died): marked 'crashed'")
        return crashed


def clear_partial_run(run_dir: Path) -> None:
    """Empty ``run_dir``, a run stopped before its first checkpoint (nothing to resume from), so
    that it starts again: remove what a run writes (module docstring) and the temporaries of its
    killed writes, and keep its lock, which the caller holds. Holds the run: a live session's
    folder is :class:`~dualarm_gym.errors.FolderInUse`, and nothing is removed.

    Raises:
        DualArmError: the folder holds files that a run does not write (nothing is removed).
    """
    with holding_run(run_dir):
        entries = [p for p in run_dir.iterdir() if p.name != RUN_LOCK_FILE]
        foreign = sorted(p.name for p in entries if not _is_run_entry(p.name))
        if foreign:
            raise DualArmError(
                f"{str(run_dir)!r} is not a training run folder: it holds {foreign[:8]}, which a training "
                f"run does not write (a run writes {sorted(_RUN_ENTRIES)}); nothing was removed"
            )
        for p in entries:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()


def _is_run_entry(name: str) -> bool:
    """A name a run writes at its folder's top, or the temporary file of one."""
    target = temporary_target(name)
    return name in _RUN_ENTRIES or (target is not None and target in _RUN_ENTRIES)


def read_config(run_dir: str | Path) -> RunConfig:
    """The config of an existing run folder."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise DualArmError(f"run folder {str(run_dir)!r} does not exist")
    path = run_dir / CONFIG_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise DualArmError(f"{str(run_dir)!r} is not a training run folder: it has no {CONFIG_FILE}") from e
    except (OSError, ValueError) as e:
        raise DualArmError(f"cannot read {str(path)!r}: {e!r}") from e
    problem = _not_run_settings(data)
    if problem is not None:
        raise DualArmError(f"{str(run_dir)!r} is not a training run folder: {problem}")
    try:
        return RunConfig.from_dict(data)
    except (ValueError, KeyError, TypeError) as e:
        raise DualArmError(f"cannot read {str(path)!r}: {e!r}") from e


def record_session(
    run_dir: Path, config: RunConfig, command: str | None, entry: dict[str, Any]
) -> dict[str, Any]:
    """Write the run's settings and ``entry``, the record of a training session, into its
    ``config.json``; return the entry as recorded.

    An entry without a ``"session"`` id is a new session: it gets the next id (1, 2, ...: one
    more than the sessions recorded, so ids never repeat) and is added to the record. An entry
    with an id replaces that session's record (its end). A start time cannot tell sessions
    apart: two can start in the same second. ``command`` is added to ``command.txt`` when a
    running session is recorded. Holds the run.
    """
    with holding_run(run_dir):
        return _record_session(run_dir, config, command, entry)


def _record_session(
    run_dir: Path, config: RunConfig, command: str | None, entry: dict[str, Any]
) -> dict[str, Any]:
    path = run_dir / CONFIG_FILE
    data = json.loads(path.read_text()) if path.is_file() else {}
    sessions = data.get("sessions", [])
    if "session" not in entry:
        entry = {"session": len(sessions) + 1, **entry}
        sessions.append(entry)
    else:
        same = [i for i, s in enumerate(sessions) if s.get("session") == entry["session"]]
        if same:
            sessions[same[-1]] = entry
        else:
            sessions.append(entry)
    atomic_write_json(path, {**data, **config.to_dict(), "sessions": sessions})
    if command is not None and entry.get("status") == "running":
        cmd_path = run_dir / COMMAND_FILE
        old = cmd_path.read_text() if cmd_path.is_file() else ""
        atomic_write_text(cmd_path, old + command + "\n")
    return entry
