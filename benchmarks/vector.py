"""Vectorised throughput: subprocess vector envs with 1 and 2 workers, and PPO training speed.

Both vector envs run every env in a worker process, so 1 worker vs 2 compares like with like; the
throughput is env steps (summed over workers) per second of wall time, episodes' auto-resets
included. PPO trains an ``MlpPolicy`` on a ``DummyVecEnv`` (1 env, in process, as usual) and on a
``SubprocVecEnv`` (2 envs) for the same number of steps with the same rollout size.
"""

from __future__ import annotations

import functools
import statistics
import time

import gymnasium as gym
import numpy as np

from benchmarks.common import make_env


def _block_rate(vec_env, n_envs: int, steps: int) -> float:
    action = np.zeros((n_envs, 6), dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        vec_env.step(action)
    return n_envs * steps / (time.perf_counter() - t0)


def _scaling(make_vec, steps: int, warmup: int, repeats: int) -> dict:
    """1 worker against 2, both open at once and timed in alternating blocks (an idle vector env's
    workers sleep), so that a shared machine's load drifts fall on both alike.

    Args:
        make_vec: ``n_envs -> (vector env, reset function)``.
    """
    vecs = {n: make_vec(n) for n in (1, 2)}
    try:
        for n, (vec, reset) in vecs.items():
            reset()
            _block_rate(vec, n, warmup)
        rates: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(repeats):
            for n, (vec, _) in vecs.items():
                rates[n].append(_block_rate(vec, n, steps))
    finally:
        for vec, _ in vecs.values():
            vec.close()
    ratios = [two / one for one, two in zip(rates[1], rates[2], strict=True)]
    return {
        "1": {"n_envs": 1, "steps_per_s": statistics.median(rates[1]), "samples": rates[1]},
        "2": {"n_envs": 2, "steps_per_s": statistics.median(rates[2]), "samples": rates[2]},
        "ratio_2_over_1": statistics.median(ratios),
        "ratios": ratios,
    }


def gym_async(steps: int, warmup: int, repeats: int, control_hz: float = 125) -> dict:
    """``gymnasium.vector.AsyncVectorEnv`` env steps per second, 1 and 2 workers."""
    import gymnasium as gym

    def make(n):
        vec = gym.vector.AsyncVectorEnv([functools.partial(make_env, control_hz)] * n)
        return vec, lambda: vec.reset(seed=0)

    return _scaling(make, steps, warmup, repeats)


def sb3_subproc(steps: int, warmup: int, repeats: int, control_hz: float = 125) -> dict:
    """``stable_baselines3`` ``SubprocVecEnv`` env steps per second, 1 and 2 workers."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make(n):
        vec = SubprocVecEnv([functools.partial(make_env, control_hz)] * n)
        vec.seed(0)
        return vec, vec.reset

    return _scaling(make, steps, warmup, repeats)


class NoopEnv(gym.Env):
    """An env of the benchmarked env's spaces and info whose step does nothing: its vector
    throughput is the vector machinery's own ceiling (pipes, pickling, process wake-ups) here."""

    def __init__(self):
        env = make_env()
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self._obs = np.zeros(self.observation_space.shape, self.observation_space.dtype)
        env.reset(seed=0)
        self._info = env.step(np.zeros(6, np.float32))[4]
        env.close()
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs.copy(), {}

    def step(self, action):
        self._t += 1
        return self._obs.copy(), 0.0, False, self._t >= 1250, dict(self._info)


def sb3_subproc_noop(steps: int, warmup: int, repeats: int) -> dict:
    """``SubprocVecEnv`` of :class:`NoopEnv`, 1 and 2 workers: the IPC ceiling."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make(n):
        vec = SubprocVecEnv([NoopEnv] * n)
        return vec, vec.reset

    return _scaling(make, steps, warmup, repeats)


def ppo(n_envs: int, total_steps: int, rollout_steps: int, batch_size: int, control_hz: float = 125) -> dict:
    """Steps per second of ``PPO.learn(total_steps)``: rollouts and updates together.

    Args:
        n_envs: 1 (``DummyVecEnv``) or more (``SubprocVecEnv``).
        total_steps: env steps to train for.
        rollout_steps: rollout buffer size summed over envs (``n_steps = rollout_steps // n_envs``).
        batch_size: PPO minibatch size (10 epochs per rollout).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    vec_cls = DummyVecEnv if n_envs == 1 else SubprocVecEnv
    vec = make_vec_env(functools.partial(make_env, control_hz), n_envs=n_envs, seed=0, vec_env_cls=vec_cls)
    try:
        model = PPO(
            "MlpPolicy",
            vec,
            n_steps=rollout_steps // n_envs,
            batch_size=batch_size,
            n_epochs=10,
            seed=0,
            device="cpu",
            verbose=0,
        )
        t0 = time.perf_counter()
        model.learn(total_timesteps=total_steps)
        wall = time.perf_counter() - t0
        done = int(model.num_timesteps)
    finally:
        vec.close()
    return {
        "n_envs": n_envs,
        "vec_env": vec_cls.__name__,
        "timesteps": done,
        "wall_s": wall,
        "steps_per_s": done / wall,
        "n_steps": rollout_steps // n_envs,
        "batch_size": batch_size,
        "n_epochs": 10,
        "torch_threads": torch.get_num_threads(),
    }
