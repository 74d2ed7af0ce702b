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

import numpy as np

from benchmarks.common import make_env


def _throughput(vec_env, n_envs: int, steps: int, warmup: int, repeats: int, reset) -> list[float]:
    action = np.zeros((n_envs, 6), dtype=np.float32)
    reset()
    for _ in range(warmup):
        vec_env.step(action)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            vec_env.step(action)
        rates.append(n_envs * steps / (time.perf_counter() - t0))
    return rates


def gym_async(n_envs: int, steps: int, warmup: int, repeats: int, control_hz: float = 125) -> dict:
    """``gymnasium.vector.AsyncVectorEnv`` env steps per second."""
    import gymnasium as gym

    vec = gym.vector.AsyncVectorEnv([functools.partial(make_env, control_hz)] * n_envs)
    try:
        rates = _throughput(vec, n_envs, steps, warmup, repeats, lambda: vec.reset(seed=0))
    finally:
        vec.close()
    return {"n_envs": n_envs, "steps_per_s": statistics.median(rates), "samples": rates}


def sb3_subproc(n_envs: int, steps: int, warmup: int, repeats: int, control_hz: float = 125) -> dict:
    """``stable_baselines3`` ``SubprocVecEnv`` env steps per second."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = SubprocVecEnv([functools.partial(make_env, control_hz)] * n_envs)
    try:
        vec.seed(0)
        rates = _throughput(vec, n_envs, steps, warmup, repeats, vec.reset)
    finally:
        vec.close()
    return {"n_envs": n_envs, "steps_per_s": statistics.median(rates), "samples": rates}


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
