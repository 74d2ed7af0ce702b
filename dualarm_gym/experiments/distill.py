"""The per-condition oracle distilled: contextual policy search at the episode level.

The per-condition oracle (:func:`dualarm_gym.experiments.baselines.oracle`) holds, for each
condition, the one constant residual that suits it best; it knows the condition. This experiment
asks whether the first moments of an episode tell enough of the condition to choose such gains
without knowing it (:class:`dualarm_gym.agents.contextual.ContextualGainsAgent`: the zero action
for a 0.32 s probe, then one action held for the rest of the episode, chosen from the probe's
features):

1. :func:`search_targets`: on many training conditions (``split="train"``), the best held action
   after the probe, by CMA-ES on that very episode (the oracle's search, made on the agent's own
   structure: probe, then hold), with a small penalty on the action's size; and the probe's
   features.
2. :func:`fit`: ridge regression from the standardised features to those actions, its output kept
   within their range (:class:`~dualarm_gym.agents.contextual.LinearGainModel`).
3. :func:`cost_matrix` and :func:`fit_neighbours`: a shared set of candidate actions (the zero
   action, the targets' mean and half of it, the targets of evenly spaced seeds), each scored on
   every training condition; the model takes the candidate with the lowest mean cost over the
   nearest training conditions (:class:`~dualarm_gym.agents.contextual.NeighbourGainModel`).
4. :func:`distill`: the zero action, each ridge weight and each number of neighbours scored on
   other training conditions (validation seeds), never on the held-out ones; the best becomes the
   agent file.

    python -m dualarm_gym.experiments.distill DualArmTable-v0 --env-kwargs '{..., "split": "train"}' \\
        --seeds 0-79 --validation-seeds 500-529 --budget 30000 --out distilled.json

The targets and the costs are written after every seed (``<out>.targets.json``,
``<out>.costs.json``): an interrupted run resumes. The result file is an agent for
``dualarm-eval --agent`` and a row of the held-out table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_gym.agents.contextual import (
    DIVERGED_COST,
    FEATURES,
    ContextualGainsAgent,
    GainModel,
    LinearGainModel,
    NeighbourGainModel,
    probe_features,
)
from dualarm_gym.errors import DualArmError
from dualarm_gym.experiments.baselines import _seeds, agent_score, seed_done
from dualarm_gym.storage import atomic_write_json

# The probe is short: the gains matter from the first contact on. Holding the held-out oracle's own
# actions only from 1.6 s on keeps almost none of its gain on the table with J_R (its episodes
# that go wrong go wrong at the first contact); from 0.2 s on, nearly all (docs/heldout.md).
PROBE_SECONDS = 0.32  # the probe: the start of the approach, in free space on most conditions
WINDOW_SECONDS = 0.032  # the features' window starts here
PENALTY = 0.02  # N of force RMSE per unit of the action's mean square
RIDGE = (0.1, 1.0, 3.0, 10.0, 30.0, 100.0, 1e9)  # the ridge weights tried (1e9: the targets' mean)
NEIGHBOURS = (3, 5, 10, 20, 40, 80)  # the neighbour counts tried (all: the best shared candidate)
N_CANDIDATES = 16  # the neighbour model's shared candidate actions
_KEYS = ("env_id", "env_kwargs", "probe_steps", "window_start", "penalty", "budget_steps_per_seed")


def probe_steps_of(env_kwargs: dict[str, Any]) -> tuple[int, int]:
    """``(probe_steps, window_start)`` at the env's control rate."""
    hz = float(env_kwargs.get("control_hz", 125))
    return int(round(PROBE_SECONDS * hz)), int(round(WINDOW_SECONDS * hz))


def _action_dim(env) -> int:
    shape = env.action_space.shape
    assert shape is not None
    return int(shape[0])


def probe(env, seed: int, probe_steps: int, window_start: int) -> np.ndarray:
    """The features of the probe window of ``seed``'s episode (the zero action throughout)."""
    obs, _ = env.reset(seed=int(seed))
    window = []
    zero = np.zeros(_action_dim(env), dtype=np.float32)
    for k in range(probe_steps):
        if k >= window_start:
            window.append(obs)
        obs, *_ = env.step(zero)
    return probe_features(np.stack(window))


