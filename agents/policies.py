"""Agents with SB3's ``predict`` interface: the analytic controller and a residual-gain PPO policy.

Both implement ``predict(obs, state=None, episode_start=None, deterministic=True) -> (actions,
state)`` for one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``, so
``stable_baselines3.common.evaluation.evaluate_policy`` and :mod:`dualarm_gym.evaluation` score them
the same way.
"""

from __future__ import annotations

import functools
import io
import json
import numbers
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from dualarm_gym.agents.agent_files import (
    CONSTANT_FILE,
    FALLBACK_FILE,
    META_FILE,
    MODEL_FILE,
    VECNORM_FILE,
    AgentMismatch,
    AgentSnapshot,
    DamagedAgent,
    read_agent,
    read_meta,
    read_vec_normalize,
)
from dualarm_gym.agents.observations import check_hold, check_obs, held_actions
from dualarm_gym.errors import DualArmError
from dualarm_gym.layout import MAX_COLUMNS, ObservationLayout

if TYPE_CHECKING:
    from dualarm_gym.agents.adaptation import StudentAgent

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
"""The policies that ship with the package, one folder each (``table_JR``, ``table_JR_prime``)."""


# The observation sizes of the dual-arm envs: the layout's, for any number of controlled columns.
ENV_OBS_SIZES = tuple(ObservationLayout(n).size for n in range(1, MAX_COLUMNS + 1))


class AnalyticAgent:
    """The analytic controller alone: the all-zero residual (every gain factor ``2**0 = 1``).

    Args:
        action_dim: size of the env's action vector (6 for the dual-arm envs).
        obs_dim: size of the observations ``predict`` accepts; ``None``: those of the dual-arm
            envs (:data:`ENV_OBS_SIZES`: 50 without mobile bases, 62 with).
    """

    def __init__(self, action_dim: int = 6, obs_dim: int | None = None):
        self.action_dim = _positive_int("action_dim", action_dim)
        self.obs_dim = None if obs_dim is None else _positive_int("obs_dim", obs_dim)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """Zero actions: ``(action_dim,)`` for one observation, ``(n, action_dim)`` for a batch."""
        obs = check_obs(obs, ENV_OBS_SIZES if self.obs_dim is None else (self.obs_dim,))
        return np.zeros((*obs.shape[:-1], self.action_dim), dtype=np.float32), state

    def __repr__(self) -> str:
        shown = "" if self.obs_dim is None else f", obs_dim={self.obs_dim}"
        return f"AnalyticAgent(action_dim={self.action_dim}{shown})"


