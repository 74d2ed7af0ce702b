"""Where the RMA route stops: per case, the best fixed row (the student's own analytic controller),
the teacher told the true conditions (its encoding z of them: an upper bound of what any student
of it can do) and its student (z estimated from 32 steps of history), on training conditions
(seeds 500-509) and on the held-out seeds split by the command delay (training saw 1 and 2); and
how well the student estimates z: the mean squared error of z_hat against the teacher's z
over each episode, on the held-out and on the training conditions (seeds 500-509), beside the
spread of z itself on the training conditions (its variance per entry: the error of a student that
always guessed the mean). docs/heldout.md quotes its output.

    .venv/bin/python scripts/rma_diagnostic.py [CASE ...]   (default: all four; held-out seeds
    1000-1029 as the table's, training seeds 500-509)
"""

import sys

import gymnasium as gym
import numpy as np
import torch

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import agents
from dualarm_gym.conditions import Conditions
from dualarm_gym.evaluation.metrics import episode_metrics
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.experiments.heldout import SEEDS

CASES = ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")


class Told:
    """The student with its estimate of z replaced by the teacher's z of the true conditions
    (set per episode by :meth:`tell`): the teacher itself, acting on what it was trained on.
    Records the student's own estimate beside it, to measure the estimate's error."""

    def __init__(self, student, use_true_z: bool):
        self.student, self.use_true_z = student, use_true_z
        self.features = None
        self.errors: list[float] = []
        self.z: list[np.ndarray] = []

    def tell(self, conditions: dict) -> None:
        self.features = Conditions.parse("all").features(conditions).astype(np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        s = self.student
        full = np.concatenate([obs, self.features])[None]
        normalized = s.normalize(full)
        state = s.push(state, normalized, episode_start)
        z, z_hat = s.true_z(normalized), s.estimate_z(state)
        self.errors.append(float(np.mean((z_hat - z) ** 2)))
        self.z.append(z[0])
        action = s.act(normalized, z if self.use_true_z else z_hat)
        state.last_action = action.copy()
        return action[0], state


def _scores(student, split: str, seeds, use_true_z: bool):
    env = gym.make(student.env_id, **{**student.env_kwargs, "split": split})
    agent = Told(student, use_true_z)
    rmse, errors, delays = [], [], []
    for seed in seeds:
        conditions = env.reset(seed=int(seed))[1]["conditions"]  # the episode's draw (reset is seeded)
        agent.tell(conditions)
        agent.errors = []
        ep = run_episode(agent, env, int(seed))
        rmse.append(episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"])
        errors.append(float(np.mean(agent.errors)))
        delays.append(int(conditions["delay_cycles"]))
    env.close()
    spread = float(np.mean(np.var(np.array(agent.z), axis=0)))  # of z over all steps, per entry
    return np.array(rmse), np.array(errors), np.array(delays), spread


def _fixed(student, split: str, seeds) -> np.ndarray:
    """The best analytic row (the zero action on the env the student was trained on)."""
    env = gym.make(student.env_id, **{**student.env_kwargs, "split": split})
    zero = agents.AnalyticAgent()
    out = []
    for seed in seeds:
        ep = run_episode(zero, env, int(seed))
        out.append(episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"])
    env.close()
    return np.array(out)


def main(argv: list[str]) -> int:
    torch.set_num_threads(1)  # per-step inference: more threads only contend (docs/training.md)
    seeds, train_seeds = list(SEEDS), range(500, 510)
    print(
        "| case | force RMSE (N), training conditions: best fixed / teacher, true z / student | "
        "held-out, delay 0: same three | held-out, delay 3: same three | "
        "z error of the student, training / held-out | z variance (training) |"
    )
    print("|---|---|---|---|---|---|")
    for case in argv or CASES:
        folder = agents.PRETRAINED_DIR / "heldout" / f"{case}_best_rma"
        if not folder.is_dir():
            print(f"| {case} | no student at {folder} | | | | |")
            continue
        student = agents.load(folder)
        fixed_train, fixed = _fixed(student, "train", train_seeds), _fixed(student, "heldout", seeds)
        told_train, _, _, _ = _scores(student, "train", train_seeds, True)
        own_train, z_err_train, _, spread = _scores(student, "train", train_seeds, False)
        told, _, delays, _ = _scores(student, "heldout", seeds, True)
        own, z_err, _, _ = _scores(student, "heldout", seeds, False)
        rows = [
            " / ".join(f"{np.nanmean(x):.3f}" for x in (fixed_train, told_train, own_train)),
            *(
                " / ".join(f"{np.nanmean(x[mask]):.3f}" for x in (fixed, told, own))
                for mask in (delays == 0, delays == 3)
            ),
        ]
        print(
            f"| {case} | {' | '.join(rows)} | {np.mean(z_err_train):.4f} / {np.mean(z_err):.4f} | "
            f"{spread:.4f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
