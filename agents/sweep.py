"""Training sweeps over seeds and hyperparameters, as Ray Tune trials.

Each trial is one ordinary training run (:func:`dualarm_gym.agents.training.train`) in its own
run folder ``<root>/<env>_s<seed>[_<name>=<value>...]``, the same folders ``dualarm-train``
writes (config, command, checkpoints, best, final model). A trial is idempotent: a run finished
at its trial's budget (``total_timesteps``) or beyond is reported and left alone, a run with
checkpoints, or one finished short of a larger budget, is resumed from the newest one
(:func:`~dualarm_gym.agents.training.resume`) up to the budget, anything else starts afresh. So a
sweep that was killed (driver, workers, machine) resumes by running the same command again, and
the same command with a larger ``timesteps`` trains every trial on to it. Tune's own experiment
state (``<root>/_tune``) is restored when it holds the same trials (the same configs); otherwise
it is started anew, since a restored experiment never runs again a trial it has finished. The run
folders carry the rest. Needs the ``[ray]`` extra.

One sweep at a time runs on a root (:data:`SWEEP_LOCK_FILE`: a second is refused, naming the
first), and each trial holds its run folder's lock while it decides and trains
(:func:`run_trial`): a folder that a live session trains is never cleaned or resumed under it.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dualarm_gym.agents import run_folder, training
from dualarm_gym.agents.agent_files import MODEL_FILE
from dualarm_gym.agents.run_config import check_batch
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json, folder_lock

SWEEP_FILE = "sweep.json"
TUNE_DIR = "_tune"
TRIALS_FILE = "trials.json"  # in TUNE_DIR: the trials of the experiment stored there
SWEEP_LOCK_FILE = ".dualarm-sweep.lock"  # in the root, held while a sweep runs there


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep: its folder and its complete run config."""

    name: str
    run_dir: Path
    config: training.RunConfig
    overrides: dict[str, Any]


def _tag(value: Any) -> str:
    text = "-".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
    return "".join(ch if ch.isalnum() or ch in ".-" else "_" for ch in text)


def trials(
    env_id: str,
    root: str | Path,
    seeds: Sequence[int] = (0,),
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    timesteps: int | None = None,
    hyperparams: str | Path = training.DEFAULT_HYPERPARAMS,
    n_envs: int | None = None,
    vec_env: str = "batch",
    n_threads: int | None = None,
) -> list[Trial]:
    """The sweep's trials: every seed with every combination of the ``grid``'s values.

    Args:
        env_id: a dual-arm env id.
        root: the folder that holds the trials' run folders.
        seeds: training seeds.
        grid: PPO hyperparameter name (a key of the hyperparameter file) -> values to try.
        timesteps, hyperparams, n_envs, vec_env, n_threads: as :func:`training.make_config`.
    """
    grid = dict(grid or {})
    valid = [f.name for f in dataclasses.fields(training.PPOSettings)]
    unknown = sorted(set(grid) - set(valid))
    if unknown:
        raise DualArmError(f"unknown hyperparameter(s) {unknown} in the sweep grid; valid ones: {valid}")
    for name, values in grid.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise DualArmError(f"grid[{name!r}] must be a non-empty list of values, got {values!r}")
    if not seeds:
        raise DualArmError("give at least one seed")
    root = Path(root).resolve()
    out = []
    names = sorted(grid)
    for seed in seeds:
        base = training.make_config(
            env_id, seed=int(seed), timesteps=timesteps, n_envs=n_envs, hyperparams=hyperparams,
            vec_env=vec_env, n_threads=n_threads,
        )  # fmt: skip
        for combo in itertools.product(*(grid[n] for n in names)):
            overrides = dict(zip(names, combo, strict=True))
            ppo = training.PPOSettings.from_dict({**base.ppo.to_dict(), **overrides}, source="sweep grid")
            config = dataclasses.replace(base, ppo=ppo)
            if "n_envs" in overrides:
                config = dataclasses.replace(config, n_envs=ppo.n_envs)
            check_batch(config)
            tag = "".join(f"_{n}={_tag(v)}" for n, v in overrides.items())
            name = f"{env_id}_s{seed}{tag}"
            out.append(Trial(name, root / name, config, overrides))
    return out


def run_trial(config: training.RunConfig, run_dir: str | Path) -> dict[str, Any]:
    """Train, resume or report one run folder (idempotent); returns the trial's result.

    A run finished short of ``config.total_timesteps`` (a rerun with a larger budget) goes on
    from its newest checkpoint to it; one finished at that budget or beyond is left alone.

    The folder is held (its run lock) from the look at it to the end of its training: a folder
    that a live session trains (a ``dualarm-train`` in it, another sweep's trial) is
    :class:`~dualarm_gym.errors.FolderInUse` and left as it is, even before its first
    checkpoint; a session that crashed is marked so before the folder is cleaned or resumed.
    """
    run_dir = Path(run_dir)
    with run_folder.holding_run(run_dir):
        run_folder.mark_crashed_sessions(run_dir)
        status = _status(run_dir, config.total_timesteps)
        if status == "partial":  # killed before its first checkpoint: nothing to resume from
            run_folder.clear_partial_run(run_dir)
            status = "new"
        if status == "new":
            training.train(config, run_dir, progress=False, command="dualarm-sweep (trial)")
        elif status == "checkpointed":
            training.resume(run_dir, config.total_timesteps, progress=False, command="dualarm-sweep (resume)")
    return _result(run_dir, config.total_timesteps)


