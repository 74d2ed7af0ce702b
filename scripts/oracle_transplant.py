"""How condition-specific is the in-distribution oracle's action? Each seed's episode run with the
oracle action of every other seed.

The per-condition oracle (``baselines/oracle_<case>_best_indist.json``) holds one constant
residual per test episode, searched on that episode. A policy that must tell the condition from
what it senses takes the oracle's room only if a neighbouring condition's optimum is also good
here. This script runs, for each case, every seed ``i`` of the in-distribution split with the
oracle action of every seed ``j`` (``i == j``: the oracle itself), and sets each episode against
the case's best fixed row on seed ``i`` (read from a ``--report`` of
``python -m dualarm_gym.experiments.heldout --split indist``). It prints, per case, how often a
transplanted action beats the best fixed row, how often it is worse by half or more, and the
mean force RMSE of the transplants, with that of the transplant from the seed nearest in its
conditions (each condition divided by the width of its documented range).

    .venv/bin/python scripts/oracle_transplant.py --report results/heldout_indist/report.json \
        [--cases cabinet_JR ...] [--workers 2] [--out F.json]

docs/learning_diagnostics.md quotes its output.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.agents.constant import ConstantAgent
from dualarm_gym.conditions import CONDITION_PRESETS, CONDITIONS
from dualarm_gym.evaluation.metrics import episode_metrics
from dualarm_gym.evaluation.runner import run_episode

BASELINES = Path("agents/pretrained/heldout/baselines")
CASES = ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")


def _oracle(case: str) -> dict:
    return json.loads((BASELINES / f"oracle_{case}_best_indist.json").read_text())


def _row(job: tuple[str, int]) -> list[float]:
    """Seed ``i``'s episode with each seed's oracle action, in the file's seed order."""
    case, i = job
    oracle = _oracle(case)
    env = gym.make(oracle["env_id"], **oracle["env_kwargs"])
    out = []
    for j in sorted(oracle["actions_by_seed"], key=int):
        ep = run_episode(ConstantAgent(oracle["actions_by_seed"][j]), env, i)
        out.append(episode_metrics(ep.log, ep.diverged)["force_rmse"])
    env.close()
    return out


def _conditions(case: str, seeds: list[int]) -> np.ndarray:
    """Each seed's scalar conditions, scaled by the preset's documented range."""
    oracle = _oracle(case)
    env = gym.make(oracle["env_id"], **oracle["env_kwargs"])
    preset = CONDITION_PRESETS[oracle["env_kwargs"]["conditions"]]
    rows = []
    for s in seeds:
        drawn = env.reset(seed=s)[1]["conditions"]
        row = []
        for c in CONDITIONS:
            if c.name not in preset.enabled:
                continue
            lo, hi = getattr(preset, c.name)
            row.extend(np.ravel(np.asarray(drawn[c.name], dtype=float)) / max(abs(hi - lo), 1e-12))
        rows.append(row)
    env.close()
    return np.array(rows)


def case_matrix(case: str, workers: int) -> dict:
    seeds = sorted(int(s) for s in _oracle(case)["actions_by_seed"])
    with ProcessPoolExecutor(workers) as pool:
        matrix = list(pool.map(_row, [(case, i) for i in seeds]))
    return {"seeds": seeds, "rmse": matrix}


def summary(case: str, m: dict, best_fixed: dict[int, float]) -> str:
    seeds, r = m["seeds"], np.array(m["rmse"])  # r[i, j]: seed i's episode, seed j's action
    fixed = np.array([best_fixed[s] for s in seeds])
    off = ~np.eye(len(seeds), dtype=bool)
    ratio = r / fixed[:, None]
    cond = _conditions(case, seeds)
    dist = np.linalg.norm(cond[:, None] - cond[None], axis=-1) + np.where(off, 0.0, np.inf)
    nearest = r[np.arange(len(seeds)), dist.argmin(1)]
    return (
        f"| {case} | {fixed.mean():.3f} | {np.diag(r).mean():.3f} | {np.mean(ratio[off] < 1) * 100:.0f} % | "
        f"{np.mean(ratio[off] >= 1.5) * 100:.0f} % | {r[off].mean():.3f} (median {np.median(r[off]):.3f}) | "
        f"{nearest.mean():.3f} (median {np.median(nearest):.3f}) |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", required=True, help="report.json of the in-distribution split")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", help="write the matrices as JSON")
    args = parser.parse_args(argv)
    report = json.loads(Path(args.report).read_text())
    split = report.get("env", {}).get("split")
    if split != "indist":
        parser.error(f"--report is of split {split!r}; the oracle here is the indist split's")
    lines = []
    matrices = {}
    for case in args.cases:
        task, jac = case.split("_", 1)
        c = report["cases"][f"{task} {jac}"]
        best = {e["seed"]: e["force_rmse"] for e in c["per_seed"][c["best_fixed"]]}
        matrices[case] = m = case_matrix(case, args.workers)
        lines.append(summary(case, m, best))
        print(lines[-1], flush=True)
    print(
        "| case | best fixed (N) | oracle (N) | transplants below best fixed | transplants >= 1.5x "
        "best fixed | transplant (N) | from the nearest condition (N) |"
    )
    print("|---|---|---|---|---|---|---|")
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text(json.dumps(matrices) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
