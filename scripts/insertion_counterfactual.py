"""Which drawn condition makes a learned insertion row fail: the held-out episodes it fails, run
again with one condition set to its nominal value after the draw (every random draw unchanged, so
each episode is the same but for that condition).

    python scripts/insertion_counterfactual.py \
        agents/pretrained/insertion/JR_fri_tare_spiral_search_cvar.json \
        --seeds 4 5 6 7 14 16 21 27
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the ids)
from dualarm_gym import conditions
from dualarm_gym.agents import load_constant
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.experiments.insertion import agent_kwargs
from dualarm_gym.tasks import get_task

NOMINAL = {
    "as drawn": {},
    "no tilt": {"part_tilt": np.zeros(2)},
    "no offset": {"part_offset": np.zeros(2)},
    "the scene's clearance": {"clearance": get_task("insertion").clearance},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("schedule", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", required=True, help="held-out seeds")
    args = parser.parse_args()
    agent, _, _ = load_constant(args.schedule)
    kwargs = {**agent_kwargs(args.schedule), "conditions": "insertion", "split": "heldout"}
    apply_model, override = conditions.Randomizer.apply_model, {}

    def nominal(self, model, drawn):  # the draw made, then one value replaced
        drawn.update({k: v for k, v in override.items() if k in drawn})
        return apply_model(self, model, drawn)

    conditions.Randomizer.apply_model = nominal
    for name, values in NOMINAL.items():
        override.clear()
        override.update(values)
        won = []
        for seed in args.seeds:
            env = gym.make("DualArmInsertion-v0", **kwargs)
            won.append(run_episode(agent, env, seed).success)
            env.close()
        print(f"{name}: {sum(won)} of {len(won)} inserted ({dict(zip(args.seeds, won, strict=True))})")


if __name__ == "__main__":
    main()
