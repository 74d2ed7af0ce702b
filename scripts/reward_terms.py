"""The held-out diagnostic "the reward trades force for motion" (docs/heldout.md): the mean force
and motion terms of the learned rows' reward (weights force 50, motion 1, on the contact force)
over the best analytic row's own episodes on the training conditions, after the force ramp.

    .venv/bin/python scripts/reward_terms.py
"""

from __future__ import annotations

import numpy as np

from dualarm_gym.envs import DualArmEnv

# each case's best analytic row (scripts/heldout_best_analytic.sh picks it)
CASES = (("table", "JR", "tuned"), ("table", "JR_prime", "tuned"), ("cabinet", "JR", "tuned"),
         ("cabinet", "JR_prime", "adaptive"))  # fmt: skip
SEEDS = range(1000, 1010)
WEIGHTS = {"force": 50.0, "motion": 1.0, "action": 0.01}  # train/hyperparams/heldout.yml's


def main() -> None:
    for task, jacobian, gains in CASES:
        force, motion = [], []
        for seed in SEEDS:
            env = DualArmEnv(task=task, jacobian=jacobian, gains=gains, robot="fri_tare", conditions="all",
                             split="train", reward_force="contact", reward_weights=WEIGHTS)  # fmt: skip
            env.reset(seed=seed)
            zero = np.zeros(env.action_space.shape, np.float32)
            for _ in range(env.max_steps):
                _, _, _, _, info = env.step(zero)
                if env.time > 1.0:
                    force.append(info["reward_force"])
                    motion.append(info["reward_motion"])
            env.close()
        print(
            f"{task} {jacobian} ({gains}, tared): mean force term {np.mean(force):.4f}, motion term "
            f"{np.mean(motion):.4f}, ratio {np.mean(motion) / np.mean(force):.1f}"
        )


if __name__ == "__main__":
    main()