def search_targets(
    env_id: str,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    budget_steps: int,
    out_file: str | Path | None = None,
    penalty: float = PENALTY,
    sigma0: float = 0.3,
    progress: bool = True,
) -> dict[str, Any]:
    """For each training seed, the probe's features and the best held action after the probe.

    The cost of an action is the episode's force RMSE on the contact force plus ``penalty`` times
    its mean square; the zero action (the analytic controller) is scored first and stays a
    candidate. CMA-ES (``cma``) starts from it and runs until ``budget_steps`` env steps per seed.
    """
    import cma

    if env_kwargs.get("split") != "train":
        raise DualArmError(
            "the targets are searched on the training conditions (split 'train'), "
            f"got {env_kwargs.get('split')!r}"
        )
    probe_steps, window_start = probe_steps_of(env_kwargs)
    out_path = Path(out_file) if out_file is not None else None
    doc: dict[str, Any] = {
        "env_id": env_id, "env_kwargs": env_kwargs, "probe_steps": probe_steps, "window_start": window_start,
        "penalty": float(penalty), "budget_steps_per_seed": int(budget_steps),
        "features": list(FEATURES), "by_seed": {}, "seconds": 0.0,
    }  # fmt: skip
    if out_path is not None and out_path.is_file():
        saved = json.loads(out_path.read_text())
        if {k: saved.get(k) for k in _KEYS} != {k: doc[k] for k in _KEYS}:
            raise DualArmError(f"{out_path} holds targets of other settings; give another --out")
        doc = saved
    env = gym.make(env_id, **env_kwargs)
    dim = _action_dim(env)

    def cost(a: np.ndarray, seed: int) -> tuple[float, float, int]:
        agent = ContextualGainsAgent(LinearGainModel.constant(a), probe_steps, window_start)
        score, n = agent_score(agent, env, seed)
        rmse = (
            score["force_rmse"] if math.isfinite(score["force_rmse"]) and not score["diverged"] else math.inf
        )
        return rmse + penalty * float(np.mean(np.square(a))), rmse, n

    try:
        for seed in seeds:
            key = str(int(seed))
            if key in doc["by_seed"]:
                continue
            start = time.perf_counter()
            features = probe(env, int(seed), probe_steps, window_start)
            best_cost, best_rmse, steps = cost(np.zeros(dim), int(seed))
            best = np.zeros(dim)
            es = cma.CMAEvolutionStrategy(
                best, sigma0, {"bounds": [-1.0, 1.0], "seed": int(seed) + 1, "verbose": -9}
            )
            while steps < budget_steps and not es.stop():
                candidates = es.ask()
                costs = []
                for x in candidates:
                    c, rmse, n = cost(np.asarray(x), int(seed))
                    steps += n
                    costs.append(c if math.isfinite(c) else 1e9)
                    if c < best_cost:
                        best_cost, best_rmse, best = c, rmse, np.asarray(x, dtype=float)
                es.tell(candidates, costs)
            doc["by_seed"][key] = {
                "features": features.tolist(), "action": best.tolist(), "force_rmse": float(best_rmse),
                "steps": int(steps),
            }  # fmt: skip
            doc["seconds"] += time.perf_counter() - start
            seed_done(doc, out_path, progress, f"seed {key}: force RMSE {best_rmse:.4f} after {steps} steps")
    finally:
        env.close()
    return doc


def fit(targets: dict[str, Any], ridge: float) -> LinearGainModel:
    """Ridge regression of the targets' actions on their standardised features (the intercept is
    not penalised); the output is kept within the targets' range of each action entry."""
    rows = list(targets["by_seed"].values())
    if len(rows) < 2:
        raise DualArmError(f"need the targets of at least 2 seeds to fit, got {len(rows)}")
    f = np.array([r["features"] for r in rows], dtype=float)
    a = np.array([r["action"] for r in rows], dtype=float)
    mean, scale = f.mean(axis=0), f.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    z = (f - mean) / scale
    bias = a.mean(axis=0)
    weights = np.linalg.solve(z.T @ z + ridge * np.eye(z.shape[1]), z.T @ (a - bias))
    return LinearGainModel(
        tuple(targets["features"]), mean, scale, weights, bias, a.min(axis=0), a.max(axis=0)
    )


