"""Training residual-gain PPO policies: config, run folders, checkpoints, resume.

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

import dataclasses
import datetime
import difflib
import functools
import json
import math
import multiprocessing
import numbers
import pickle
import re
import shutil
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
import yaml

import dualarm_gym  # noqa: F401  (registers the env ids, also in SubprocVecEnv workers)
import dualarm_gym.train
from dualarm_gym.agents._files import (
    META_FILE,
    MODEL_FILE,
    VECNORM_FILE,
    atomic_write_json,
    atomic_write_text,
    write_agent_files,
    write_agent_folder,
)
from dualarm_gym.envs import ENV_IDS
from dualarm_gym.envs.vector import default_threads
from dualarm_gym.errors import DualArmError
from dualarm_gym.files import folder_lock, say

DEFAULT_HYPERPARAMS = Path(dualarm_gym.train.__file__).resolve().parent / "hyperparams" / "ppo.yml"
CHECKPOINT_PREFIX = "step_"
ENV_KWARG_OPTIONS = ("jacobian", "control_hz", "gains", "episode_seconds")
CONFIG_FILE = "config.json"
COMMAND_FILE = "command.txt"
RUN_LOCK_FILE = ".dualarm-train.lock"  # in the run folder, held while a session trains it
VEC_ENVS = ("batch", "subproc", "dummy")
# Seeds: a run's first session resets env ``rank`` with ``seed + rank``, its evaluation env with
# ``seed + EVAL_ENV_SEED_OFFSET``; a resumed session starting at step T with
# ``seed + RESUME_SEED_OFFSET + T + rank``. The evaluation scores EVALUATION_SEEDS by default
# (``dualarm-eval --agent``: 1000-1019, ``--heldout``: 1000-1029), which a run of seed 0-9 never uses.
EVAL_ENV_SEED_OFFSET = 10_000
RESUME_SEED_OFFSET = 1_000_000
EVALUATION_SEEDS = range(1000, 1030)


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """PPO hyperparameters and the training schedule, as given in ``dualarm_gym/train/hyperparams/ppo.yml``.

    Every field is required there (the YAML is the one place defaults live).

    Attributes:
        n_timesteps: default total env steps of a run (``--timesteps`` overrides it).
        n_steps: env steps per env per rollout; batch_size: minibatch size; n_epochs: passes
            over each rollout.
        learning_rate, gamma, gae_lambda, clip_range, ent_coef, vf_coef, max_grad_norm: PPO's.
        net_arch: hidden layer sizes of the (separate) policy and value MLPs.
        activation: ``"tanh"`` or ``"relu"``.
        log_std_init: initial log standard deviation of the Gaussian policy, in action units.
        norm_obs, norm_reward, clip_obs: VecNormalize's settings (its gamma is PPO's).
        checkpoint_every: env steps between checkpoints; keep_checkpoints: how many to keep.
        eval_every: env steps between evaluations; n_eval_episodes: episodes per evaluation.
        n_envs: default number of parallel envs (``--n-envs`` overrides it).
        stagger_starts: spread the batched envs over the episode at the start of a session
            (:class:`~dualarm_gym.agents.vec_env.BatchedVecEnv`'s ``stagger``; batched env only).
        torch_threads: torch threads for PPO's updates (the policy is built on one thread
            whatever this says, so that a seed gives one initial policy on any machine).
    """

    n_timesteps: int
    n_steps: int
    batch_size: int
    n_epochs: int
    learning_rate: float
    gamma: float
    gae_lambda: float
    clip_range: float
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    net_arch: tuple[int, ...]
    activation: str
    log_std_init: float
    norm_obs: bool
    norm_reward: bool
    clip_obs: float
    checkpoint_every: int
    keep_checkpoints: int
    eval_every: int
    n_eval_episodes: int
    n_envs: int
    torch_threads: int
    stagger_starts: bool

    def __post_init__(self):
        # Each field checked and stored as a plain Python value (numpy scalars are accepted; a
        # string where a number or a bool belongs, as YAML gives for "false" or 3e-4, is an error).
        checked: dict[str, Any] = {}
        for name in ("n_timesteps", "n_steps", "n_epochs", "checkpoint_every", "keep_checkpoints",
                     "eval_every", "n_eval_episodes", "n_envs", "torch_threads"):  # fmt: skip
            checked[name] = _int_value(name, getattr(self, name), 1)
        checked["batch_size"] = _int_value("batch_size", self.batch_size, 2)  # SB3 needs more than 1
        for name, low, open_low in (("learning_rate", 0, True), ("clip_range", 0, True),
                                    ("vf_coef", 0, True), ("max_grad_norm", 0, True),
                                    ("clip_obs", 0, True), ("ent_coef", 0, False),
                                    ("log_std_init", None, False)):  # fmt: skip
            checked[name] = _float_value(name, getattr(self, name), low, open_low)
        for name in ("gamma", "gae_lambda"):
            checked[name] = _float_value(name, getattr(self, name), 0, True, high=1)
        for name in ("norm_obs", "norm_reward", "stagger_starts"):
            checked[name] = _bool_value(name, getattr(self, name))
        arch = self.net_arch
        if (
            isinstance(arch, (str, bytes))
            or not isinstance(arch, Sequence)
            or not arch
            or not all(isinstance(n, numbers.Integral) and not isinstance(n, (bool, np.bool_)) and n > 0
                       for n in arch)
        ):  # fmt: skip
            shown = list(arch) if isinstance(arch, Sequence) and not isinstance(arch, str) else arch
            raise DualArmError(f"net_arch must be a list of positive ints, got {shown!r}")
        checked["net_arch"] = tuple(int(n) for n in arch)
        if self.activation not in _ACTIVATIONS:
            raise DualArmError(
                f"unknown activation {self.activation!r}; valid choices: {sorted(_ACTIVATIONS)}"
            )
        checked["activation"] = str(self.activation)
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(
        cls, values: dict[str, Any], source: str = "hyperparameters", legacy: dict[str, Any] | None = None
    ) -> PPOSettings:
        """Settings from a YAML entry; ``legacy`` fills keys that older run folders did not record."""
        values = {**(legacy or {}), **values}
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        missing = [n for n in names if n not in values]
        if unknown:
            raise DualArmError(f"{source}: unknown hyperparameter(s) {unknown}; valid ones: {names}")
        if missing:
            raise DualArmError(f"{source}: missing hyperparameter(s) {missing}")
        try:
            return cls(**values)
        except DualArmError as e:
            raise DualArmError(f"{source}: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["net_arch"] = list(self.net_arch)
        return out


def _int_value(name: str, value: Any, low: int) -> int:
    """``value`` as an int >= ``low`` (numpy integers too; not a bool, a float or a string)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < low:
        allowed = "a positive int" if low == 1 else f"an int >= {low}"
        raise DualArmError(f"{name} must be {allowed}, got {value!r}")
    return int(value)


