"""How the ``adaptive`` gain preset's adaptive impedance was chosen: a grid over its damping ``β``
and rate ``γ`` on the training conditions of the randomised, tared FRI robot (never the held-out
ones), scored by the mean force RMSE on MuJoCo's contact force over both tasks and Jacobians (a
setting with a diverged episode scores infinity).

    .venv/bin/python scripts/tune_adaptive.py            # prints the grid and the best setting
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from dualarm_gym.controller import GAIN_PRESETS, JACOBIANS
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.evaluation.metrics import SETTLE_SECONDS
from dualarm_gym.tasks import EXPERIMENTS

DAMPING = (15.0, 30.0, 60.0)
RATE = (0.05, 0.1, 0.2, 0.4)
SEEDS = range(6)
ENV = {"robot": "fri_tare", "conditions": "all", "split": "train", "episode_seconds": 10}


def force_rmse(gains, task: str, jacobian: str, seed: int) -> float:
    env = DualArmEnv(task=task, jacobian=jacobian, gains=gains, **ENV)
    env.reset(seed=seed)
    forces, times = [], []
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(env.max_steps):
        _, _, _, _, info = env.step(zero)
        if info.get("diverged"):
            return float("inf")
        forces.append(info["contact_normal_force"] - info["desired_force"])
        times.append(env.time)
    env.close()
    err = np.array(forces)[np.array(times) > SETTLE_SECONDS]
    return float(np.sqrt(np.mean(err**2)))


def main() -> None:
    base = GAIN_PRESETS["adaptive"]
    results = {}
    for damping, rate in itertools.product(DAMPING, RATE):
        gains = dataclasses.replace(
            base, adaptive=dataclasses.replace(base.adaptive, damping=damping, rate=rate)
        )
        scores = [force_rmse(gains, task, jac, s) for task in EXPERIMENTS for jac in JACOBIANS for s in SEEDS]
        diverged = int(np.sum(np.isinf(scores)))
        results[(damping, rate)] = float(np.mean(scores))  # inf where an episode diverged
        finite = np.mean([x for x in scores if np.isfinite(x)])
        print(
            f"damping {damping:5.1f} 1/s  rate {rate:4.2f} m/(N s^2): mean force RMSE {finite:.3f} N, "
            f"{diverged} of {len(scores)} episodes diverged",
            flush=True,
        )
    best = min(results, key=results.get)
    print(f"best: damping {best[0]} rate {best[1]} ({results[best]:.3f} N)")


if __name__ == "__main__":
    main()
