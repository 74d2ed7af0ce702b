"""The strongest fixed controllers: the best constant residual, found by CMA-ES.

A *constant residual* is one action held for a whole episode: a fixed change of the analytic
controller's gains (``2 ** (residual_scale · a)`` per axis). It is the baseline a learned,
state-dependent gain schedule has to beat; searched separately for each held-out condition it is
the per-condition oracle (:func:`oracle`, ``--oracle``), the most any fixed gain can do there.

    python -m dualarm_gym.experiments.baselines DualArmTable-v0 --env-kwargs '{"robot": "fri"}' \\
        --seeds 0-9 --budget 2000000 --out results/constant_JR.json
    python -m dualarm_gym.experiments.baselines DualArmTable-v0 --env-kwargs '{..., "split": "heldout"}' \\
        --oracle --seeds 1000-1029 --budget 30000 --start results/constant_JR.json --out oracle.json

The search is CMA-ES (the ``cma`` package) over ``a ∈ [-1, 1]⁶`` on full episodes of the given
seeds; its objective is the mean episode return (the quantity PPO maximises) unless
``objective="force_rmse"``. It counts env steps against ``budget_steps``, so its budget can be
stated beside PPO's. Its state is written atomically after every generation: an interrupted search
resumes where it stopped. The result file (``constant_action``) is an agent for
``dualarm-eval --agent``.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_gym.agents.constant import ConstantAgent, load_constant
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation.metrics import episode_metrics
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.storage import atomic_write_bytes, atomic_write_json

OBJECTIVES = ("return", "force_rmse")


def episode_score(env, action: np.ndarray, seed: int) -> tuple[dict[str, float], int]:
    """One episode of the constant ``action``: its return and force RMSE on MuJoCo's contact
    force (after the 1 s force ramp), and the env steps it took."""
    return agent_score(ConstantAgent(action), env, seed)


def agent_score(agent, env, seed: int) -> tuple[dict[str, float], int]:
    """One episode of ``agent`` scored as :func:`episode_score` scores a constant action."""
    ep = run_episode(agent, env, seed)
    m = episode_metrics(ep.log, ep.diverged, ep.episode_return)
    return {"return": ep.episode_return, "force_rmse": m["force_rmse"], "diverged": ep.diverged}, ep.steps


def search(
    env_id: str,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    budget_steps: int,
    objective: str = "return",
    sigma0: float = 0.3,
    seed: int = 0,
    state_file: str | Path | None = None,
    progress: bool = True,
    x0: Sequence[float] | np.ndarray | None = None,
) -> dict[str, Any]:
    """CMA-ES for the best constant residual on ``seeds`` within ``budget_steps`` env steps.

    Returns the best action, its mean objective, the steps used and the history of generations;
    with ``state_file`` the search resumes from it and saves itself there after each generation.
    ``x0`` is the search's start (default: the zero action, the analytic controller).
    """
    import cma

    if objective not in OBJECTIVES:
        raise DualArmError(f"unknown objective {objective!r}; valid choices: {list(OBJECTIVES)}")
    if budget_steps < 1 or not seeds:
        raise DualArmError(f"need a positive budget and at least one seed, got {budget_steps}, {seeds}")
    env = gym.make(env_id, **env_kwargs)
    shape = env.action_space.shape
    assert shape is not None
    dim = shape[0]
    state_path = Path(state_file) if state_file is not None else None
    if state_path is not None and state_path.is_file():
        with state_path.open("rb") as f:
            saved = pickle.load(f)
        es, steps, history = saved["es"], saved["steps"], saved["history"]
    else:
        opts = {"bounds": [-1.0, 1.0], "seed": seed + 1, "verbose": -9}
        start = np.zeros(dim) if x0 is None else np.clip(np.asarray(x0, dtype=float), -1, 1)
        es, steps, history = cma.CMAEvolutionStrategy(start, sigma0, opts), 0, []
    sign = -1.0 if objective == "return" else 1.0  # CMA-ES minimises
    try:
        while steps < budget_steps and not es.stop():
            candidates = es.ask()
            costs = []
            for x in candidates:
                scores = []
                for s in seeds:
                    score, n = episode_score(env, np.asarray(x), int(s))
                    steps += n
                    scores.append(score[objective] if not score["diverged"] else math.inf)
                mean = float(np.mean(scores))
                costs.append(sign * mean if math.isfinite(mean) else 1e9)
            es.tell(candidates, costs)
            best = int(np.argmin(costs))
            history.append(
                {"steps": steps, "best": sign * costs[best], "action": list(map(float, candidates[best]))}
            )
            if progress:
                print(
                    f"  {steps} steps: best {objective} {sign * min(costs):.4f}", file=sys.stderr, flush=True
                )
            if state_path is not None:
                atomic_write_bytes(state_path, pickle.dumps({"es": es, "steps": steps, "history": history}))
    finally:
        env.close()
    x_best = np.clip(np.asarray(es.result.xbest if es.result.xbest is not None else np.zeros(dim)), -1, 1)
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "seeds": [int(s) for s in seeds],
        "objective": objective,
        "budget_steps": int(budget_steps),
        "steps_used": int(steps),
        "constant_action": list(map(float, x_best)),
        "best_objective": float(sign * es.result.fbest) if es.result.fbest is not None else float("nan"),
        "history": history,
    }


def oracle(
    env_id: str,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    budget_steps: int,
    start_actions: Sequence[Sequence[float] | np.ndarray] = (),
    out_file: str | Path | None = None,
    sigma0: float = 0.3,
    progress: bool = True,
) -> dict[str, Any]:
    """The per-condition oracle: for each seed (one condition), the constant residual with the
    lowest force RMSE on that very episode, within ``budget_steps`` env steps per seed.

    The zero action (the analytic preset) and ``start_actions`` (e.g. the best constant residual)
    are scored first and stay candidates, so the oracle is never worse than they are on its seed;
    CMA-ES starts from the best of them. With ``out_file`` the result is written after each seed
    and a rerun resumes with the seeds not yet done.
    """
    out_path = Path(out_file) if out_file is not None else None
    doc: dict[str, Any] = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "objective": "force_rmse",
        "budget_steps_per_seed": int(budget_steps),
        "start_actions": [list(map(float, a)) for a in start_actions],
        "actions_by_seed": {},
        "force_rmse_by_seed": {},
        "steps_by_seed": {},
    }
    if out_path is not None and out_path.is_file():
        saved = json.loads(out_path.read_text())
        if {k: saved.get(k) for k in ("env_id", "env_kwargs", "budget_steps_per_seed")} != {
            k: doc[k] for k in ("env_id", "env_kwargs", "budget_steps_per_seed")
        }:
            raise DualArmError(f"{out_path} holds an oracle of other settings; give another --out")
        doc = saved
    env = gym.make(env_id, **env_kwargs)
    shape = env.action_space.shape
    assert shape is not None
    try:
        for seed in seeds:
            key = str(int(seed))
            if key in doc["actions_by_seed"]:
                continue
            candidates = [np.zeros(shape[0]), *(np.asarray(a, dtype=float) for a in start_actions)]
            scored, steps = [], 0
            for a in candidates:
                score, n = episode_score(env, a, int(seed))
                steps += n
                rmse = score["force_rmse"]
                scored.append((rmse if math.isfinite(rmse) and not score["diverged"] else math.inf, a))
            best_rmse, best = min(scored, key=lambda t: t[0])
            if budget_steps > steps:
                found = search(
                    env_id, env_kwargs, [int(seed)], budget_steps - steps, "force_rmse", sigma0,
                    seed=int(seed), progress=False, x0=best,
                )  # fmt: skip
                steps += found["steps_used"]
                if found["best_objective"] < best_rmse:
                    best_rmse, best = found["best_objective"], np.asarray(found["constant_action"])
            doc["actions_by_seed"][key] = list(map(float, best))
            doc["force_rmse_by_seed"][key] = float(best_rmse)
            doc["steps_by_seed"][key] = int(steps)
            seed_done(doc, out_path, progress, f"seed {key}: force RMSE {best_rmse:.4f} after {steps} steps")
    finally:
        env.close()
    doc["steps_used"] = int(sum(doc["steps_by_seed"].values()))
    return doc


def seed_done(doc: dict[str, Any], out_path: Path | None, progress: bool, message: str) -> None:
    """One seed of a per-seed search is done: say so (``progress``) and write ``doc`` atomically,
    from which a rerun resumes."""
    if progress:
        print(f"  {message}", file=sys.stderr, flush=True)
    if out_path is not None:
        atomic_write_json(out_path, doc)


def _seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"1,4,7"`` as seeds."""
    if "-" in text:
        lo, hi = text.split("-", 1)
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",") if s]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.experiments.baselines", description=__doc__.splitlines()[0]
    )
    parser.add_argument("env_id")
    parser.add_argument("--env-kwargs", default="{}", help="JSON of the env's keyword arguments")
    parser.add_argument("--seeds", default="0-4", help="training seeds, '0-9' or '1,2,3'")
    parser.add_argument("--budget", type=int, default=200_000, help="env steps the search may use")
    parser.add_argument("--objective", default="return", choices=OBJECTIVES)
    parser.add_argument("--seed", type=int, default=0, help="the search's own seed")
    parser.add_argument("--out", type=Path, required=True, help="result JSON (its .state beside it resumes)")
    parser.add_argument(
        "--oracle",
        action="store_true",
        help="the per-condition oracle: a search per seed, --budget env steps each (resumable)",
    )
    parser.add_argument(
        "--start", type=Path, action="append", default=[],
        help="with --oracle: a constant-residual result whose action is also a candidate (repeatable)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.oracle:
        try:
            kwargs = json.loads(args.env_kwargs)
            starts = [load_constant(p)[0].action for p in args.start]
            doc = oracle(args.env_id, kwargs, _seeds(args.seeds), args.budget, starts, args.out)
        except (DualArmError, json.JSONDecodeError, OSError) as err:
            parser.error(str(err))
        atomic_write_json(args.out, doc)
        rmse = list(doc["force_rmse_by_seed"].values())
        print(f"oracle on {len(rmse)} seeds: mean force RMSE {np.mean(rmse):.4f} after "
              f"{doc['steps_used']} steps; wrote {args.out}")  # fmt: skip
        return 0
    try:
        kwargs = json.loads(args.env_kwargs)
        result = search(
            args.env_id,
            kwargs,
            _seeds(args.seeds),
            args.budget,
            args.objective,
            seed=args.seed,
            state_file=args.out.with_suffix(".state"),
        )
    except (DualArmError, json.JSONDecodeError) as err:
        parser.error(str(err))
    atomic_write_json(args.out, result)
    print(f"constant residual {np.round(result['constant_action'], 3).tolist()}: {args.objective} "
          f"{result['best_objective']:.4f} after {result['steps_used']} steps; wrote {args.out}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
