"""Rollouts of any agent as a `Minari <https://minari.farama.org>`_ dataset, for offline RL and
imitation learning.

An agent is anything with stable-baselines3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)``: :class:`agents.AnalyticAgent` (the analytic controller,
zero residual), a trained :class:`agents.ResidualPPOAgent`, or an SB3 model itself. One episode
is run per seed and handed to Minari as an ``EpisodeBuffer`` (``minari.create_dataset_from_buffers``:
Minari's ``DataCollector`` wrapper needs JAX for the same job), and the dataset is written under
``$MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``); ``minari.load_dataset(id)`` loads it.
The metadata key ``"dualarm_gym"`` records the env id, its keyword arguments, the agent, the seeds
and the package version; Minari's own ``env_spec`` holds the same keyword arguments, so
``dataset.recover_environment()`` makes the same env.

Needs the ``datasets`` extra (``minari`` with its HDF5 storage, ``h5py``)::

    python -m dualarm_gym.cli.datasets dualarm/table/analytic-v0 --env DualArmTable-v0 --seeds 0-9
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

import dualarm_gym
from dualarm_gym.errors import DualArmError
from dualarm_gym.tasks import env_ids

METADATA_KEY = "dualarm_gym"


def _minari():
    try:
        import minari
    except ImportError as exc:
        raise ImportError(
            "exporting a dataset needs Minari: pip install 'dualarm_gym[datasets]' (minari and h5py)"
        ) from exc
    return minari


def describe(agent: Any) -> str:
    """What the dataset records as the agent: its ``description`` attribute, else its ``repr``."""
    text = getattr(agent, "description", None)
    return str(text) if text else repr(agent)


def export_minari(
    dataset_id: str,
    env_id: str,
    agent: Any,
    seeds: Iterable[int],
    env_kwargs: Mapping[str, Any] | None = None,
    *,
    deterministic: bool = True,
    description: str | None = None,
    author: str | None = None,
):
    """Record one episode per seed of ``agent`` on ``gym.make(env_id, **env_kwargs)`` as a Minari
    dataset; returns the ``minari.MinariDataset``.

    Args:
        dataset_id: Minari's ``(namespace/)(env_name/)dataset_name-v(version)``, e.g.
            ``"dualarm/table/analytic-v0"``; it must not exist yet.
        env_id: a dualarm_gym env id, e.g. ``"DualArmTable-v0"``.
        agent: an object with SB3's ``predict(obs, state, episode_start, deterministic)``.
        seeds: one episode per seed, reset with it.
        env_kwargs: keyword arguments of ``gym.make`` (JSON-representable: they are recorded).
        deterministic: passed to ``predict``.
        description: the dataset's description (default: env, agent and seeds in words).
        author: the dataset's author.

    Raises:
        DualArmError: no seeds, an unknown env id, env kwargs that cannot be recorded, or a
            dataset of that id already there.
        ImportError: Minari is not installed.
    """
    minari = _minari()
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage import get_dataset_path

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # Minari 0.5 raises TypeError where the version is missing
        raise DualArmError(
            f"a Minari dataset id is (namespace/)name-v(version), e.g. 'dualarm/table/analytic-v0'; "
            f"got {dataset_id!r}"
        ) from None

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise DualArmError("seeds must name at least one episode, got none")
    if env_id not in env_ids():
        raise DualArmError(f"unknown env id {env_id!r}; valid choices: {sorted(env_ids())}")
    env_kwargs = dict(env_kwargs or {})
    try:
        json.dumps(env_kwargs)
    except TypeError as exc:
        raise DualArmError(
            f"env_kwargs must be JSON-representable to be recorded, got {env_kwargs!r}"
        ) from exc
    if get_dataset_path(dataset_id).exists():
        raise DualArmError(
            f"a Minari dataset {dataset_id!r} already exists at {get_dataset_path(dataset_id)}; "
            "choose another name or version (minari.delete_dataset removes it)"
        )
    agent_text = describe(agent)
    env = gym.make(env_id, **env_kwargs)
    try:
        episodes = [_episode(env, agent, seed, i, deterministic) for i, seed in enumerate(seeds)]
        dataset = minari.create_dataset_from_buffers(
            dataset_id,
            episodes,
            env=env,
            algorithm_name=agent_text,
            author=author,
            description=description or f"{agent_text} on {env_id} {env_kwargs}, seeds {seeds}",
            requirements=[f"dualarm_gym=={dualarm_gym.__version__}"],
        )
    finally:
        env.close()
    dataset.storage.update_metadata(
        {
            METADATA_KEY: {
                "env_id": env_id,
                "env_kwargs": env_kwargs,
                "agent": agent_text,
                "seeds": seeds,
                "deterministic": deterministic,
                "version": dualarm_gym.__version__,
            }
        }
    )
    return dataset


def _episode(env: gym.Env, agent: Any, seed: int, index: int, deterministic: bool):
    """One episode of ``agent`` from ``env.reset(seed=seed)`` as a ``minari.EpisodeBuffer``."""
    from minari.data_collector import EpisodeBuffer

    obs, _ = env.reset(seed=seed)
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    state, start, done = None, np.ones(1, dtype=bool), False
    while not done:
        action, state = agent.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        start = np.zeros(1, dtype=bool)
        action = np.asarray(action, dtype=np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
    return EpisodeBuffer(
        id=index,
        seed=seed,
        observations=np.stack(observations),
        actions=np.stack(actions),
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
    )
