"""A training run's settings: the PPO hyperparameters of a YAML file, the env and the schedule.

:func:`make_config` reads the hyperparameters of an env id from a YAML file keyed by env id
(:data:`DEFAULT_HYPERPARAMS`: ``train/hyperparams/ppo.yml``), applies the caller's overrides and
checks every value where it enters (:class:`PPOSettings`, :class:`RunConfig`). Nothing here
needs stable-baselines3 or torch.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import dualarm_gym  # noqa: F401  (registers the env ids that check_env_kwargs makes)
from dualarm_gym.envs.vector import default_threads
from dualarm_gym.errors import DualArmError, choice_error
from dualarm_gym.tasks import env_ids

# The hyperparameter files ship as package data of dualarm_gym.train, found from this file's
# place rather than by importing that package (the agents never import the scripts above them):
# agents/ and train/ are siblings in the checkout, as dualarm_gym/agents and dualarm_gym/train
# are in an installed wheel (pyproject.toml's package-dir).
DEFAULT_HYPERPARAMS = Path(__file__).resolve().parent.parent / "train" / "hyperparams" / "ppo.yml"
ENV_KWARG_OPTIONS = ("jacobian", "control_hz", "gains", "episode_seconds")
VEC_ENVS = ("batch", "subproc", "dummy")
PRIVILEGED = ("none", "critic", "teacher")  # PPOSettings.privileged
LR_SCHEDULES = ("constant", "linear")  # PPOSettings.lr_schedule
ROLLOUTS = ("sb3", "batched")  # PPOSettings.rollouts (dualarm_gym.agents.batched_rollouts)
STAGGER_MODES = ("ahead", "cut")  # PPOSettings.stagger_mode (BatchedVecEnv's stagger)
# what run folders and hyperparameter files from before these settings ran with
LEGACY_PPO = {"target_kl": None, "lr_schedule": "constant", "zero_init": False, "critic_burn_in": 0,
              "fixed_eval_seeds": False, "eval_envs": 1, "action_hold": 1, "rollouts": "sb3",
              "stagger_mode": "ahead"}  # fmt: skip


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
        stagger_mode: how ``stagger_starts`` spreads them: ``"ahead"``, env ``i`` first takes
            ``i/N`` of an episode of zero-action steps that PPO does not see (env steps that are
            not trained on, about 3 % of a 600k-step run of 32 envs); ``"cut"``, env ``i``'s first
            episode is cut short by as much (a time limit, bootstrapped as one), so every env step
            is a training step. Read only with ``stagger_starts``.
        torch_threads: torch threads for PPO's updates; the rollouts and the evaluations run on
            one, beside the env's native threads (the policy is built on one thread whatever
            this says, so that a seed gives one initial policy on any machine).
        frame_stack: observations the policy sees at once, the newest last (SB3's
            ``VecFrameStack``; 1: the current one only, a memoryless policy); the saved agent
            stacks them the same way when it acts.
        lstm_hidden_size: 0 for PPO's memoryless MLP policy; else the hidden size of the LSTM of
            sb3-contrib's ``RecurrentPPO`` (``MlpLstmPolicy``, one layer, the critic's own LSTM),
            a policy with a memory of the whole episode. Not with ``frame_stack > 1``.
        privileged: what sees the episode's drawn conditions (:mod:`dualarm_gym.agents.privileged`):
            ``"none"``; ``"critic"``, an asymmetric actor-critic (the critic sees them, the
            policy only what the robot senses); ``"teacher"``, an RMA teacher (the policy sees
            them too, through an encoder, for a student to imitate). Not ``"none"``: randomised
            conditions, and PPO's memoryless MLP (not with ``frame_stack > 1`` or an LSTM).
        target_kl: PPO's early stop of an update's epochs once the approximate KL divergence
            from the rollout's policy passes 1.5 times this (``None``: no stop).
        lr_schedule: ``"constant"``, or ``"linear"``: the learning rate falls linearly to 0 over
            the run's total env steps (SB3's progress-remaining schedule).
        zero_init: the policy's last layer at zero (weights and bias), so that the untrained
            policy's mean is exactly the zero action, the analytic controller (the residual-RL
            set-up of Silver et al. 2018 and Johannink et al. 2019); the first evaluation is then
            made at step 0, so that ``best/`` holds the zero action until a policy beats it.
        critic_burn_in: env steps at the start of a run during which only the critic learns
            (the policy's parameters frozen), so that its first updates follow a fitted value
            function instead of a random one; 0: none.
        log_std_init: also a list of one value per action entry (a smaller exploration on the
            stiff axes).
        fixed_eval_seeds: each evaluation runs the same episodes (the evaluation env reseeded
            before each), so that ``best/`` is chosen on paired episodes, not on fresh draws.
        eval_envs: envs an evaluation runs its episodes on at once (at most ``n_eval_episodes``).
            1: one env, its episodes one after another; more: env ``i`` starts from the
            evaluation env's seed plus ``i`` (SB3's convention), so that with ``eval_envs`` equal
            to ``n_eval_episodes`` and ``fixed_eval_seeds`` the validation episodes are seeds
            ``VALIDATION_SEED + i``, the policy search's own; in the batched env they are stepped
            together (an evaluation of 8 episodes in about the time of one).
        action_hold: control cycles each of the policy's actions is held (1: it acts every
            cycle; ``k``: a decision every ``k`` cycles, a slower residual, as VICES and robosuite
            run a policy at a few Hz over a faster controller). The batched env steps the ``k``
            cycles natively and returns their summed reward, so one of SB3's timesteps is then a
            decision: ``n_timesteps``, ``n_steps``, ``checkpoint_every``, ``eval_every`` and
            ``critic_burn_in`` count decisions, ``k`` env steps each (``gamma`` discounts per
            decision), and the saved agent holds its actions the same way when it acts. Batched
            env only; PPO's memoryless MLP (not with ``frame_stack > 1`` or an LSTM).
        rollouts: how PPO collects its rollouts. ``"sb3"``: SB3's ``collect_rollouts``, the
            policy's forward pass in torch once per step; ``"batched"``: the same rollouts, the
            action's mean in numpy, the values and log-probabilities in one pass over the
            rollout (:mod:`dualarm_gym.agents.batched_rollouts`). Batched env only; PPO's
            memoryless MLP (not with ``frame_stack > 1``, an LSTM or a privileged critic).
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
    frame_stack: int
    lstm_hidden_size: int
    privileged: str
    target_kl: float | None
    lr_schedule: str
    zero_init: bool
    critic_burn_in: int
    fixed_eval_seeds: bool
    eval_envs: int
    action_hold: int
    rollouts: str
    stagger_mode: str

    def __post_init__(self):
        # Each field checked and stored as a plain Python value (numpy scalars are accepted; a
        # string where a number or a bool belongs, as YAML gives for "false" or 3e-4, is an error).
        checked: dict[str, Any] = {}
        for name in ("n_timesteps", "n_steps", "n_epochs", "checkpoint_every", "keep_checkpoints",
                     "eval_every", "n_eval_episodes", "n_envs", "torch_threads", "frame_stack",
                     "eval_envs", "action_hold"):  # fmt: skip
            checked[name] = _int_value(name, getattr(self, name), 1)
        if checked["eval_envs"] > checked["n_eval_episodes"]:
            raise DualArmError(
                f"eval_envs ({checked['eval_envs']}) must be at most n_eval_episodes "
                f"({checked['n_eval_episodes']}): an env beyond the episodes would have none to run"
            )
        checked["batch_size"] = _int_value("batch_size", self.batch_size, 2)  # SB3 needs more than 1
        checked["lstm_hidden_size"] = _int_value("lstm_hidden_size", self.lstm_hidden_size, 0)
        if checked["lstm_hidden_size"] and checked["frame_stack"] > 1:
            raise DualArmError(
                f"give a policy one memory: frame_stack {checked['frame_stack']} (a window) or "
                f"lstm_hidden_size {checked['lstm_hidden_size']} (an LSTM), not both"
            )
        if checked["action_hold"] > 1 and (checked["lstm_hidden_size"] or checked["frame_stack"] > 1):
            raise DualArmError(
                f"action_hold {checked['action_hold']} is built on PPO's memoryless MLP policy: set "
                f"frame_stack 1 and lstm_hidden_size 0, got frame_stack {checked['frame_stack']} "
                f"and lstm_hidden_size {checked['lstm_hidden_size']}"
            )
        if checked["action_hold"] > 1 and self.privileged == "teacher":
            raise DualArmError(
                f"action_hold {checked['action_hold']} is not for an RMA teacher (its student acts every "
                "cycle): set action_hold 1 or privileged 'none' or 'critic'"
            )
        for name, low, open_low in (("learning_rate", 0, True), ("clip_range", 0, True),
                                    ("vf_coef", 0, True), ("max_grad_norm", 0, True),
                                    ("clip_obs", 0, True), ("ent_coef", 0, False)):  # fmt: skip
            checked[name] = _float_value(name, getattr(self, name), low, open_low)
        log_std = self.log_std_init
        if isinstance(log_std, Sequence) and not isinstance(log_std, (str, bytes)):
            if not log_std:
                raise DualArmError("log_std_init must be a number or a non-empty list of numbers, got []")
            checked["log_std_init"] = tuple(
                _float_value(f"log_std_init[{i}]", v, None, False) for i, v in enumerate(log_std)
            )
        else:
            checked["log_std_init"] = _float_value("log_std_init", log_std, None, False)
        checked["target_kl"] = (
            None if self.target_kl is None else _float_value("target_kl", self.target_kl, 0, True)
        )
        if self.lr_schedule not in LR_SCHEDULES:
            raise choice_error("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        if self.rollouts not in ROLLOUTS:
            raise choice_error("rollouts", self.rollouts, ROLLOUTS)
        if self.rollouts == "batched" and (
            checked["lstm_hidden_size"] or checked["frame_stack"] > 1 or self.privileged != "none"
        ):
            raise DualArmError(
                f"rollouts 'batched' is built on PPO's memoryless MLP policy: set frame_stack 1, "
                f"lstm_hidden_size 0 and privileged 'none', got frame_stack {checked['frame_stack']}, "
                f"lstm_hidden_size {checked['lstm_hidden_size']} and privileged {self.privileged!r}"
            )
        checked["rollouts"] = str(self.rollouts)
        checked["critic_burn_in"] = _int_value("critic_burn_in", self.critic_burn_in, 0)
        for name in ("zero_init", "fixed_eval_seeds"):
            checked[name] = _bool_value(name, getattr(self, name))
        if checked["zero_init"] and checked["lstm_hidden_size"]:
            raise DualArmError("zero_init is PPO's MLP policy's: set lstm_hidden_size 0")
        for name in ("gamma", "gae_lambda"):
            checked[name] = _float_value(name, getattr(self, name), 0, True, high=1)
        for name in ("norm_obs", "norm_reward", "stagger_starts"):
            checked[name] = _bool_value(name, getattr(self, name))
        if self.stagger_mode not in STAGGER_MODES:
            raise choice_error("stagger_mode", self.stagger_mode, STAGGER_MODES)
        checked["stagger_mode"] = str(self.stagger_mode)
        if self.privileged not in PRIVILEGED:
            raise choice_error("privileged", self.privileged, PRIVILEGED)
        if self.privileged != "none" and (checked["lstm_hidden_size"] or checked["frame_stack"] > 1):
            raise DualArmError(
                f"privileged {self.privileged!r} is built on PPO's memoryless MLP policy: set "
                f"frame_stack 1 and lstm_hidden_size 0, got frame_stack {checked['frame_stack']} "
                f"and lstm_hidden_size {checked['lstm_hidden_size']}"
            )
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
        if isinstance(self.log_std_init, tuple):
            out["log_std_init"] = list(self.log_std_init)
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
        if self.ppo.action_hold > 1 and self.vec_env != "batch":
            raise DualArmError(
                f"action_hold {self.ppo.action_hold} needs vec_env 'batch' (only the batched env can stop "
                f"an env whose episode ends inside a hold), got {self.vec_env!r}"
            )
        if self.ppo.rollouts == "batched" and self.vec_env != "batch":
            raise DualArmError(
                f"rollouts 'batched' needs vec_env 'batch' (its infos and its steps), got {self.vec_env!r}"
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
        legacy = {
            "n_envs": n_envs,
            "torch_threads": 1,
            "stagger_starts": False,
            "frame_stack": 1,
            "lstm_hidden_size": 0,
            "privileged": "none",
            **LEGACY_PPO,
        }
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
    ids = env_ids()
    if env_id in ids:
        return env_id
    close = difflib.get_close_matches(str(env_id), list(ids), n=3, cutoff=0.5)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    raise DualArmError(f"unknown env id {env_id!r}{hint} Valid ids: {sorted(ids)}")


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
    check_batch(config)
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


def with_overrides(
    config: RunConfig, *, timesteps: int | None = None, n_envs: int | None = None
) -> RunConfig:
    """``config`` with a new total of env steps and number of parallel envs (``None``: as it
    has them), checked as :func:`make_config` checks them (a resumed run's settings)."""
    if timesteps is not None:
        config = dataclasses.replace(config, total_timesteps=_int_value("timesteps", timesteps, 1))
    if n_envs is not None:
        config = dataclasses.replace(config, n_envs=_int_value("n_envs", n_envs, 1))
    check_batch(config)
    return config


def check_batch(config: RunConfig) -> None:
    """An error where PPO's minibatch is larger than a rollout (``n_steps * n_envs``)."""
    rollout = config.ppo.n_steps * config.n_envs
    if config.ppo.batch_size > rollout:
        raise DualArmError(
            f"batch_size {config.ppo.batch_size} exceeds the rollout size n_steps * n_envs = {rollout}"
        )
