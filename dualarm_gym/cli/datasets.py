"""``python -m dualarm_gym.cli.datasets``: record an agent's episodes as a Minari dataset
(:func:`dualarm_gym.datasets.export_minari`)."""

from __future__ import annotations

import argparse
import json

import gymnasium as gym

import dualarm_gym
from dualarm_gym import agents
from dualarm_gym.datasets import export_minari


def _seeds(text: str) -> list[int]:
    """``"0-9"``, ``"3"`` or ``"1,5,7"`` as seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds.extend(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds are like 0-9, 3 or 1,5,7; got {text!r}") from None
    return seeds


def _load_agent(spec: str, env_id: str):
    if spec == "analytic":
        env = gym.make(env_id)
        shape = env.action_space.shape
        assert shape is not None
        action_dim = int(shape[0])
        env.close()
        return agents.AnalyticAgent(action_dim)
    return agents.load(spec)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.cli.datasets",
        description="Record an agent's episodes as a Minari dataset (under $MINARI_DATASETS_PATH).",
    )
    parser.add_argument("dataset_id", help="Minari id, e.g. dualarm/table/analytic-v0")
    parser.add_argument("--env", default="DualArmTable-v0", choices=sorted(dualarm_gym.envs.ENV_IDS))
    parser.add_argument(
        "--agent",
        default="analytic",
        help="'analytic' (zero residual) or a saved agent (run folder, agent folder or model.zip)",
    )
    parser.add_argument("--seeds", type=_seeds, default=[0], help="episodes' seeds: 0-9, 3 or 1,5,7")
    parser.add_argument(
        "--env-kwargs", type=json.loads, default=None, help="JSON, e.g. '{\"episode_seconds\": 2}'"
    )
    parser.add_argument("--stochastic", action="store_true", help="sample the policy's actions")
    args = parser.parse_args(argv)
    agent = _load_agent(args.agent, args.env)
    env_kwargs = args.env_kwargs
    if env_kwargs is None:
        env_kwargs = dict(getattr(agent, "env_kwargs", {}))  # a trained agent's own settings
    dataset = export_minari(
        args.dataset_id,
        args.env,
        agent,
        args.seeds,
        env_kwargs,
        deterministic=not args.stochastic,
    )
    print(f"{dataset.spec.dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps")


if __name__ == "__main__":
    main()
