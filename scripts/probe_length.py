"""How late may the distilled oracle choose its gains? Each held-out oracle's own per-condition
actions (agents/pretrained/heldout/baselines/oracle_<case>_best.json), held only from step K on,
the zero action before (the probe-then-hold agent of dualarm_gym.agents.contextual with a
constant model): the mean force RMSE over the oracle's held-out seeds per K, beside the oracle's
own (held from the start) and the zero action's. docs/heldout.md quotes its output.

    .venv/bin/python scripts/probe_length.py [K ...]     (default 25 40 125 200)
"""

import json
import sys

import gymnasium as gym
import numpy as np

from dualarm_gym.agents import PRETRAINED_DIR
from dualarm_gym.agents.contextual import ContextualGainsAgent, LinearGainModel
from dualarm_gym.experiments.baselines import agent_score

CASES = ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")


def main(argv: list[str]) -> int:
    steps = [int(k) for k in argv] or [25, 40, 125, 200]
    print(
        "| case | oracle (from step 0) | " + " | ".join(f"from step {k}" for k in steps) + " | zero action |"
    )
    print("|---" * (len(steps) + 3) + "|")
    for case in CASES:
        doc = json.loads((PRETRAINED_DIR / "heldout" / "baselines" / f"oracle_{case}_best.json").read_text())
        env = gym.make(doc["env_id"], **doc["env_kwargs"])
        rmse: dict[object, list[float]] = {k: [] for k in [*steps, "zero"]}
        for seed, action in doc["actions_by_seed"].items():
            for k in rmse:
                a = np.zeros(len(action)) if k == "zero" else np.asarray(action)
                probe = 3 if k == "zero" else int(k)
                agent = ContextualGainsAgent(LinearGainModel.constant(a), max(probe, 3), 0)
                rmse[k].append(agent_score(agent, env, int(seed))[0]["force_rmse"])
        oracle = np.mean(list(doc["force_rmse_by_seed"].values()))
        cells = " | ".join(f"{np.mean(rmse[k]):.3f}" for k in [*steps, "zero"])
        print(f"| {case} | {oracle:.3f} | {cells} |", flush=True)
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
