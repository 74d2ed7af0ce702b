"""Fit a policy's fallback to the zero action (:mod:`dualarm_gym.agents.fallback`) and ship the
policy with it. The fallback probes with the zero action first, unless the probe costs the policy
more than :data:`PROBE_TOLERANCE` of its force RMSE on the validation episodes it is fitted on
(both fallbacks are fitted and scored there; the choice and both scores are kept in its bounds,
``"probe_choice"``)::

    python -m dualarm_gym.experiments.fallback agents/pretrained/heldout/table_JR_score \\
        --out agents/pretrained/heldout/table_JR_score_fallback
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.agents.agent_files import FALLBACK_FILE, META_FILE, MODEL_FILE, VECNORM_FILE
from dualarm_gym.agents.fallback import PROBE_SECONDS, FallbackAgent, fit, validation_kwargs
from dualarm_gym.agents.policies import load
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json

PROBE_TOLERANCE = 0.02


def validation_rmse(agent, env_id: str, env_kwargs: dict[str, Any], bounds: dict[str, Any]) -> float | None:
    """Mean force RMSE [N] of ``agent`` with the fallback ``bounds`` on the validation episodes
    they were fitted on, scored as the evaluation scores (``run_episode``, the contact force);
    None where one of them diverged."""
    import gymnasium as gym

    from dualarm_gym.evaluation.metrics import episode_metrics
    from dualarm_gym.evaluation.runner import run_episode

    env = gym.make(env_id, **validation_kwargs(env_kwargs))
    wrapped = FallbackAgent(agent, bounds)
    try:
        rmse = []
        for k in range(bounds["episodes"]):
            episode = run_episode(wrapped, env, bounds["validation_seed"] + k)
            rmse.append(episode_metrics(episode.log, episode.diverged)["force_rmse"])
    finally:
        env.close()
    return float(np.mean(rmse)) if np.all(np.isfinite(rmse)) else None


def fit_with_probe_choice(
    agent,
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    probe_seconds: float,
    tolerance: float = PROBE_TOLERANCE,
) -> dict[str, Any]:
    """The fallback's bounds with a probe of ``probe_seconds``, or without one where the probe's
    validation force RMSE exceeds the no-probe one's by more than ``tolerance`` (a fraction)."""
    bounds = fit(agent, env_id, env_kwargs, episodes, probe_seconds)
    if not bounds["probe_steps"]:
        return bounds
    without = fit(agent, env_id, env_kwargs, episodes, 0.0)
    rmse = {"with": validation_rmse(agent, env_id, env_kwargs, bounds)}
    rmse["without"] = validation_rmse(agent, env_id, env_kwargs, without)
    if rmse["with"] is None or rmse["without"] is None:  # diverged: kept only where it diverged without
        kept = rmse["without"] is None
    else:
        kept = bool(rmse["with"] <= (1.0 + tolerance) * rmse["without"])
    choice = {"probe_seconds": probe_seconds, "tolerance": tolerance, "validation_force_rmse": rmse,
              "kept": kept}  # fmt: skip
    return {**(bounds if kept else without), "probe_choice": choice}


def make(
    source: str | Path,
    out: str | Path,
    episodes: int = 8,
    probe_seconds: float = PROBE_SECONDS,
    probe_tolerance: float = PROBE_TOLERANCE,
) -> dict[str, Any]:
    """Copy the policy at ``source`` to ``out`` and fit its fallback there: its probe
    ``probe_seconds`` long (0: none), kept where it costs at most ``probe_tolerance`` of the
    validation force RMSE (:func:`fit_with_probe_choice`)."""
    source, out = Path(source), Path(out)
    if source.suffix == ".json":  # a linear gain schedule's file: its fallback inside a copy of it
        from dualarm_gym.agents.constant import load_constant

        agent, env_id, env_kwargs = load_constant(source)
        if isinstance(agent, FallbackAgent):
            raise DualArmError(f"{source} has a fallback already")
        if out.exists():
            raise DualArmError(f"--out {out} exists; give a new file")
        bounds = fit_with_probe_choice(agent, env_id, env_kwargs, episodes, probe_seconds, probe_tolerance)
        atomic_write_json(out, {**json.loads(source.read_text()), "fallback": bounds})
        return bounds
    agent = load(source)
    if isinstance(agent, FallbackAgent):
        raise DualArmError(f"{source} has a fallback already")
    if out.exists() and any(out.iterdir()) and not (out / FALLBACK_FILE).is_file():
        raise DualArmError(f"--out {out} holds files and no {FALLBACK_FILE}: give a new or empty folder")
    bounds = fit_with_probe_choice(
        agent, agent.env_id, agent.env_kwargs, episodes, probe_seconds, probe_tolerance
    )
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
    parser.add_argument(
        "--probe", type=float, default=PROBE_SECONDS, metavar="SECONDS",
        help=f"the zero action in the episode's first SECONDS, checked on its own ranges "
        f"(default {PROBE_SECONDS}; 0: none)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    bounds = make(args.source, args.out, args.episodes, args.probe)
    where = args.out if str(args.out).endswith(".json") else f"{args.out}/{FALLBACK_FILE}"
    choice = bounds.get("probe_choice")
    why = ""
    if choice is not None:
        rmse = choice["validation_force_rmse"]
        with_, without = ("diverged" if v is None else f"{v:.4f} N" for v in (rmse["with"], rmse["without"]))
        why = f" (validation force RMSE with the probe {with_}, without {without})"
    print(
        f"wrote {where}: a probe of {bounds['probe_steps']} steps{why}, "
        f"window std bound {bounds['max_force_error_std']:.3f} N"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