def _positive_int(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value <= 0:
        raise DualArmError(f"{name} must be a positive int, got {value!r}")
    return int(value)


class ResidualPPOAgent:
    """A trained PPO residual policy with the observation normalisation it was trained under.

    Args:
        model: the ``stable_baselines3.PPO`` model (or sb3-contrib's ``RecurrentPPO``, whose LSTM
            states are :meth:`predict`'s state).
        vec_normalize: its ``VecNormalize`` (unpickled, no env attached); only its observation
            statistics are used, and they are not updated.
        env_id: the env id the policy was trained on.
        env_kwargs: the env kwargs it was trained with.
        meta: the rest of the saved metadata (``agent.json``); its ``frame_stack`` (default 1) is
            how many observations the policy sees at once (SB3's ``VecFrameStack`` in training),
            its ``action_hold`` (default 1) how many control cycles each of its actions is held.
        path: where it was loaded from, named in the errors of :meth:`predict` (``None``: not
            loaded from files).
    """

    def __init__(
        self,
        model,
        vec_normalize,
        env_id: str,
        env_kwargs: dict[str, Any],
        meta=None,
        path: str | None = None,
    ):
        self.model = model
        self.vec_normalize = vec_normalize
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)
        self.meta = dict(meta or {})
        self.path = path
        self.frame_stack = int(self.meta.get("frame_stack", 1))
        # trained with an asymmetric critic: the model's observation ends with this many entries
        # that only its critic reads (dualarm_gym.agents.privileged); they are given as zeros
        self.n_private = int(self.meta.get("privileged_features", 0))
        self.hold = check_hold(self.meta.get("action_hold", 1), "a PPO agent")

    def normalize_obs(self, obs) -> np.ndarray:
        """Observations as the policy saw them in training (clipped z-scores) [-]."""
        return self.vec_normalize.normalize_obs(np.asarray(obs, dtype=np.float32))

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """The policy's residual actions in ``[-1, 1]``: ``(6,)`` for one observation, ``(n, 6)``
        for a batch.

        A recurrent policy (sb3-contrib's ``RecurrentPPO``) returns its LSTM states as the
        state, to be passed back in the same way.
        With ``frame_stack > 1`` the returned state holds the stack of the last observations
        (SB3's ``StackedObservations``, as in training): pass it back with the next observation,
        and ``episode_start`` true where an episode begins (its history is then zeros, as after a
        reset in training); ``state=None`` starts every episode anew.
        With ``action_hold > 1`` the policy decides on an episode's first cycle and every
        ``action_hold`` cycles after it, as in training, and holds its action between: the state
        is ``(held actions, cycles since their decision)``, passed back in the same way."""
        stacked = self.model.observation_space.shape
        shape = ((stacked[0] - self.n_private) // self.frame_stack,)
        source = "" if self.path is None else f" {self.path!r}"
        owner = f"agent{source} (trained on {self.env_id}, observation shape {shape})"
        obs = check_obs(obs, shape, owner).astype(np.float32)
        if self.hold > 1:  # a memoryless policy (frame_stack 1, no LSTM: load and training check it)
            n_action = int(self.model.action_space.shape[0])
            decide = functools.partial(self._memoryless, deterministic=deterministic)
            held, state = held_actions(
                decide, obs.reshape(-1, shape[0]), self.hold, n_action, state, episode_start
            )
            return (held[0] if obs.ndim == 1 else held), state
        if self.n_private:
            zeros = np.zeros((*obs.shape[:-1], self.n_private), np.float32)
            return self.model.predict(
                self.normalize_obs(np.concatenate([obs, zeros], -1)), state, episode_start, deterministic
            )
        if self.frame_stack == 1:
            return self.model.predict(self.normalize_obs(obs), state, episode_start, deterministic)
        from gymnasium import spaces
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        batch = obs.reshape(-1, shape[0])
        n = batch.shape[0]
        if state is None or state.stacked_obs.shape[0] != n:
            space = spaces.Box(-np.inf, np.inf, shape, np.float32)
            state = StackedObservations(n, self.frame_stack, space)
            history = state.reset(batch)
        else:
            starts = np.zeros(n, bool) if episode_start is None else np.broadcast_to(episode_start, (n,))
            infos = [{"terminal_observation": batch[i]} if starts[i] else {} for i in range(n)]
            history, _ = state.update(batch, starts, infos)
        action, _ = self.model.predict(self.normalize_obs(history), None, None, deterministic)
        return (action[0] if obs.ndim == 1 else action), state

    def _memoryless(self, rows: np.ndarray, deterministic: bool) -> np.ndarray:
        """The actions of a memoryless policy for the observation rows ``(n, obs_dim)``."""
        if self.n_private:
            rows = np.concatenate([rows, np.zeros((len(rows), self.n_private), np.float32)], -1)
        return self.model.predict(self.normalize_obs(rows), None, None, deterministic)[0]

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps)

    def __repr__(self) -> str:
        return (
            f"ResidualPPOAgent(env_id={self.env_id!r}, env_kwargs={self.env_kwargs!r}, "
            f"num_timesteps={self.num_timesteps})"
        )


def _ppo():
    from stable_baselines3 import PPO

    return PPO


def _recurrent_ppo():
    from sb3_contrib import RecurrentPPO

    return RecurrentPPO