def _status(run_dir: Path, total_timesteps: int) -> str:
    """``"new"``, ``"partial"`` (a config but no checkpoint), ``"checkpointed"`` (to be resumed:
    stopped, or finished short of ``total_timesteps``) or ``"done"`` (finished at
    ``total_timesteps`` or beyond)."""
    if not (run_dir / training.CONFIG_FILE).is_file():
        written = run_dir.is_dir() and any(p.name != training.RUN_LOCK_FILE for p in run_dir.iterdir())
        return "partial" if written else "new"
    sessions = json.loads((run_dir / training.CONFIG_FILE).read_text()).get("sessions", [])
    finished = bool(sessions) and sessions[-1].get("status") == "done" and (run_dir / MODEL_FILE).is_file()
    if finished and int(sessions[-1].get("to_timesteps", 0)) >= total_timesteps:
        return "done"
    return "checkpointed" if training.checkpoint_dirs(run_dir) else "partial"


def _result(run_dir: Path, total_timesteps: int) -> dict[str, Any]:
    data = json.loads((run_dir / training.CONFIG_FILE).read_text())
    sessions = data.get("sessions", [])
    best = run_dir / "best" / "agent.json"
    return {
        "run_dir": str(run_dir),
        "num_timesteps": int(sessions[-1].get("to_timesteps", 0)) if sessions else 0,
        "total_timesteps": int(total_timesteps),
        "sessions": len(sessions),
        "train_seconds": float(sum(s.get("seconds", 0.0) for s in sessions)),
        "eval_mean_reward": json.loads(best.read_text()).get("eval_mean_reward") if best.is_file() else None,
        "status": _status(run_dir, total_timesteps),
    }


def _same_trials(path: Path, specs: list[dict[str, Any]]) -> bool:
    """Whether ``path`` (:data:`TRIALS_FILE`) records ``specs``, the trials of this sweep."""
    try:
        stored = json.loads(path.read_text())["trials"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return bool(stored == json.loads(json.dumps(specs)))


def _trainable(params: dict[str, Any]) -> None:
    """Tune's function trainable: one trial (imports here: it runs in a Ray worker)."""
    from ray import tune

    spec = params["trial"]
    tune.report(run_trial(training.RunConfig.from_dict(spec["config"]), spec["run_dir"]))


def sweep(
    trial_list: Sequence[Trial],
    root: str | Path,
    *,
    cpus_per_trial: int = 2,
    max_concurrent: int | None = None,
    ray_address: str | None = None,
    num_cpus: int | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the trials through Ray Tune; returns each trial's result, also written to
    ``<root>/sweep.json``.

    Args:
        trial_list: from :func:`trials`.
        root: the folder of the run folders; Tune's experiment state goes to ``<root>/_tune``.
        cpus_per_trial: CPUs Tune reserves for a trial (its batched env's native threads, unless
            the trials' configs fix ``n_threads``).
        max_concurrent: trials at once (default: as many as the CPUs allow).
        ray_address: a cluster to join (``"auto"``, ``"ray://host:10001"``); ``None``: an embedded
            local Ray with ``num_cpus`` CPUs (default all), unless one is running already.
        num_cpus: the embedded Ray's CPUs.

    Raises:
        FolderInUse: another sweep runs on ``root`` (its Tune state and ``sweep.json`` are that
            sweep's while it runs); the message names its pid.
    """
    root = Path(root).resolve()
    with folder_lock(root, SWEEP_LOCK_FILE, "sweep"):
        return _sweep(trial_list, root, cpus_per_trial, max_concurrent, ray_address, num_cpus)


def _sweep(
    trial_list: Sequence[Trial],
    root: Path,
    cpus_per_trial: int,
    max_concurrent: int | None,
    ray_address: str | None,
    num_cpus: int | None,
) -> list[dict[str, Any]]:
    import ray
    from ray import tune

    specs = []
    for t in trial_list:
        config = t.config
        if config.n_threads is None:  # a trial's native threads: the CPUs Tune gives it
            config = dataclasses.replace(config, n_threads=cpus_per_trial)
        specs.append({"name": t.name, "run_dir": str(t.run_dir), "config": config.to_dict()})
    started = not ray.is_initialized()
    if started:
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        trainable = tune.with_resources(_trainable, {"cpu": cpus_per_trial})
        experiment = root / TUNE_DIR / "sweep"
        param_space = {"trial": tune.grid_search(specs)}
        if not _same_trials(root / TUNE_DIR / TRIALS_FILE, specs):
            # Other trials, or other budgets: a restored experiment would report its finished
            # trials as they were, so it starts anew (the run folders keep what was trained)
            shutil.rmtree(experiment, ignore_errors=True)
            atomic_write_json(root / TUNE_DIR / TRIALS_FILE, {"trials": specs})
        if tune.Tuner.can_restore(str(experiment)):
            tuner = tune.Tuner.restore(
                str(experiment),
                trainable,
                resume_unfinished=True,
                restart_errored=True,
                param_space=param_space,
            )
        else:
            tuner = tune.Tuner(
                trainable,
                param_space=param_space,
                tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent),
                run_config=tune.RunConfig(name="sweep", storage_path=str(root / TUNE_DIR), verbose=0),
            )
        tuner.fit()
    finally:
        if started:
            ray.shutdown()
    # the run folders are the record: read every trial's result from its own folder
    results = [{"trial": t.name, "seed": t.config.seed, "overrides": t.overrides,
                **_result(t.run_dir, t.config.total_timesteps)}
               if (t.run_dir / training.CONFIG_FILE).is_file() else
               {"trial": t.name, "seed": t.config.seed, "overrides": t.overrides, "status": "new"}
               for t in trial_list]  # fmt: skip
    atomic_write_json(root / SWEEP_FILE, {"trials": results})
    return results
