"""How much of the in-distribution oracle's room is the episode's own sensor noise?

The per-condition oracle (``baselines/oracle_<case>_best_indist.json``) is a constant residual
searched on each test episode itself, and a test episode is deterministic: its F/T noise, the
bias's random walk and the command jitter are the same draws in every evaluation. A residual
searched on it can fit those draws as well as the condition. This script runs each case's zero
action (its best analytic row), its best constant residual and the oracle's action of each seed
on the seed's own episode and again on the same condition with the sensor's random parts drawn
anew (the env's generator replaced after the reset: the conditions, the start pose and the first
reading are the seed's, every later noise block is the new generator's). The room a policy could
take is what survives the redraw.

    .venv/bin/python scripts/oracle_noise_transfer.py [--draws 2] [--cases table_JR ...] [--out F.json]

docs/learning_diagnostics.md quotes its output.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.agents.constant import ConstantAgent
from dualarm_gym.evaluation.metrics import episode_metrics
from dualarm_gym.evaluation.runner import run_episode

BASELINES = Path("agents/pretrained/heldout/baselines")
CASES = ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")


class RedrawnNoise(gym.Wrapper):
    """The seed's episode with the sensor's random parts from ``np.random.default_rng([draw, seed])``
    after the reset (``draw`` 0: the episode unchanged)."""

    def __init__(self, env: gym.Env, draw: int):
        super().__init__(env)
        self.draw = draw

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self.draw:
            u = self.env.unwrapped
            rng = np.random.default_rng([self.draw, int(seed)])
            u.np_random = rng  # the later blocks
            u.robot.refill_noise(rng, u.native)  # the current block, from its start
        return obs, info


def force_rmse(env: gym.Env, action, seed: int) -> float:
    ep = run_episode(ConstantAgent(action), env, seed)
    return episode_metrics(ep.log, ep.diverged)["force_rmse"]


def case_table(case: str, draws: int) -> dict:
    oracle = json.loads((BASELINES / f"oracle_{case}_best_indist.json").read_text())
    constant = json.loads((BASELINES / f"constant_{case}_best.json").read_text())["constant_action"]
    seeds = sorted(int(s) for s in oracle["actions_by_seed"])
    zero = np.zeros(6)
    out: dict = {"seeds": seeds, "draws": {}}
    for draw in range(draws + 1):
        env = RedrawnNoise(gym.make(oracle["env_id"], **oracle["env_kwargs"]), draw)
        rows = {"zero": [], "constant": [], "oracle": []}
        for s in seeds:
            rows["zero"].append(force_rmse(env, zero, s))
            rows["constant"].append(force_rmse(env, constant, s))
            rows["oracle"].append(force_rmse(env, oracle["actions_by_seed"][str(s)], s))
        env.close()
        out["draws"][draw] = rows
        print(case, draw, {k: round(float(np.mean(v)), 4) for k, v in rows.items()}, flush=True)
    out["searched_on"] = [oracle["force_rmse_by_seed"][str(s)] for s in seeds]
    return out


def summary(case: str, t: dict) -> str:
    """One markdown row: mean force RMSE of each row on the seed's own noise and on the redraws, the
    room (1 - oracle / best fixed) on each, and the share of the room that survives."""
    d = t["draws"]

    def room(rows) -> float:
        fixed = min(np.mean(rows["zero"]), np.mean(rows["constant"]))
        return 1.0 - np.mean(rows["oracle"]) / fixed

    own_rows, new = d[0], [d[k] for k in d if k > 0]
    mean_new = {r: float(np.mean([np.mean(x[r]) for x in new])) for r in ("zero", "constant", "oracle")}
    own, redrawn = room(own_rows), float(np.mean([room(x) for x in new]))
    own_means = " / ".join(f"{np.mean(own_rows[r]):.3f}" for r in ("zero", "constant", "oracle"))
    new_means = " / ".join(f"{mean_new[r]:.3f}" for r in ("zero", "constant", "oracle"))
    return (
        f"| {case} | {own_means} | {new_means} | {100 * own:.1f} % | {100 * redrawn:.1f} % "
        f"| {100 * redrawn / own:.0f} % |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=2, help="noise redraws per seed")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument("--out", help="write every episode's force RMSE as JSON")
    args = parser.parse_args(argv)
    tables = {c: case_table(c, args.draws) for c in args.cases}
    for c, t in tables.items():
        err = np.max(np.abs(np.array(t["draws"][0]["oracle"]) - np.array(t["searched_on"])))
        print(f"{c}: the oracle on its own episodes, largest difference from its search's record {err:.2e} N")
    print("| case | own noise: zero / best constant / oracle (N) | redrawn noise | room, own | room, redrawn "
          "| room that survives |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for c, t in tables.items():
        print(summary(c, t))
    if args.out:
        Path(args.out).write_text(json.dumps(tables, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