# agent.json's "algo" -> its class (imported only when a policy of it is loaded)
ALGORITHMS = {"PPO": _ppo, "RecurrentPPO": _recurrent_ppo}


def trained_robot(agent) -> str | None:
    """The ``robot_model`` an agent was trained on (its ``env_kwargs``'; ``"lwr"`` where they name
    none); ``None`` for an agent that records no env (the analytic controller, a constant)."""
    kwargs = getattr(agent, "env_kwargs", None)
    if not isinstance(kwargs, dict):
        return None
    robot = kwargs.get("robot_model", "lwr")
    return str(getattr(robot, "name", robot))


def check_env(agent, env) -> None:
    """Refuse ``env`` for ``agent`` where it runs another robot than the one the agent was trained
    on: observations of two robots can have the same shape (the Panda pair's and the LWR pair's
    both have 50 entries), so :meth:`predict` alone cannot tell them apart.

    Raises:
        AgentMismatch: the robots differ (both named).
    """
    config = getattr(getattr(env, "unwrapped", env), "config", None)
    running = getattr(config, "robot_model", None)
    if running is not None:
        check_robot(agent, str(getattr(running, "name", running)))


def check_robot(agent, running: str) -> None:
    """Refuse to let ``agent`` act on the robot ``running`` (a ``robot_model`` name) where it was
    trained on another (:func:`check_env`).

    Raises:
        AgentMismatch: the robots differ (both named).
    """
    trained = trained_robot(agent)
    if trained is not None and running != trained:
        source = getattr(agent, "path", None)
        raise AgentMismatch(
            f"the agent {source!r} was trained on robot_model {trained!r} and cannot act on an env of "
            f"robot_model {running!r}: evaluate it on {trained!r}, or train one for {running!r}"
        )


