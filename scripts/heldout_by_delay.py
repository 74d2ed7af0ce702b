"""Where the held-out room lies: per case, the best fixed row's and the oracle's mean force RMSE
over the held-out seeds with a command delay of 0 cycles and of 3 (training saw 1 and 2), and
the seeds above 1 N with their delay, Cartesian damping and contact stiffness factor. Reads
results/heldout/report.json (dualarm-eval --heldout); docs/heldout.md quotes its output.

    .venv/bin/python scripts/heldout_by_delay.py [ROW ...]   (default: the best fixed row, oracle_best)
"""

import json
import sys

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.experiments.heldout import HELDOUT_ENV


def main(argv: list[str]) -> int:
    report = json.load(open("results/heldout/report.json"))
    env = gym.make("DualArmTable-v0", **HELDOUT_ENV)  # the conditions are drawn alike on every task
    conditions = {s: env.reset(seed=s)[1]["conditions"] for s in report["seeds"]}
    print("| case | row | delay 0: mean force RMSE (N) | delay 3 | seeds > 1 N (delay, damping, stiffness) |")
    print("|---|---|---|---|---|")
    for case, c in report["cases"].items():
        for row in argv or [c["best_fixed"], "oracle_best"]:
            if row not in c["per_seed"]:
                continue
            rmse = {e["seed"]: e["force_rmse"] for e in c["per_seed"][row]}
            by = {d: [rmse[s] for s in rmse if int(conditions[s]["delay_cycles"]) == d] for d in (0, 3)}
            bad = [
                f"{s} ({int(conditions[s]['delay_cycles'])}, {conditions[s]['cartesian_damping']:.2f}, "
                f"{conditions[s]['surface_stiffness']:.2f}): {rmse[s]:.2f}"
                for s in rmse
                if rmse[s] > 1.0
            ]
            print(
                f"| {case} | {row} | {np.mean(by[0]):.3f} | {np.mean(by[3]):.3f} | {'; '.join(bad) or '-'} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