def _float_value(name: str, value: Any, low=None, open_low: bool = False, high=None) -> float:
    """``value`` as a finite float (numpy numbers too), above ``low`` (``open_low``: strictly) and
    at most ``high``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        # PyYAML reads YAML 1.1, where 3e-4 is text and only 3.0e-4 a number
        hint = " (text: write a number without quotes, with a dot in e-notation: 3.0e-4, not 3e-4)"
        raise DualArmError(
            f"{name} must be a finite number, got {value!r}{hint if isinstance(value, str) else ''}"
        )
    number = float(value)
    if low is not None and (number <= low if open_low else number < low):
        bound = f"> {low}" if high is None else f"in ({low}, {high}]"
        raise DualArmError(f"{name} must be {bound if open_low else f'>= {low}'}, got {number!r}")
    if high is not None and number > high:
        raise DualArmError(f"{name} must be in ({low}, {high}], got {number!r}")
    return number


def _bool_value(name: str, value: Any) -> bool:
    """``value`` as a bool (numpy's too); a string such as ``"false"`` is an error, not true."""
    if not isinstance(value, (bool, np.bool_)):
        kind = " (a string: write true or false without quotes)" if isinstance(value, str) else ""
        raise DualArmError(f"{name} must be true or false, got {value!r}{kind}")
    return bool(value)


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python number it holds (for config.json); anything else as is."""
    return value.item() if isinstance(value, np.generic) else value


def _activation(name: str):
    import torch

    return {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[name]


_ACTIVATIONS = ("tanh", "relu")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a training run depends on.

    Attributes:
        env_id: registered env id.
        env_kwargs: the env's keyword arguments (``gym.make(env_id, **env_kwargs)``).
        seed: seed of PPO, the training envs (``seed + rank``) and the evaluation env.
        total_timesteps: env steps to train for, in all.
        n_envs: parallel envs.
        ppo: PPO hyperparameters and schedule.
        hyperparams_file: where ``ppo`` came from.
        vec_env: how the envs run (:data:`VEC_ENVS`): ``"batch"`` (the batched native vector
            env, all envs in one call on native threads), ``"subproc"`` (SB3's
            ``SubprocVecEnv``, one process per env) or ``"dummy"`` (SB3's ``DummyVecEnv``, one
            after another in this process).
        n_threads: the batched env's native threads (``None``: the usable cores). :func:`make_config`,
            :func:`train` and :func:`resume` cap it at the usable cores and ``n_envs``
            (:func:`usable_threads`), so that ``config.json`` records the threads a run used.
    """

    env_id: str
    env_kwargs: dict[str, Any]
    seed: int
    total_timesteps: int
    n_envs: int
    ppo: PPOSettings
    hyperparams_file: str
    vec_env: str = "batch"
    n_threads: int | None = None

    def __post_init__(self):
        if self.vec_env not in VEC_ENVS:
            raise DualArmError(f"unknown vec_env {self.vec_env!r}; valid choices: {sorted(VEC_ENVS)}")
        if self.ppo.stagger_starts and self.vec_env != "batch":
            raise DualArmError(
                f"stagger_starts needs vec_env 'batch' (it steps envs one by one), got {self.vec_env!r}"
            )
        if self.n_threads is not None and (
            isinstance(self.n_threads, bool) or not isinstance(self.n_threads, int) or self.n_threads < 1
        ):
            raise DualArmError(f"n_threads must be an int >= 1, got {self.n_threads!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "seed": self.seed,
            "total_timesteps": self.total_timesteps,
            "n_envs": self.n_envs,
            "ppo": self.ppo.to_dict(),
            "hyperparams_file": self.hyperparams_file,
            "vec_env": self.vec_env,
            "n_threads": self.n_threads,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        n_envs = int(d["n_envs"])
        # run folders from before the batched env: what they ran on, one torch thread
        legacy = {"n_envs": n_envs, "torch_threads": 1, "stagger_starts": False}
        return cls(
            env_id=d["env_id"],
            env_kwargs=dict(d["env_kwargs"]),
            seed=int(d["seed"]),
            total_timesteps=int(d["total_timesteps"]),
            n_envs=n_envs,
            ppo=PPOSettings.from_dict(d["ppo"], source="config.json", legacy=legacy),
            hyperparams_file=d["hyperparams_file"],
            vec_env=d.get("vec_env", "subproc" if n_envs > 1 else "dummy"),
            n_threads=d.get("n_threads"),
        )


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is one of this package's envs, else an error with the close matches."""
    if env_id in ENV_IDS:
        return env_id
    close = difflib.get_close_matches(str(env_id), list(ENV_IDS), n=3, cutoff=0.5)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    raise DualArmError(f"unknown env id {env_id!r}{hint} Valid ids: {sorted(ENV_IDS)}")


def load_hyperparams(
    env_id: str, path: str | Path = DEFAULT_HYPERPARAMS
) -> tuple[PPOSettings, dict[str, Any]]:
    """``(ppo settings, default env kwargs)`` of ``env_id`` from a YAML file keyed by env id."""
    path = Path(path)
    expected = "expected a YAML file keyed by env id"
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise DualArmError(
            f"cannot read hyperparameters {str(path)!r}: not UTF-8 text ({e}); {expected}"
        ) from None
    except (OSError, yaml.YAMLError) as e:
        raise DualArmError(f"cannot read hyperparameters {str(path)!r}: {e}; {expected}") from e
    if not isinstance(table, dict) or env_id not in table:
        keys = sorted(table) if isinstance(table, dict) else []
        raise DualArmError(f"{str(path)!r} has no hyperparameters for {env_id!r}; it has: {keys}")
    if not isinstance(table[env_id], dict):
        raise DualArmError(
            f"{str(path)!r}: {env_id} must be a mapping of hyperparameters, got {table[env_id]!r}"
        )
    entry = dict(table[env_id])
    env_kwargs = entry.pop("env_kwargs", None)
    if not isinstance(env_kwargs, dict):
        raise DualArmError(f"{str(path)!r}: {env_id} needs an env_kwargs mapping, got {env_kwargs!r}")
    return PPOSettings.from_dict(entry, source=f"{path.name}[{env_id}]"), env_kwargs


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Build the env once, so that a bad kwarg fails here and not in a worker process."""
    try:
        env = gym.make(env_id, **env_kwargs)
    except TypeError as e:  # an unknown keyword
        raise DualArmError(f"bad env kwargs for {env_id}: {e}") from e
    env.close()


def make_config(
    env_id: str,
    *,
    jacobian: str | None = None,
    control_hz: float | None = None,
    gains: str | None = None,
    episode_seconds: float | None = None,
    seed: int = 0,
    timesteps: int | None = None,
    n_envs: int | None = None,
    hyperparams: str | Path = DEFAULT_HYPERPARAMS,
    vec_env: str = "batch",
    n_threads: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> RunConfig:
    """A checked run config: the YAML's hyperparameters and env kwargs, with the given overrides.

    Args:
        env_id: ``"DualArmTable-v0"`` or ``"DualArmCabinet-v0"``.
        jacobian, control_hz, gains, episode_seconds: env kwargs overriding the YAML's
            (``None``: keep the YAML's).
        seed: run seed.
        timesteps: total env steps (``None``: the YAML's ``n_timesteps``); must be > 0.
        n_envs: parallel envs, >= 1 (``None``: the YAML's ``n_envs``).
        hyperparams: the YAML file.
        vec_env: ``"batch"``, ``"subproc"`` or ``"dummy"`` (:attr:`RunConfig.vec_env`).
        n_threads: the batched env's native threads (``None``: the usable cores); more than the
            usable cores or ``n_envs`` is capped with a warning (:func:`usable_threads`).
        env_kwargs: further env kwargs over the YAML's (e.g. ``{"action_mode": "impedance"}``),
            applied before the named overrides above.
    """
    env_id = check_env_id(env_id)
    timesteps = None if timesteps is None else _int_value("timesteps", timesteps, 1)
    n_envs = None if n_envs is None else _int_value("n_envs", n_envs, 1)
    seed = _int_value("seed", seed, 0)
    ppo, yaml_kwargs = load_hyperparams(env_id, hyperparams)
    env_kwargs = {**yaml_kwargs, **{k: _plain(v) for k, v in (env_kwargs or {}).items()}}
    overrides = dict(jacobian=jacobian, control_hz=control_hz, gains=gains, episode_seconds=episode_seconds)
    overrides = {k: _plain(v) for k, v in overrides.items()}  # config.json holds plain numbers
    env_kwargs = {**env_kwargs, **{k: v for k, v in overrides.items() if v is not None}}
    check_env_kwargs(env_id, env_kwargs)
    config = RunConfig(
        env_id=env_id,
        env_kwargs=env_kwargs,
        seed=seed,
        total_timesteps=timesteps if timesteps is not None else ppo.n_timesteps,
        n_envs=n_envs if n_envs is not None else ppo.n_envs,
        ppo=ppo,
        hyperparams_file=str(Path(hyperparams).resolve()),
        vec_env=vec_env,
        n_threads=n_threads,
    )
    _check_batch(config)
    return usable_threads(config)


def usable_threads(config: RunConfig) -> RunConfig:
    """``config`` with ``n_threads`` at most the usable cores (``os.sched_getaffinity``, else
    ``os.cpu_count()``) and ``n_envs``; a ``UserWarning`` names the requested and the used
    number. A thread beyond the envs has nothing to step, one beyond the cores waits for one."""
    if config.n_threads is None:
        return config
    cores = default_threads(sys.maxsize)  # the usable cores
    used = min(config.n_threads, config.n_envs, cores)
    if used == config.n_threads:
        return config
    limits = [f"n_envs={config.n_envs}"] if config.n_envs < config.n_threads else []
    limits += [f"the usable CPUs ({cores})"] if cores < config.n_threads else []
    warnings.warn(
        f"n_threads={config.n_threads} exceeds {' and '.join(limits)}; using n_threads={used}",
        UserWarning,
        stacklevel=3,
    )
    return dataclasses.replace(config, n_threads=used)


def _check_batch(config: RunConfig) -> None:
    rollout = config.ppo.n_steps * config.n_envs
    if config.ppo.batch_size > rollout:
        raise DualArmError(
            f"batch_size {config.ppo.batch_size} exceeds the rollout size n_steps * n_envs = {rollout}"
        )


def default_run_dir(config: RunConfig, root: str | Path = "runs") -> Path:
    """``runs/<env>_<jacobian>_<seed>_<timestamp>``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    jac = config.env_kwargs.get("jacobian", "JR")
    return Path(root) / f"{config.env_id}_{jac}_{config.seed}_{stamp}"


# -- envs ----------------------------------------------------------------------------------


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """One monitored env. Module-level so that ``SubprocVecEnv`` workers can unpickle it."""
    from stable_baselines3.common.monitor import Monitor

    if multiprocessing.parent_process() is not None:
        # A terminal's Ctrl-C and a job scheduler's SIGTERM signal the whole process group; the main
        # process saves a checkpoint and then closes the workers itself, so they must not die first
        # (they still end when the main process dies: their pipe to it closes).
        for signum in _STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
    return Monitor(gym.make(env_id, **env_kwargs))


def make_vec_env(config: RunConfig, n_envs: int | None = None):
    """The run's monitored vector env of ``config.vec_env`` (not yet normalised): the batched
    native env (:class:`~dualarm_gym.agents.vec_env.BatchedVecEnv` under ``VecMonitor``), SB3's
    ``SubprocVecEnv`` or ``DummyVecEnv`` (over ``Monitor``-ed envs). All give the same numbers for
    the same seed; they differ in speed."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from dualarm_gym.agents.vec_env import BatchedVecEnv

    n = config.n_envs if n_envs is None else n_envs
    if config.vec_env == "batch":
        batched = BatchedVecEnv(
            config.env_id, n, dict(config.env_kwargs), config.n_threads, stagger=config.ppo.stagger_starts
        )
        return VecMonitor(batched)
    fns = [functools.partial(make_env, config.env_id, dict(config.env_kwargs)) for _ in range(n)]
    return SubprocVecEnv(fns) if config.vec_env == "subproc" else DummyVecEnv(fns)


# -- checkpoints ---------------------------------------------------------------------------


def agent_meta(config: RunConfig, model, run_dir: Path, **extra) -> dict[str, Any]:
    """What ``agent.json`` records next to every saved model."""
    import stable_baselines3

    return {
        "format": 1,
        "algo": "PPO",
        "env_id": config.env_id,
        "env_kwargs": dict(config.env_kwargs),
        "num_timesteps": int(model.num_timesteps),
        "seed": config.seed,
        "run": Path(run_dir).name,
        "saved": datetime.datetime.now().isoformat(timespec="seconds"),
        "stable_baselines3": stable_baselines3.__version__,
        **extra,
    }


def checkpoint_dirs(run_dir: str | Path) -> list[Path]:
    """The run's complete checkpoint folders, oldest first."""
    folder = Path(run_dir) / "checkpoints"
    found = []
    for p in folder.glob(f"{CHECKPOINT_PREFIX}*"):
        suffix = p.name[len(CHECKPOINT_PREFIX) :]
        if p.is_dir() and suffix.isdigit():
            found.append((int(suffix), p))
    return [p for _, p in sorted(found)]


def save_checkpoint(run_dir: Path, config: RunConfig, model, keep: int) -> Path:
    """Save model + VecNormalize statistics as ``checkpoints/step_<n>``; keep the newest ``keep``."""
    folder = Path(run_dir) / "checkpoints" / f"{CHECKPOINT_PREFIX}{model.num_timesteps:09d}"
    write_agent_folder(folder, model, model.get_vec_normalize_env(), agent_meta(config, model, run_dir))
    for old in checkpoint_dirs(run_dir)[:-keep]:
        for f in old.iterdir():
            f.unlink()
        old.rmdir()
    return folder


def latest_checkpoint(run_dir: str | Path) -> Path:
    """The newest complete checkpoint folder of a run; an error if there is none."""
    found = checkpoint_dirs(run_dir)
    if not found:
        raise DualArmError(f"run {str(run_dir)!r} has no checkpoint to resume from (no checkpoints/step_*)")
    return found[-1]


def _callbacks(config: RunConfig, run_dir: Path, stop: _StopRequest, progress: bool, eval_env):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback

    class Progress(BaseCallback):
        """A tqdm bar over the run's total env steps (SB3's own bar needs ``rich``)."""

        def _on_training_start(self):
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=config.total_timesteps, initial=self.num_timesteps, unit="step",
                dynamic_ncols=True, disable=not progress, smoothing=0.05,
            )  # fmt: skip

        def _on_step(self):
            # PPO collects whole rollouts, so a run can end a little past its total.
            self.bar.total = max(self.bar.total, self.num_timesteps)
            self.bar.update(self.num_timesteps - self.bar.n)
            return True

        def _on_rollout_end(self):
            rewards = [ep["r"] for ep in self.model.ep_info_buffer]
            if rewards:
                self.bar.set_postfix(ep_rew=f"{np.mean(rewards):.1f}", refresh=False)

        def _on_training_end(self):
            self.bar.close()

    class Checkpoints(BaseCallback):
        def _on_training_start(self):
            every = config.ppo.checkpoint_every
            self.next_at = (self.num_timesteps // every + 1) * every

        def _on_step(self):
            if self.num_timesteps >= self.next_at:
                save_checkpoint(run_dir, config, self.model, config.ppo.keep_checkpoints)
                every = config.ppo.checkpoint_every
                self.next_at = (self.num_timesteps // every + 1) * every
            return True

    class SaveBest(BaseCallback):
        """Called by EvalCallback on a new best mean reward: keeps model and statistics together."""

        def _on_step(self):
            meta = agent_meta(
                config, self.model, run_dir, eval_mean_reward=float(self.parent.best_mean_reward)
            )
            write_agent_folder(run_dir / "best", self.model, self.model.get_vec_normalize_env(), meta)
            return True

    class StopOnSignal(BaseCallback):
        def _on_step(self):
            return stop.signum is None

    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=config.ppo.n_eval_episodes,
        eval_freq=max(config.ppo.eval_every // config.n_envs, 1),
        deterministic=True,
        callback_on_new_best=SaveBest(),
        verbose=0,
    )
    best_meta = run_dir / "best" / META_FILE
    if best_meta.is_file():  # a resumed run keeps its best so far
        evaluation.best_mean_reward = _best_so_far(best_meta)
    return CallbackList([Progress(), Checkpoints(), evaluation, StopOnSignal()])


def _best_so_far(meta_path: Path) -> float:
    """The evaluation reward recorded in ``best/agent.json``; ``-inf`` (with a warning naming the
    file) where it is damaged, so that the next evaluation replaces ``best/``."""
    try:
        return float(json.loads(meta_path.read_text()).get("eval_mean_reward", -np.inf))
    except (OSError, ValueError, TypeError, AttributeError) as e:
        warnings.warn(
            f"{meta_path} is damaged ({e}); the next evaluation's model replaces that folder",
            RuntimeWarning,
            stacklevel=2,
        )
        return -np.inf


# -- signals -------------------------------------------------------------------------------


@dataclasses.dataclass
class _StopRequest:
    signum: int | None = None


# SIGHUP: the terminal or ssh session the run was started from closed (not on Windows)
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, *((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ()))


@contextmanager
def _stop_on_signals() -> Iterator[_StopRequest]:
    """SIGINT / SIGTERM / SIGHUP ask training to stop after the current env step; a second one
    aborts. A signal the process was started to ignore (``nohup``: SIGHUP) stays ignored."""
    request = _StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.getsignal(s) for s in _STOP_SIGNALS}
    previous = {s: h for s, h in previous.items() if h is not signal.SIG_IGN}

    def handler(signum, frame):
        if request.signum is not None:
            signal.signal(signum, previous[signum])
            signal.raise_signal(signum)
            return
        request.signum = signum
        say(f"\n{signal.Signals(signum).name}: saving a checkpoint after this step (again to abort)")

    for s in previous:
        signal.signal(s, handler)
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


# -- training ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """Outcome of a training session.

    Attributes:
        run_dir: the run folder.
        num_timesteps: env steps trained so far, in all.
        interrupted: the signal that stopped the session (``None``: it reached its total).
        seconds: wall time of this session's ``learn`` [s].
        steps_per_second: env steps of this session per wall second.
    """

    run_dir: Path
    num_timesteps: int
    interrupted: int | None
    seconds: float
    steps_per_second: float


def _record_session(run_dir: Path, config: RunConfig, command: str | None, entry: dict[str, Any]) -> None:
    path = run_dir / CONFIG_FILE
    data = json.loads(path.read_text()) if path.is_file() else {}
    sessions = data.get("sessions", [])
    if sessions and sessions[-1].get("started") == entry.get("started"):
        sessions[-1] = entry
    else:
        sessions.append(entry)
    atomic_write_json(path, {**data, **config.to_dict(), "sessions": sessions})
    if command is not None and entry.get("status") == "running":
        cmd_path = run_dir / COMMAND_FILE
        old = cmd_path.read_text() if cmd_path.is_file() else ""
        atomic_write_text(cmd_path, old + command + "\n")


def train(
    config: RunConfig,
    run_dir: str | Path | None = None,
    *,
    progress: bool = True,
    command: str | None = None,
) -> TrainResult:
    """Train a residual PPO policy from scratch into a new run folder.

    Args:
        config: the run's settings (:func:`make_config`).
        run_dir: the run folder (``None``: :func:`default_run_dir`): new, empty, or a run killed
            before its ``config.json``. A folder that holds a run, or files that a run does not
            write (an evaluation's results), is an error.
        progress: show a tqdm progress bar.
        command: the command line to record in ``command.txt``.
    """
    import torch

    # One torch thread before the policy is built, not only for learning (_learn): the orthogonal
    # initialisation (a QR factorisation) rounds differently with another thread count, so the
    # same seed gave a policy that depended on the machine's cores and on what ran before it in
    # the process (tests/test_training_behaviour.py: test_same_seed_training_is_reproducible).
    torch.set_num_threads(1)
    config = usable_threads(config)
    first = range(config.seed, config.seed + config.n_envs)
    if set(first) & set(EVALUATION_SEEDS):
        warnings.warn(
            f"seed {config.seed} with {config.n_envs} envs trains on seeds {first.start}-{first.stop - 1}, "
            f"which the evaluation scores by default ({EVALUATION_SEEDS.start}-{EVALUATION_SEEDS.stop - 1}); "
            "score this run with --seed-start past them",
            UserWarning,
            stacklevel=2,
        )
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir(config)
    _check_new_run_folder(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with _holding_run(run_dir):
        _check_new_run_folder(run_dir)  # another session began it meanwhile
        _remove_stale_temp_files(run_dir)
        model, venv = _new_model(config, run_dir)
        return _learn(model, venv, config, run_dir, progress, command)


def _check_new_run_folder(run_dir: Path) -> None:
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


def _remove_stale_temp_files(run_dir: Path) -> None:
    """Remove what a killed session of the run left mid-write: the temporary files of
    :func:`~dualarm_gym.files.atomic_write_bytes` and the folders of
    :func:`~dualarm_gym.agents._files.write_agent_folder` (``.<name>.<random>.tmp``) for the names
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


def _holding_run(run_dir: Path):
    """One training session at a time per run folder (:func:`dualarm_gym.files.folder_lock` on
    :data:`RUN_LOCK_FILE`): a second one would write its checkpoints and config.json beside the
    first's."""
    return folder_lock(run_dir, RUN_LOCK_FILE, "training session")


def _new_model(config: RunConfig, run_dir: Path):
    """``(PPO model, its VecNormalize env)`` of a run at step 0."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(
        make_vec_env(config),
        norm_obs=config.ppo.norm_obs,
        norm_reward=config.ppo.norm_reward,
        clip_obs=config.ppo.clip_obs,
        gamma=config.ppo.gamma,
    )
    ppo = config.ppo
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        learning_rate=ppo.learning_rate,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        policy_kwargs=dict(
            net_arch=dict(pi=list(ppo.net_arch), vf=list(ppo.net_arch)),
            activation_fn=_activation(ppo.activation),
            log_std_init=ppo.log_std_init,
        ),
        tensorboard_log=str(run_dir / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    return model, venv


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


def resume(
    run_dir: str | Path,
    timesteps: int | None = None,
    *,
    n_envs: int | None = None,
    progress: bool = True,
    command: str | None = None,
) -> TrainResult:
    """Continue a run from its newest checkpoint (model and VecNormalize statistics).

    A run that has no checkpoint yet (killed before its first one) is trained again from step 0
    with its recorded settings.

    Args:
        run_dir: the run folder.
        timesteps: the new total env steps (``None``: the run's recorded total); must be > 0.
        n_envs: parallel envs (``None``: as recorded).
        progress: show a tqdm progress bar.
        command: the command line to record in ``command.txt``.
    """
    read_config(run_dir)  # a missing or broken run folder is an error before anything is made
    with _holding_run(Path(run_dir)):
        return _resume(Path(run_dir), timesteps, n_envs, progress, command)


def _resume(
    run_dir: Path, timesteps: int | None, n_envs: int | None, progress: bool, command: str | None
) -> TrainResult:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    config = read_config(run_dir)
    if timesteps is not None:
        config = dataclasses.replace(config, total_timesteps=_int_value("timesteps", timesteps, 1))
    if n_envs is not None:
        config = dataclasses.replace(config, n_envs=_int_value("n_envs", n_envs, 1))
    _check_batch(config)
    config = usable_threads(config)
    _remove_stale_temp_files(run_dir)
    if not checkpoint_dirs(run_dir):
        # Killed before its first checkpoint (SIGKILL, a crash, a power cut): nothing to continue
        # from, so the run starts again, as if it had never begun, rather than being stuck.
        say(
            f"{run_dir} has no checkpoint yet (stopped before its first one): "
            f"training it again from step 0 with its recorded settings"
        )
        import torch

        torch.set_num_threads(1)  # as train() does, for the same initial policy
        model, venv = _new_model(config, run_dir)
        return _learn(model, venv, config, run_dir, progress, command)
    checkpoint = latest_checkpoint(run_dir)
    try:
        with open(checkpoint / VECNORM_FILE, "rb") as f:
            vec_normalize = pickle.load(f)
        if not isinstance(vec_normalize, VecNormalize):
            raise TypeError(f"expected a VecNormalize, found a {type(vec_normalize).__name__}")
    except Exception as e:  # a corrupt pickle can raise almost anything
        raise DualArmError(
            f"checkpoint {str(checkpoint)!r} is corrupt: cannot read {VECNORM_FILE} ({e!r}); "
            f"delete that folder to resume from an older checkpoint"
        ) from e
    raw = make_vec_env(config)
    try:
        vec_normalize.set_venv(raw)
        vec_normalize.training = True
        model = PPO.load(
            checkpoint / MODEL_FILE, env=vec_normalize, device="cpu", tensorboard_log=str(run_dir / "tb")
        )
    except Exception as e:  # zipfile, torch and json errors alike mean an unreadable checkpoint
        raw.close()
        raise DualArmError(
            f"checkpoint {str(checkpoint)!r} is corrupt: cannot load {MODEL_FILE} ({e!r}); "
            f"delete that folder to resume from an older checkpoint"
        ) from e
    # Fresh episodes, on seeds that differ from the ones the run started with and lie far above
    # the evaluation's (``dualarm-eval --agent`` and ``--heldout`` score 1000-1029 by default)
    vec_normalize.seed(config.seed + RESUME_SEED_OFFSET + int(model.num_timesteps))
    return _learn(model, vec_normalize, config, run_dir, progress, command)


def _learn(model, venv, config: RunConfig, run_dir: Path, progress: bool, command: str | None) -> TrainResult:
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    # PPO's updates run between rollouts, while the env threads wait; how many torch threads pay
    # off there is a measured setting of the hyperparameter file
    torch.set_num_threads(config.ppo.torch_threads)
    # One env, wrapped as the training env is: EvalCallback copies the normaliser's statistics
    # wrapper by wrapper, so the batched env's VecMonitor needs its counterpart here.
    if config.vec_env == "batch":
        eval_raw = make_vec_env(dataclasses.replace(config, n_threads=1), n_envs=1)
    else:
        eval_raw = DummyVecEnv([functools.partial(make_env, config.env_id, dict(config.env_kwargs))])
    eval_env = VecNormalize(
        eval_raw,
        norm_obs=config.ppo.norm_obs,
        norm_reward=False,
        clip_obs=config.ppo.clip_obs,
        training=False,
    )
    eval_env.seed(config.seed + EVAL_ENV_SEED_OFFSET)
    start_steps = int(model.num_timesteps)
    started = datetime.datetime.now().isoformat(timespec="seconds")
    entry = {"started": started, "command": command, "from_timesteps": start_steps,
             "target_timesteps": config.total_timesteps, "status": "running"}  # fmt: skip
    _record_session(run_dir, config, command, entry)
    remaining = config.total_timesteps - start_steps
    t0 = time.perf_counter()
    try:
        with _stop_on_signals() as stop:
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=_callbacks(config, run_dir, stop, progress, eval_env),
                    reset_num_timesteps=False,
                    tb_log_name="PPO",
                )
            seconds = time.perf_counter() - t0
            save_checkpoint(run_dir, config, model, config.ppo.keep_checkpoints)
            if stop.signum is None:
                write_agent_files(run_dir, model, venv, agent_meta(config, model, run_dir))
    finally:
        venv.close()
        eval_env.close()
    steps = int(model.num_timesteps) - start_steps
    status = "done" if stop.signum is None else f"interrupted ({signal.Signals(stop.signum).name})"
    entry.update(status=status, to_timesteps=int(model.num_timesteps), seconds=round(seconds, 1),
                 steps_per_second=round(steps / max(seconds, 1e-9), 1))  # fmt: skip
    _record_session(run_dir, config, None, entry)
    return TrainResult(run_dir, int(model.num_timesteps), stop.signum, seconds, steps / max(seconds, 1e-9))
