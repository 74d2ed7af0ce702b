"""A constant residual as an agent: one action held for a whole episode (:class:`ConstantAgent`),
or one per seed, the per-condition oracle (:class:`PerSeedConstant`); :func:`load_constant` reads
the result file of a search (:mod:`dualarm_gym.experiments.baselines`)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

# importing any dualarm_gym module registers the env ids that gym.make finds here
from dualarm_gym.agents.contextual import check_obs_shape
from dualarm_gym.errors import CorruptFile, DualArmError


def is_constant(path: str | Path) -> bool:
    """Whether ``path`` is a constant residual (a result file of :func:`load_constant`)."""
    return str(path).endswith(".json") and Path(path).is_file()


class ConstantAgent:
    """One action for every step: a constant residual on the analytic gains, SB3's ``predict``.

    Args:
        action: the held action, entries in [-1, 1].
        obs_dim: size of the observations ``predict`` accepts (``None``: any).
        source: the file it was loaded from, named in the errors of :meth:`predict`.
    """

    def __init__(
        self, action: Sequence[float] | np.ndarray, obs_dim: int | None = None, source: str | None = None
    ):
        self.action = np.asarray(action, dtype=np.float32)
        if self.action.ndim != 1 or not np.all(np.isfinite(self.action)):
            raise DualArmError(f"a constant action must be a finite vector, got {action!r}")
        self.obs_dim = obs_dim
        self.source = source

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = check_obs_shape(obs, self.obs_dim, "constant residual", self.source)
        if obs.ndim == 1:
            return self.action.copy(), state
        return np.tile(self.action, (obs.shape[0], 1)), state

    def __repr__(self) -> str:
        return f"ConstantAgent({np.round(self.action, 4).tolist()})"


class PerSeedConstant:
    """The per-condition oracle as an agent: a constant residual of its own for each seed (each
    seed draws one condition). The evaluation asks :meth:`for_seed` before an episode; it knows
    only the seeds it was searched on.

    Args:
        actions: seed -> the held action of that seed's episode.
        obs_dim: size of the observations its agents accept (``None``: any).
        source: the file it was loaded from, named in the errors of its agents.
    """

    def __init__(
        self, actions: dict[int, Sequence[float]], obs_dim: int | None = None, source: str | None = None
    ):
        self.actions = {int(k): ConstantAgent(v, obs_dim, source) for k, v in actions.items()}

    def for_seed(self, seed: int) -> ConstantAgent:
        if int(seed) not in self.actions:
            raise DualArmError(
                f"the oracle was searched on seeds {sorted(self.actions)}, not on seed {seed}; "
                "search that seed with `python -m dualarm_gym.experiments.baselines --oracle`"
            )
        return self.actions[int(seed)]

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        raise DualArmError("a per-seed oracle acts only on the seed it was searched on: use for_seed(seed)")


CONSTANT_FILE = (
    "a JSON object with 'env_id' (a string), 'env_kwargs' (an object) and 'constant_action' "
    "(a list of numbers), 'actions_by_seed' (an object of seed -> list of numbers) or 'contextual' "
    "(a distilled oracle: an object with 'model', 'probe_steps' and 'window_start')"
)
"""What a constant-residual result file holds (for messages)."""


def load_constant(path: str | Path) -> tuple[ConstantAgent | PerSeedConstant, str, dict[str, Any]]:
    """``(agent, env_id, env_kwargs)`` from a search's (or an oracle's) result file.

    Raises:
        CorruptFile: the file is not UTF-8 JSON, lacks a key, holds a value of the wrong type, or
            holds actions of another size than the action of the env it names.
    """
    where = repr(str(path))
    try:
        doc = json.loads(Path(path).read_bytes().decode("utf-8"))
    except OSError as e:
        raise CorruptFile(f"cannot read the constant-residual file {where}: {e}") from None
    except UnicodeDecodeError as e:
        raise CorruptFile(f"{where} is not UTF-8 text ({e}); expected {CONSTANT_FILE}") from None
    except json.JSONDecodeError as e:
        raise CorruptFile(f"{where} is not valid JSON ({e}); expected {CONSTANT_FILE}") from None
    if not isinstance(doc, dict):
        raise CorruptFile(f"{where} holds a JSON {type(doc).__name__}; expected {CONSTANT_FILE}")
    if not any(k in doc for k in ("constant_action", "actions_by_seed", "contextual", "schedule")):
        raise CorruptFile(
            f"{where} is not a constant-residual result (no 'constant_action', 'actions_by_seed', "
            f"'contextual' or 'schedule'); expected {CONSTANT_FILE}"
        )
    env_id, env_kwargs = doc.get("env_id"), doc.get("env_kwargs")
    if not isinstance(env_id, str):
        raise CorruptFile(f"{where}: 'env_id' must be a string, got {env_id!r}; expected {CONSTANT_FILE}")
    if not isinstance(env_kwargs, dict):
        raise CorruptFile(
            f"{where}: 'env_kwargs' must be an object, got {env_kwargs!r}; expected {CONSTANT_FILE}"
        )
    obs_dim, action_dim = _env_dims(where, env_id, env_kwargs)
    if "contextual" in doc:
        return (
            _contextual(where, doc["contextual"], env_id, obs_dim, action_dim, str(path)),
            env_id,
            env_kwargs,
        )
    if "schedule" in doc:  # a linear gain schedule of the policy search (agents/schedule.py)
        from dualarm_gym.agents.schedule import schedule_agent

        try:
            agent = schedule_agent(where, doc["schedule"], env_id, env_kwargs, action_dim)
            if "fallback" in doc:  # with its fallback to the zero action (agents/fallback.py)
                from dualarm_gym.agents.fallback import FallbackAgent

                agent = FallbackAgent(agent, doc["fallback"])
            return agent, env_id, env_kwargs  # type: ignore[return-value]
        except (DualArmError, KeyError, TypeError, ValueError) as e:
            raise CorruptFile(f"{where}: {e}") from None
    if "constant_action" in doc:
        action = _constant_action(where, "constant_action", doc["constant_action"], env_id, action_dim)
        return ConstantAgent(action, obs_dim, str(path)), env_id, env_kwargs
    by_seed = doc["actions_by_seed"]
    if not isinstance(by_seed, dict) or not by_seed:
        raise CorruptFile(f"{where}: 'actions_by_seed' must be an object of seed -> action, got {by_seed!r}")
    actions: dict[int, Sequence[float]] = {}
    for key, value in by_seed.items():
        try:
            seed = int(key)
        except ValueError:
            raise CorruptFile(
                f"{where}: the keys of 'actions_by_seed' must be seeds (integers), got {key!r}"
            ) from None
        actions[seed] = _constant_action(where, f"actions_by_seed[{key!r}]", value, env_id, action_dim)
    return PerSeedConstant(actions, obs_dim, str(path)), env_id, env_kwargs


def _env_dims(where: str, env_id: str, env_kwargs: dict[str, Any]) -> tuple[int, int]:
    """``(obs_dim, action_dim)`` of the env a constant-residual file names."""
    try:
        env = gym.make(env_id, **env_kwargs)
    except (gym.error.Error, TypeError, ValueError) as e:  # unknown id, unknown or bad kwarg
        raise CorruptFile(
            f"{where} names env {env_id!r} with env_kwargs {env_kwargs!r}, which cannot be made: {e}"
        ) from e
    try:
        obs_shape, action_shape = env.observation_space.shape, env.action_space.shape
        assert obs_shape is not None and action_shape is not None
        return obs_shape[0], action_shape[0]
    finally:
        env.close()


def _constant_action(where: str, key: str, value: Any, env_id: str, action_dim: int) -> list[float]:
    """``value`` as an action of ``action_dim`` finite numbers, else an error naming ``key``."""
    numbers = None
    if isinstance(value, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        try:
            numbers = [float(v) for v in value]
        except OverflowError:  # an int beyond float's range
            numbers = None
    if numbers is None or not all(map(math.isfinite, numbers)):
        raise CorruptFile(f"{where}: {key!r} must be a list of finite numbers, got {value!r}")
    if len(numbers) != action_dim:
        raise CorruptFile(
            f"{where}: {key!r} must have the action shape ({action_dim},) of {env_id}, got ({len(numbers)},)"
        )
    return numbers


def _contextual(where: str, doc: Any, env_id: str, obs_dim: int, action_dim: int, source: str):
    """The distilled oracle of a file's ``'contextual'`` object (:mod:`dualarm_gym.agents.contextual`)."""
    from dualarm_gym.agents.contextual import ContextualGainsAgent, model_from_json

    if not isinstance(doc, dict) or not all(k in doc for k in ("model", "probe_steps", "window_start")):
        raise CorruptFile(
            f"{where}: 'contextual' must be an object with 'model', 'probe_steps' and 'window_start'"
        )
    try:
        model = model_from_json(doc["model"])
        agent = ContextualGainsAgent(
            model, int(doc["probe_steps"]), int(doc["window_start"]), obs_dim, source
        )
    except (DualArmError, TypeError, ValueError) as e:
        raise CorruptFile(f"{where}: 'contextual' is not a distilled oracle: {e}") from None
    if agent.action_dim != action_dim:
        raise CorruptFile(
            f"{where}: the distilled model's actions have size {agent.action_dim}, "
            f"the action of {env_id} {action_dim}"
        )
    return agent
