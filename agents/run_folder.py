"""The run folder of a training run: what it holds, who may write it, and its record of sessions.

A run folder holds::

    config.json        every setting of the run (env id and kwargs, PPO hyperparameters, seed,
                       total timesteps) and the history of its training sessions
    command.txt        the command line of each session, one a line
    tb/                TensorBoard logs
    checkpoints/step_<n>/   model.zip + vecnormalize.pkl + agent.json, every ``checkpoint_every``
                       steps, on Ctrl-C / SIGTERM / SIGHUP and at the end (the newest ``keep_checkpoints``)
    best/              the same three files for the best evaluation so far
    model.zip, vecnormalize.pkl, agent.json   the final model
    .dualarm-train.lock   locked while a session trains the run (a second session is refused)

Every file is written atomically (temporary file, then ``os.replace``), and a checkpoint folder is
renamed into place only once complete, so a killed run never leaves half a checkpoint; the
temporary files and folders a killed session leaves (``.<name>.<random>.tmp``) are removed by the
next session of the run.
"""

from __future__ import annotations

import datetime
import json
import re
import shutil
from pathlib import Path
from typing import Any, NoReturn

from dualarm_gym.agents.agent_files import META_FILE, MODEL_FILE, VECNORM_FILE
from dualarm_gym.agents.run_config import RunConfig
from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json, atomic_write_text, folder_lock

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
                          "tb", "checkpoints", "best"})  # fmt: skip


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
    state = "" if checkpoint_dirs(run_dir) else " (stopped before its first checkpoint: it starts again)"
    raise DualArmError(f"{str(run_dir)!r} already holds a run; continue it with --resume {run_dir}{state}")


def remove_stale_temp_files(run_dir: Path) -> None:
    """Remove what a killed session of the run left mid-write: the temporary files of
    :func:`~dualarm_gym.storage.atomic_write_bytes` and the folders of
    :func:`~dualarm_gym.agents.agent_files.write_agent_folder` (``.<name>.<random>.tmp``) for the names
    a run writes. Called while the run is held, so none of them is being written."""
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
    running session is recorded.
    """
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
