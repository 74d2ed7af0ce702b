"""Where in the scored window one episode's force error lies (docs/heldout_cabinet.md): the sum of
squared contact-force errors [N²] in each 0.5 s window after the 1 s ramp, for two rows of a
held-out table on one seed, from the episodes ``dualarm-eval --heldout`` recorded; then the
episode's conditions (as the env draws them for that split and seed).

    .venv/bin/python scripts/error_windows.py results/heldout_indist cabinet JR_prime \
        adaptive residual_score 2027
"""

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.evaluation.metrics import LOG_COLUMNS, SETTLE_SECONDS
from dualarm_gym.experiments.heldout import HELDOUT_ENV
from dualarm_gym.tasks import env_id_of

WINDOW_S = 0.5


def windows(path: Path) -> np.ndarray:
    log = np.load(path)["log"]
    t = log[:, LOG_COLUMNS.index("time")]
    error = log[:, LOG_COLUMNS.index("contact_normal_force")] - log[:, LOG_COLUMNS.index("desired_force")]
    scored = t > SETTLE_SECONDS  # the metrics' window
    k = ((t[scored] - SETTLE_SECONDS) // WINDOW_S).astype(int)
    return np.bincount(k, weights=error[scored] ** 2)


def main(argv: list[str]) -> int:
    if len(argv) != 6:
        raise SystemExit(__doc__)
    root, task, jac, row_a, row_b, seed = argv
    sums = {}
    for row in (row_a, row_b):
        path = Path(root) / "episodes" / f"heldout_{task}_{jac}_{row}_s{seed}.npz"
        if not path.is_file():
            raise SystemExit(f"no episode {path}: run the split's table first (scripts/heldout_tables.sh)")
        sums[row] = windows(path)
    print(f"{task} {jac}, seed {seed}: squared contact-force errors [N²] summed per {WINDOW_S} s "
          f"from {SETTLE_SECONDS} s")  # fmt: skip
    for row, s in sums.items():
        print(f"  {row:28s} total {s.sum():7.1f}: " + " ".join(f"{x:6.1f}" for x in s))
    split = json.loads((Path(root) / "report.json").read_text())["env"]["split"]  # the table's own
    env = gym.make(env_id_of(task), **{**HELDOUT_ENV, "jacobian": jac, "split": split})
    _, info = env.reset(seed=int(seed))
    drawn = {k: round(float(v), 4) for k, v in info["conditions"].items() if np.ndim(v) == 0}
    print(f"  conditions (split {split}): {drawn}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
