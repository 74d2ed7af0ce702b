"""Training residual-gain PPO policies: the envs, the model, the learn loop, checkpoints, resume.

:func:`train` starts a run in a new run folder (its layout: :mod:`dualarm_gym.agents.run_folder`)
from a :class:`~dualarm_gym.agents.run_config.RunConfig` (:func:`make_config`); :func:`resume`
continues one from its newest checkpoint. A session checkpoints every ``checkpoint_every``
steps, on Ctrl-C / SIGTERM / SIGHUP and at the end, keeps the best evaluation so far in
``best/`` and records itself in the run's ``config.json``. The settings and the run folder's
public names are importable from here too. stable-baselines3 and torch (the ``[train]`` extra)
are imported where a model or a vector env is made.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import json
import multiprocessing
import pickle
import signal
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the env ids, also in SubprocVecEnv workers)
from dualarm_gym.agents import residual_setup
from dualarm_gym.agents.agent_files import (
    META_FILE,
    MODEL_FILE,
    VECNORM_FILE,
    write_agent_files,
    write_agent_folder,
)
from dualarm_gym.agents.run_config import (
    DEFAULT_HYPERPARAMS,
    ENV_KWARG_OPTIONS,
    VEC_ENVS,
    PPOSettings,
    RunConfig,
    check_env_id,
    check_env_kwargs,
    load_hyperparams,
    make_config,
    usable_threads,
    with_overrides,
)
from dualarm_gym.agents.run_folder import (
    CHECKPOINT_PREFIX,
    COMMAND_FILE,
    CONFIG_FILE,
    RUN_LOCK_FILE,
    check_new_run_folder,
    checkpoint_dirs,
    default_run_dir,
    holding_run,
    latest_checkpoint,
    mark_crashed_sessions,
    naming_write_errors,
    read_config,
    record_session,
    remove_stale_temp_files,
)
from dualarm_gym.console import STOP_SIGNALS, StopRequest, say, stop_signals_recorded
from dualarm_gym.errors import DualArmError

__all__ = [
    # this module's
    "EVAL_ENV_SEED_OFFSET", "EVALUATION_SEEDS", "RESUME_SEED_OFFSET", "TrainResult", "agent_meta",
    "make_env", "make_vec_env", "resume", "save_checkpoint", "train",
    # the settings (run_config)
    "DEFAULT_HYPERPARAMS", "ENV_KWARG_OPTIONS", "VEC_ENVS", "PPOSettings", "RunConfig", "check_env_id",
    "check_env_kwargs", "load_hyperparams", "make_config", "usable_threads",
    # the run folder (run_folder)
    "CHECKPOINT_PREFIX", "COMMAND_FILE", "CONFIG_FILE", "RUN_LOCK_FILE", "checkpoint_dirs",
    "default_run_dir", "latest_checkpoint", "read_config",
]  # fmt: skip

# Seeds: a run's first session resets env ``rank`` with ``seed + rank``, its evaluation env with
# ``seed + EVAL_ENV_SEED_OFFSET``; a resumed session starting at step T with
# ``seed + RESUME_SEED_OFFSET + T + rank``. The evaluation scores EVALUATION_SEEDS by default
# (``dualarm-eval --agent``: 1000-1019, ``--heldout``: 1000-1029), which a run of seed 0-9 never uses.
EVAL_ENV_SEED_OFFSET = 10_000
RESUME_SEED_OFFSET = 1_000_000
EVALUATION_SEEDS = range(1000, 1030)


# -- envs ----------------------------------------------------------------------------------


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """One monitored env. Module-level so that ``SubprocVecEnv`` workers can unpickle it."""
    from stable_baselines3.common.monitor import Monitor

    if multiprocessing.parent_process() is not None:
        # A terminal's Ctrl-C and a job scheduler's SIGTERM signal the whole process group; the main
        # process saves a checkpoint and then closes the workers itself, so they must not die first
        # (they still end when the main process dies: their pipe to it closes).
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
    return Monitor(gym.make(env_id, **env_kwargs))


def make_vec_env(config: RunConfig, n_envs: int | None = None, stagger: bool | None = None):
    """The run's monitored vector env of ``config.vec_env`` (not yet normalised): the batched
    native env (:class:`~dualarm_gym.agents.vec_env.BatchedVecEnv` under ``VecMonitor``), SB3's
    ``SubprocVecEnv`` or ``DummyVecEnv`` (over ``Monitor``-ed envs). All give the same numbers for
    the same seed; they differ in speed. ``stagger`` (``None``: ``stagger_starts``) spreads the
    batched envs over the episode (an evaluation's start at its beginning)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecFrameStack, VecMonitor

    from dualarm_gym.agents.vec_env import BatchedVecEnv

    n = config.n_envs if n_envs is None else n_envs
    if config.vec_env == "batch":
        spread = config.ppo.stagger_starts if stagger is None else stagger
        spread = config.ppo.stagger_mode if spread else False
        kwargs, hold = dict(config.env_kwargs), config.ppo.action_hold
        infos = "ends" if config.ppo.rollouts == "batched" else "all"
        venv = VecMonitor(
            BatchedVecEnv(config.env_id, n, kwargs, config.n_threads, stagger=spread, hold=hold, infos=infos)
        )
    else:
        fns: list[Callable[[], gym.Env]] = [
            functools.partial(make_env, config.env_id, dict(config.env_kwargs)) for _ in range(n)
        ]
        venv = SubprocVecEnv(fns) if config.vec_env == "subproc" else DummyVecEnv(fns)
    if config.ppo.frame_stack > 1:
        venv = VecFrameStack(venv, config.ppo.frame_stack)
    return _with_privileged(venv, config)


def _with_privileged(venv, config: RunConfig):
    """``venv`` with the drawn conditions appended to its observations where the critic sees them
    (``privileged`` not ``"none"``; :class:`~dualarm_gym.agents.privileged.VecPrivilegedObservation`)."""
    if config.ppo.privileged == "none":
        return venv
    from dualarm_gym.agents.privileged import VecPrivilegedObservation

    return VecPrivilegedObservation(venv, venv.get_attr("config", indices=[0])[0].conditions)


# -- checkpoints ---------------------------------------------------------------------------


def agent_meta(config: RunConfig, model, run_dir: Path, **extra) -> dict[str, Any]:
    """What ``agent.json`` records next to every saved model."""
    import stable_baselines3

    return {
        "format": 1,
        "algo": "RecurrentPPO" if config.ppo.lstm_hidden_size else "PPO",
        "env_id": config.env_id,
        "env_kwargs": dict(config.env_kwargs),
        "num_timesteps": int(model.num_timesteps),
        "seed": config.seed,
        "frame_stack": config.ppo.frame_stack,
        "action_hold": config.ppo.action_hold,  # control cycles each action is held
        # the trailing observation entries only the critic saw (the drawn conditions)
        "privileged": config.ppo.privileged,
        "privileged_features": 0 if config.ppo.privileged == "none" else int(model.policy.n_private),
        "run": Path(run_dir).name,
        "saved": datetime.datetime.now().isoformat(timespec="seconds"),
        "stable_baselines3": stable_baselines3.__version__,
        **extra,
    }


def save_checkpoint(run_dir: Path, config: RunConfig, model, keep: int) -> Path:
    """Save model + VecNormalize statistics as ``checkpoints/step_<n>``; keep the newest ``keep``.
    Holds the run (:func:`~dualarm_gym.agents.run_folder.holding_run`)."""
    folder = Path(run_dir) / "checkpoints" / f"{CHECKPOINT_PREFIX}{model.num_timesteps:09d}"
    with holding_run(Path(run_dir)):
        write_agent_folder(folder, model, model.get_vec_normalize_env(), agent_meta(config, model, run_dir))
        for old in checkpoint_dirs(run_dir)[:-keep]:
            for f in old.iterdir():
                f.unlink()
            old.rmdir()
    return folder


def _callbacks(config: RunConfig, run_dir: Path, stop: StopRequest, progress: bool, eval_env):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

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
            with holding_run(run_dir):
                write_agent_folder(run_dir / "best", self.model, self.model.get_vec_normalize_env(), meta)
            return True

    class StopOnSignal(BaseCallback):
        def _on_step(self):
            if stop.signum is None:
                return True
            _announce(stop)
            return False

    evaluation = residual_setup.evaluation_callback(
        config.ppo,
        eval_env,
        n_eval_episodes=config.ppo.n_eval_episodes,
        eval_freq=max(config.ppo.eval_every // config.n_envs, 1),
        deterministic=True,
        callback_on_new_best=SaveBest(),
        log_path=str(run_dir / "eval"),
        verbose=0,
    )
    best_meta = run_dir / "best" / META_FILE
    if best_meta.is_file():  # a resumed run keeps its best so far
        evaluation.best_mean_reward = _best_so_far(best_meta)
    extra = residual_setup.callbacks(config.ppo)
    return CallbackList([Progress(), Checkpoints(), *extra, evaluation, StopOnSignal()])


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


def _announce(stop: StopRequest) -> None:
    """The stop's note, printed once, from outside the signal handler."""
    if stop.signum is not None and not stop.noted:
        stop.noted = True
        say(f"\n{signal.Signals(stop.signum).name}: saving a checkpoint after this step (again to abort)")


# -- training ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """Outcome of a training session.

    Attributes:
        run_dir: the run folder.
        num_timesteps: SB3's timesteps trained so far, in all: env steps, or the policy's
            decisions with ``action_hold > 1`` (``action_hold`` env steps each).
        interrupted: the signal that stopped the session (``None``: it reached its total).
        seconds: wall time of this session's ``learn`` [s].
        steps_per_second: env steps (control cycles) of this session per wall second.
    """

    run_dir: Path
    num_timesteps: int
    interrupted: int | None
    seconds: float
    steps_per_second: float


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

    Raises:
        DualArmError: the folder is not new, or cannot be written (a full disk, read-only: the
            session is recorded ``"failed"``); FolderInUse: a live session trains it.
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
    with naming_write_errors(run_dir):
        check_new_run_folder(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        with holding_run(run_dir):
            check_new_run_folder(run_dir)  # another session began it meanwhile
            remove_stale_temp_files(run_dir)
            model, venv = _new_model(config, run_dir)
            return _learn(model, venv, config, run_dir, progress, command)


def algorithm(ppo: PPOSettings):
    """``(the SB3 algorithm class, its policy's name)``: PPO's MLP (``rollouts: batched``: its
    :mod:`~dualarm_gym.agents.batched_rollouts`), or RecurrentPPO where ``lstm_hidden_size > 0``."""
    if ppo.lstm_hidden_size:
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO, "MlpLstmPolicy"
    if ppo.rollouts == "batched":
        from dualarm_gym.agents.batched_rollouts import ppo_class

        return ppo_class(), "MlpPolicy"
    from stable_baselines3 import PPO

    return PPO, "MlpPolicy"


def _new_model(config: RunConfig, run_dir: Path):
    """``(PPO or RecurrentPPO model, its VecNormalize env)`` of a run at step 0."""
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(
        make_vec_env(config),
        norm_obs=config.ppo.norm_obs,
        norm_reward=config.ppo.norm_reward,
        clip_obs=config.ppo.clip_obs,
        gamma=config.ppo.gamma,
    )
    ppo = config.ppo
    cls, policy = algorithm(ppo)
    lstm = {"lstm_hidden_size": ppo.lstm_hidden_size, "n_lstm_layers": 1, "shared_lstm": False,
            "enable_critic_lstm": True} if ppo.lstm_hidden_size else {}  # fmt: skip
    private = {}
    if ppo.privileged != "none":
        from dualarm_gym.agents.privileged import POLICIES

        policy, private = POLICIES[ppo.privileged], {"n_private": venv.venv.n_private}
    model = cls(
        policy,
        venv,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        learning_rate=residual_setup.learning_rate(ppo, config.total_timesteps),
        target_kl=ppo.target_kl,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        policy_kwargs=dict(
            net_arch=dict(pi=list(ppo.net_arch), vf=list(ppo.net_arch)),
            activation_fn=_activation(ppo.activation),
            log_std_init=residual_setup.log_std_start(ppo),
            **lstm,
            **private,
        ),
        tensorboard_log=str(run_dir / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    residual_setup.initialise(model, ppo)
    return model, venv


def _activation(name: str):
    import torch

    return {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[name]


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
    with its recorded settings. A session recorded as ``"running"`` whose process is gone is
    marked ``"crashed"`` first.

    Args:
        run_dir: the run folder.
        timesteps: the new total env steps (``None``: the run's recorded total); must be > 0.
        n_envs: parallel envs (``None``: as recorded).
        progress: show a tqdm progress bar.
        command: the command line to record in ``command.txt``.
    """
    read_config(run_dir)  # a missing or broken run folder is an error before anything is made
    with naming_write_errors(Path(run_dir)), holding_run(Path(run_dir)):
        mark_crashed_sessions(Path(run_dir))
        return _resume(Path(run_dir), timesteps, n_envs, progress, command)


def _resume(
    run_dir: Path, timesteps: int | None, n_envs: int | None, progress: bool, command: str | None
) -> TrainResult:
    from stable_baselines3.common.vec_env import VecNormalize

    config = with_overrides(read_config(run_dir), timesteps=timesteps, n_envs=n_envs)
    config = usable_threads(config)
    remove_stale_temp_files(run_dir)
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
        model = algorithm(config.ppo)[0].load(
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

    # one torch thread in the rollouts; the updates take torch_threads (residual_setup.callbacks)
    torch.set_num_threads(1)
    # ``eval_envs`` envs, wrapped as the training env (EvalCallback syncs the normaliser wrapper by wrapper)
    n_eval = config.ppo.eval_envs
    if config.vec_env == "batch":
        threads = 1 if n_eval == 1 else config.n_threads  # one env: one thread
        eval_raw = make_vec_env(dataclasses.replace(config, n_threads=threads), n_envs=n_eval, stagger=False)
    else:
        make = functools.partial(make_env, config.env_id, dict(config.env_kwargs))
        eval_raw = _with_privileged(DummyVecEnv([make] * n_eval), config)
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
    entry: dict[str, Any] = {"started": started, "command": command, "from_timesteps": start_steps,
             "target_timesteps": config.total_timesteps, "status": "running"}  # fmt: skip
    entry = record_session(run_dir, config, command, entry)  # gives the session its id
    remaining = config.total_timesteps - start_steps
    t0 = time.perf_counter()
    try:
        with stop_signals_recorded() as stop:
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=_callbacks(config, run_dir, stop, progress, eval_env),
                    reset_num_timesteps=False,
                    tb_log_name="PPO",
                )
            seconds = time.perf_counter() - t0
            _announce(stop)  # a signal that came after the last step's callback
            save_checkpoint(run_dir, config, model, config.ppo.keep_checkpoints)
            if stop.signum is None:
                write_agent_files(run_dir, model, venv, agent_meta(config, model, run_dir))
    except BaseException as e:  # a full disk, a second Ctrl-C: the record must not say "running"
        _record_failure(run_dir, config, entry, int(model.num_timesteps), e)
        raise
    finally:
        venv.close()
        eval_env.close()
    steps = int(model.num_timesteps) - start_steps
    status = "done" if stop.signum is None else f"interrupted ({signal.Signals(stop.signum).name})"
    rate = steps * config.ppo.action_hold / max(seconds, 1e-9)  # env steps: held cycles too
    entry = {**entry, "status": status, "to_timesteps": int(model.num_timesteps),
             "seconds": round(seconds, 1), "steps_per_second": round(rate, 1)}  # fmt: skip
    record_session(run_dir, config, None, entry)
    return TrainResult(run_dir, int(model.num_timesteps), stop.signum, seconds, rate)


def _record_failure(
    run_dir: Path, config: RunConfig, entry: dict[str, Any], steps: int, error: BaseException
) -> None:
    """Record the session as ``"aborted"`` (a second Ctrl-C) or ``"failed"``, with the error."""
    status = "aborted" if isinstance(error, KeyboardInterrupt) else "failed"
    entry = {**entry, "status": f"{status} ({type(error).__name__}: {error})", "to_timesteps": steps}
    try:
        record_session(run_dir, config, None, entry)
    except (OSError, DualArmError) as e:  # the disk that failed may refuse this record too
        say(f"cannot record the session's end in {run_dir / CONFIG_FILE} ({e}); the next marks it crashed")
