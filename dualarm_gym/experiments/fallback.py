"""Fit a policy's fallback to the zero action (:mod:`dualarm_gym.agents.fallback`) and ship the
policy with it::

    python -m dualarm_gym.experiments.fallback agents/pretrained/heldout/table_JR_score \\
        --out agents/pretrained/heldout/table_JR_score_fallback
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

from dualarm_gym.agents.agent_files import FALLBACK_FILE, META_FILE, MODEL_FILE, VECNORM_FILE
from dualarm_gym.agents.fallback import FallbackAgent, fit
from dualarm_gym.agents.policies import load
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json


def make(source: str | Path, out: str | Path, episodes: int = 8) -> dict[str, Any]:
    """Copy the policy at ``source`` to ``out`` and fit its fallback there."""
    source, out = Path(source), Path(out)
    if source.suffix == ".json":  # a linear gain schedule's file: its fallback inside a copy of it
        from dualarm_gym.agents.constant import load_constant

        agent, env_id, env_kwargs = load_constant(source)
        if isinstance(agent, FallbackAgent):
            raise DualArmError(f"{source} has a fallback already")
        if out.exists():
            raise DualArmError(f"--out {out} exists; give a new file")
        bounds = fit(agent, env_id, env_kwargs, episodes)
        atomic_write_json(out, {**json.loads(source.read_text()), "fallback": bounds})
        return bounds
    agent = load(source)
    if isinstance(agent, FallbackAgent):
        raise DualArmError(f"{source} has a fallback already")
    if out.exists() and any(out.iterdir()) and not (out / FALLBACK_FILE).is_file():
        raise DualArmError(f"--out {out} holds files and no {FALLBACK_FILE}: give a new or empty folder")
    bounds = fit(agent, agent.env_id, agent.env_kwargs, episodes)
    out.mkdir(parents=True, exist_ok=True)
    for name in (MODEL_FILE, VECNORM_FILE, META_FILE, "config.json", "selection.json"):
        if (source / name).is_file():
            shutil.copy2(source / name, out / name)
    atomic_write_json(out / FALLBACK_FILE, bounds)
    return bounds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.experiments.fallback", description=__doc__.splitlines()[0]
    )
    parser.add_argument("source", help="a policy folder")
    parser.add_argument("--out", required=True, help="the folder of the policy with its fallback")
    parser.add_argument("--episodes", type=int, default=8)
    args = parser.parse_args(argv)
    bounds = make(args.source, args.out, args.episodes)
    where = args.out if str(args.out).endswith(".json") else f"{args.out}/{FALLBACK_FILE}"
    print(f"wrote {where}: window std bound {bounds['max_force_error_std']:.3f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
