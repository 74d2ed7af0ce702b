"""Where the fallback's probe trips, and what it costs (docs/fallback_probe.md): one shipped row's
policy, its fallback fitted anew for each probe given (its length in seconds and the number of
validation episodes its ranges are taken over; 0:0 is no probe), run on a test split's 30 seeds
as the tables run it. Prints, per probe, the seeds that fell back in the probe (seed: step) and
after it, and the paired change of the mean force RMSE against the split's best fixed row, read
from its report (results/heldout{,_indist}/report.json, scripts/heldout_tables.sh).

    .venv/bin/python scripts/fallback_probe.py agents/pretrained/heldout/table_JR_score_hold "table JR" \\
        --split heldout --probe 0:0 0.3:8 0.5:256
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dualarm_gym.agents.fallback import FallbackAgent, fit
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import episode_metrics, reduction
from dualarm_gym.evaluation.runner import load_agent, make_env, run_episode
from dualarm_gym.experiments import heldout

REPORTS = {"heldout": "results/heldout/report.json", "indist": "results/heldout_indist/report.json"}


def table_rows(split: str) -> list:
    """The tables' rows on ``split`` (``heldout.contenders``: each row's env kwargs as they run it)."""
    rows, _ = heldout.contenders(
        Path("agents/pretrained/heldout"), env={**heldout.HELDOUT_ENV, "split": split}
    )
    return rows


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "policy", help="a shipped row's policy without its fallback (folder or schedule file)"
    )
    parser.add_argument("case", help='its case in the report, e.g. "table JR"')
    parser.add_argument("--split", choices=sorted(REPORTS), default="heldout")
    parser.add_argument("--probe", nargs="+", default=["0:0", "0.5:256"], metavar="SECONDS:EPISODES")
    args = parser.parse_args(argv)
    report = json.load(open(REPORTS[args.split]))
    case = report["cases"][args.case]
    fixed = {e["seed"]: e["force_rmse"] for e in case["per_seed"][case["best_fixed"]]}
    (row,) = [c for c in table_rows(args.split) if c.agent_path == str(Path(args.policy).resolve())]
    policy, env = load_agent(row.agent_path), make_env(row)
    seeds = report["seeds"]
    mean_fixed = np.mean([fixed[s] for s in seeds])
    print(f"{args.case}, split {args.split}, best fixed {case['best_fixed']}: {mean_fixed:.3f} N")
    print("| probe | fell back in the probe (seed: step) | after it | force RMSE [N] | vs best fixed |")
    print("|---|---|---|---|---|")
    for spec in args.probe:
        seconds, episodes = float(spec.split(":")[0]), int(spec.split(":")[1])
        bounds = fit(policy, row.env_id, row.env_kwargs, probe_seconds=seconds, probe_episodes=episodes)
        agent = FallbackAgent(policy, bounds)
        rmse, inside, after = [], [], []
        for seed in seeds:
            ep = run_episode(agent, env, seed)
            rmse.append(episode_metrics(ep.log, ep.diverged)["force_rmse"])
            if agent.fell_back is not None:
                (inside if agent.fell_back < bounds["probe_steps"] else after).append(
                    f"{seed}: {agent.fell_back}"
                )
        base = [fixed[s] for s in seeds]
        est, lo, hi = stats.bootstrap_ci(lambda a, b: -reduction(a, b), [base, rmse])
        change = f"{100 * est:+.1f} % [{100 * lo:+.1f}, {100 * hi:+.1f}]"
        print(
            f"| {seconds:g} s, {bounds['probe_episodes']} episodes | {', '.join(inside) or '-'} | "
            f"{', '.join(after) or '-'} | {np.mean(rmse):.3f} | {change} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