def load(path: str | Path | AgentSnapshot, device: str = "cpu") -> ResidualPPOAgent | StudentAgent:
    """Load a saved residual policy, from its files as read once (:func:`read_agent`).

    Args:
        path: a run folder (its final model), an agent folder (``best/``, a checkpoint,
            ``PRETRAINED_DIR / name``), the ``model.zip`` inside one, or their
            :class:`AgentSnapshot`.
        device: torch device for the policy.

    Returns:
        The agent, with the ``env_id`` and ``env_kwargs`` it was trained on (its robot among
        them: :func:`check_env` refuses an env of another robot).

    Raises:
        DualArmError: the path is missing or holds no model.
        DamagedAgent: a file cannot be read, or the model's spaces or the normaliser's observation
            shape differ from those of the env that ``agent.json`` records; the message names
            the file and what is wrong.
    """
    snap = path if isinstance(path, AgentSnapshot) else read_agent(path)
    if CONSTANT_FILE in snap.files:
        raise DualArmError(
            f"{snap.source!r} is a constant residual, not a policy: load it with "
            "dualarm_gym.agents.load_constant"
        )
    meta_path, vecnorm_path, model_path = (snap.where(r) for r in (META_FILE, VECNORM_FILE, MODEL_FILE))
    meta = read_meta(snap)
    env_id, env_kwargs = meta["env_id"], meta["env_kwargs"]
    if meta.get("algo") == "RMA":  # an RMA student: its teacher's policy and its adaptation module
        from dualarm_gym.agents.adaptation import load_student

        return load_student(snap)
    if meta.get("privileged") == "teacher":
        raise DualArmError(
            f"{snap.source!r} is an RMA teacher, whose policy acts on the drawn conditions, which a robot "
            "does not sense: load its student (python -m dualarm_gym.agents.adaptation)"
        )
    obs_shape, action_shape = _env_shapes(env_id, env_kwargs, Path(meta_path))
    frame_stack = meta.get("frame_stack", 1)
    if isinstance(frame_stack, bool) or not isinstance(frame_stack, int) or frame_stack < 1:
        raise DamagedAgent(
            f"agent metadata {meta_path!r}: frame_stack must be an int >= 1, got {frame_stack!r}"
        )
    hold = meta.get("action_hold", 1)
    if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
        raise DamagedAgent(f"agent metadata {meta_path!r}: action_hold must be an int >= 1, got {hold!r}")
    if hold > 1 and (frame_stack > 1 or meta.get("algo", "PPO") != "PPO"):
        raise DamagedAgent(
            f"agent metadata {meta_path!r}: action_hold {hold} is PPO's memoryless MLP policy's, "
            f"got algo {meta.get('algo', 'PPO')!r} with frame_stack {frame_stack}"
        )
    private = meta.get("privileged_features", 0)
    if isinstance(private, bool) or not isinstance(private, int) or private < 0:
        raise DamagedAgent(
            f"agent metadata {meta_path!r}: privileged_features must be an int >= 0, got {private!r}"
        )
    # what the policy and its normaliser see: the stacked observations, then the critic's entries
    obs_shape = (obs_shape[0] * frame_stack + private,)
    vec_normalize = read_vec_normalize(snap)
    algo = meta.get("algo", "PPO")
    if algo not in ALGORITHMS:
        raise DamagedAgent(
            f"agent metadata {meta_path!r}: unknown algo {algo!r}; valid choices: {list(ALGORITHMS)}"
        )
    cls = ALGORITHMS[algo]()
    try:
        model = cls.load(io.BytesIO(snap.files[MODEL_FILE]), device=device)
    except Exception as e:  # zipfile, torch and json errors alike mean an unreadable model
        raise DamagedAgent(
            f"cannot read model {model_path!r} (corrupt or not an SB3 {algo} .zip): {e!r}"
        ) from e
    env = f"{env_id} with the env_kwargs of {meta_path!r}"
    for space, found, expected in (
        ("observation", model.observation_space.shape, obs_shape),
        ("action", model.action_space.shape, action_shape),
    ):
        if found != expected:
            raise DamagedAgent(
                f"model {model_path!r} has {space} shape {found}, but {env} has {space} shape {expected}"
            )
    normalised = [getattr(getattr(vec_normalize, "observation_space", None), "shape", None)]
    if getattr(vec_normalize, "obs_rms", None) is not None:  # the statistics normalize_obs applies
        normalised.append(np.shape(vec_normalize.obs_rms.mean))
    for found in normalised:
        if found != obs_shape:
            raise DamagedAgent(
                f"VecNormalize statistics {vecnorm_path!r} normalise observations of shape {found}, "
                f"but {env} has observation shape {obs_shape}"
            )
    path = snap.source if isinstance(path, AgentSnapshot) else path
    agent = ResidualPPOAgent(model, vec_normalize, env_id, env_kwargs, meta, path=str(path))
    if FALLBACK_FILE in snap.files:  # the policy hands over to the zero action where it must
        from dualarm_gym.agents.fallback import FallbackAgent

        try:
            return FallbackAgent(agent, json.loads(snap.files[FALLBACK_FILE].decode("utf-8")))  # type: ignore[return-value]
        except (UnicodeDecodeError, ValueError, KeyError, TypeError, DualArmError) as e:
            raise DamagedAgent(f"{snap.where(FALLBACK_FILE)} is not a fallback's bounds: {e!r}") from None
    return agent


def _env_shapes(
    env_id: str, env_kwargs: dict[str, Any], meta_path: Path
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(observation shape, action shape)`` of the env that ``agent.json`` records."""
    try:
        env = gym.make(env_id, **env_kwargs)
    except (gym.error.Error, TypeError, ValueError) as e:  # unknown id, unknown or bad kwarg
        raise DamagedAgent(
            f"agent metadata {str(meta_path)!r} records env {env_id!r} with env_kwargs {env_kwargs!r}, "
            f"which cannot be made: {e}"
        ) from e
    obs_shape, action_shape = env.observation_space.shape, env.action_space.shape
    env.close()
    assert obs_shape is not None and action_shape is not None  # Box spaces
    return obs_shape, action_shape
