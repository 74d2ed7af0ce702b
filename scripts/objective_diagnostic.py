"""Does the return rank rollouts as the score does, and do training rollouts look like the scored
ones? The two checks to make before blaming a learner (docs/learning_diagnostics.md).

1. Ranking: on training conditions of each case's best analytic row, 14 perturbed zero actions
   (constant residuals and Gaussian noise of PPO's exploration sizes) are scored by the
   evaluation (force RMSE on MuJoCo's contact force after the 1 s ramp) and by the return of each
   objective (``reward="dense"`` with the earlier PPO runs' weights, force 50 / motion 1 /
   action 0.01 on the F/T reading; ``reward="score"`` on the contact force); Spearman's rank
   correlation of return and minus force RMSE, per case and seed.
2. Exploration: the zero mean with Gaussian noise of standard deviation sigma on every action
   entry, as PPO explores, against the deterministic zero action: the force RMSE of the rollouts
   the critic is fitted on.

    .venv/bin/python scripts/objective_diagnostic.py [--seeds 500 501] > results/objective_diagnostic.md
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401
from dualarm_gym.evaluation.metrics import episode_metrics
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.evaluation.stats import rank_correlation

ROOT = Path(__file__).resolve().parents[1]
CASES = (("table", "JR"), ("table", "JR_prime"), ("cabinet", "JR"), ("cabinet", "JR_prime"))
IDS = {"table": "DualArmTable-v0", "cabinet": "DualArmCabinet-v0"}
EPISODES = dict(control_hz=125, episode_seconds=10, conditions="all", split="train")
DENSE = dict(
    reward="dense", reward_force="reading", reward_weights={"force": 50.0, "motion": 1.0, "action": 0.01}
)
SCORE = dict(reward="score", reward_force="contact")


class Perturbed:
    def __init__(self, mean, sigma, seed):
        self.mean, self.sigma = np.asarray(mean, np.float32), sigma
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        noise = self.rng.normal(0.0, self.sigma, 6) if self.sigma else 0.0
        return (self.mean + noise).astype(np.float32), state


def base(task: str, jac: str) -> dict:
    k = json.loads((ROOT / "agents/pretrained/heldout" / f"{task}_{jac}_best/config.json").read_text())[
        "env_kwargs"
    ]
    return {"robot": k["robot"], "gains": k["gains"], "jacobian": jac}


def policies():
    rng = np.random.default_rng(0)
    out = [(np.zeros(6), s, k) for k, s in enumerate((0.0, 0.05, 0.15, 0.37))]
    return out + [(rng.uniform(-0.4, 0.4, 6), s, 10 + k) for k, s in enumerate([0.0] * 6 + [0.1] * 4)]


def score(task, jac, objective, seed, mean, sigma, noise_seed):
    env = gym.make(IDS[task], **EPISODES, **base(task, jac), **objective)
    ep = run_episode(Perturbed(mean, sigma, noise_seed), env, seed)
    env.close()
    return ep.episode_return, episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[500, 501])
    args = parser.parse_args(argv)
    print("| case | seed | Spearman, dense (force 50 / motion 1 / action 0.01, reading) | Spearman, score |")
    print("|---|---|---|---|")
    noise_rows = []
    for task, jac in CASES:
        for seed in args.seeds:
            rho = {}
            rmse_by_sigma = {}
            for name, objective in (("dense", DENSE), ("score", SCORE)):
                results = np.array([score(task, jac, objective, seed, *p) for p in policies()])
                rho[name] = rank_correlation(results[:, 0], -results[:, 1])
                if name == "score":
                    rmse_by_sigma = {p[1]: r[1] for p, r in zip(policies()[:4], results[:4], strict=True)}
            print(f"| {task} {jac} | {seed} | {rho['dense']:.3f} | {rho['score']:.3f} |")
            noise_rows.append((task, jac, seed, rmse_by_sigma))
            sys.stdout.flush()
    print()
    print(
        "| case | seed | force RMSE [N], zero action | sigma 0.05 | sigma 0.15 | sigma 0.37 (heldout.yml) |"
    )
    print("|---|---|---|---|---|---|")
    for task, jac, seed, r in noise_rows:
        print(f"| {task} {jac} | {seed} | {r[0.0]:.3f} | {r[0.05]:.3f} | {r[0.15]:.3f} | {r[0.37]:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