def candidate_actions(targets: dict[str, Any], n: int = N_CANDIDATES) -> np.ndarray:
    """The shared candidates of the neighbour model: the zero action (first), the targets' mean
    and half of it, then the targets of evenly spaced training seeds, ``n`` in all."""
    rows = [targets["by_seed"][k]["action"] for k in sorted(targets["by_seed"], key=int)]
    a = np.array(rows, dtype=float)
    if len(a) < 1 or n < 4:
        raise DualArmError(f"need targets and at least 4 candidates, got {len(a)} targets, n={n}")
    picks = np.unique(np.linspace(0, len(a) - 1, min(n - 3, len(a))).round().astype(int))
    return np.vstack([np.zeros(a.shape[1]), a.mean(axis=0), a.mean(axis=0) / 2, a[picks]])


def cost_matrix(
    env_id: str,
    env_kwargs: dict[str, Any],
    targets: dict[str, Any],
    candidates: np.ndarray,
    out_file: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Each candidate's force RMSE (probe, then hold) on each training seed of ``targets``; a
    diverged episode costs :data:`DIVERGED_COST`. Written after every seed; resumes."""
    out_path = Path(out_file) if out_file is not None else None
    doc: dict[str, Any] = {"candidates": candidates.tolist(), "by_seed": {}, "steps": 0, "seconds": 0.0}
    if out_path is not None and out_path.is_file():
        saved = json.loads(out_path.read_text())
        if not np.array_equal(np.asarray(saved.get("candidates"), dtype=float), candidates):
            raise DualArmError(f"{out_path} holds the costs of other candidates; delete it to start again")
        doc = saved
    env = gym.make(env_id, **env_kwargs)
    try:
        for key in sorted(targets["by_seed"], key=int):
            if key in doc["by_seed"]:
                continue
            start, row = time.perf_counter(), []
            for a in candidates:
                agent = ContextualGainsAgent(
                    LinearGainModel.constant(a), targets["probe_steps"], targets["window_start"]
                )
                score, n = agent_score(agent, env, int(key))
                doc["steps"] += n
                ok = math.isfinite(score["force_rmse"]) and not score["diverged"]
                row.append(float(score["force_rmse"]) if ok else DIVERGED_COST)
            doc["by_seed"][key] = row
            doc["seconds"] += time.perf_counter() - start
            message = f"costs of seed {key}: best candidate {int(np.argmin(row))}, {min(row):.4f} N"
            seed_done(doc, out_path, progress, message)
    finally:
        env.close()
    return doc


def fit_neighbours(targets: dict[str, Any], costs: dict[str, Any], neighbours: int) -> NeighbourGainModel:
    """The neighbour model of the targets' features and the candidates' costs."""
    keys = sorted(costs["by_seed"], key=int)
    f = np.array([targets["by_seed"][k]["features"] for k in keys], dtype=float)
    mean, scale = f.mean(axis=0), f.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    c = np.array([costs["by_seed"][k] for k in keys], dtype=float)
    return NeighbourGainModel(
        tuple(targets["features"]),
        mean,
        scale,
        f,
        c,
        np.asarray(costs["candidates"]),
        min(neighbours, len(keys)),
    )


def agent_doc(targets: dict[str, Any], model: GainModel, **extra: Any) -> dict[str, Any]:
    """The agent file of ``model``: a constant-residual-like JSON with a ``'contextual'`` object;
    ``steps_used`` counts the targets' steps and ``extra``'s ``costs_steps`` and ``validation_steps``."""
    steps = int(sum(r["steps"] for r in targets["by_seed"].values()))
    return {
        "env_id": targets["env_id"],
        "env_kwargs": targets["env_kwargs"],
        "contextual": {"model": model.to_json(), "probe_steps": targets["probe_steps"],
                       "window_start": targets["window_start"]},
        **extra,
        "steps_used": steps + int(extra.get("costs_steps", 0)) + int(extra.get("validation_steps", 0)),
    }  # fmt: skip


def distill(
    env_id: str,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    validation_seeds: Sequence[int],
    budget_steps: int,
    out_file: str | Path,
    ridges: Sequence[float] = RIDGE,
    neighbours: Sequence[int] = NEIGHBOURS,
    n_candidates: int = N_CANDIDATES,
    progress: bool = True,
) -> dict[str, Any]:
    """Targets and the candidates' costs on ``seeds``; the zero action, a ridge fit per weight
    and a neighbour model per number of neighbours; the one with the lowest mean force RMSE on
    ``validation_seeds`` (other training conditions) becomes the agent file (the zero action
    among them: where nothing beats the analytic controller there, the file says so)."""
    out_path = Path(out_file)
    targets = search_targets(
        env_id, env_kwargs, seeds, budget_steps, out_path.with_suffix(".targets.json"), progress=progress
    )
    costs = cost_matrix(env_id, env_kwargs, targets, candidate_actions(targets, n_candidates),
                        out_path.with_suffix(".costs.json"), progress)  # fmt: skip
    models: dict[str, GainModel] = {"zero": LinearGainModel.constant(np.zeros(len(costs["candidates"][0])))}
    models |= {f"ridge {r:g}": fit(targets, r) for r in ridges}
    models |= {f"neighbours {m}": fit_neighbours(targets, costs, m) for m in neighbours}
    env = gym.make(env_id, **env_kwargs)
    validation: dict[str, float] = {}
    probes: dict[int, np.ndarray] = {}
    seen: dict[tuple[int, bytes], float] = {}  # (seed, action) -> force RMSE: models often agree
    steps, start = 0, time.perf_counter()
    try:
        for name, model in models.items():
            agent = ContextualGainsAgent(model, targets["probe_steps"], targets["window_start"])
            rmse = []
            for s in validation_seeds:
                if s not in probes:  # one probe per seed: the models are asked about each seed
                    probes[s] = probe(env, int(s), targets["probe_steps"], targets["window_start"])
                every = dict(zip(FEATURES, probes[s], strict=True))
                action = model(np.array([every[f] for f in model.features]))
                key = (int(s), np.asarray(action, dtype=np.float32).tobytes())
                if key not in seen:
                    score, n = agent_score(agent, env, int(s))
                    steps += n
                    seen[key] = score["force_rmse"] if not score["diverged"] else math.inf
                rmse.append(seen[key])
            validation[name] = float(np.mean(rmse))
            if progress:
                print(f"  {name}: validation force RMSE {validation[name]:.4f}", file=sys.stderr, flush=True)
    finally:
        env.close()
    chosen = min(validation, key=lambda r: validation[r])
    doc = agent_doc(
        targets, models[chosen], selected=chosen,
        training_seeds=sorted(map(int, targets["by_seed"])),
        validation_seeds=[int(s) for s in validation_seeds], validation_force_rmse=validation,
        costs_steps=int(costs["steps"]), validation_steps=steps,
        wall_seconds=float(targets["seconds"] + costs["seconds"] + time.perf_counter() - start),
    )  # fmt: skip
    atomic_write_json(out_path, doc)
    return doc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.experiments.distill", description=__doc__.splitlines()[0]
    )
    parser.add_argument("env_id")
    parser.add_argument(
        "--env-kwargs", required=True, help="JSON of the env's keyword arguments (split 'train')"
    )
    parser.add_argument(
        "--seeds", default="0-79", help="the training seeds of the targets, '0-79' or '1,2,3'"
    )
    parser.add_argument("--validation-seeds", default="500-529", help="the seeds that pick the ridge weight")
    parser.add_argument("--budget", type=int, default=30_000, help="env steps of the search per seed")
    parser.add_argument(
        "--out", type=Path, required=True, help="the agent file (targets beside it: .targets.json)"
    )
    args = parser.parse_args(argv)
    try:
        kwargs = json.loads(args.env_kwargs)
        train, valid = _seeds(args.seeds), _seeds(args.validation_seeds)
        if set(train) & set(valid):
            raise DualArmError(
                "the validation seeds must differ from the training seeds; "
                f"both hold {sorted(set(train) & set(valid))}"
            )
        doc = distill(args.env_id, kwargs, train, valid, args.budget, args.out)
    except (DualArmError, json.JSONDecodeError, OSError) as err:
        parser.error(str(err))
    v, chosen = doc["validation_force_rmse"], doc["selected"]
    print(f"{chosen}: validation force RMSE {v[chosen]:.4f} (zero action {v['zero']:.4f}); wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
