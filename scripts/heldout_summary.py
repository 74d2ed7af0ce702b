"""The two short tables of docs/heldout.md, from the reports of scripts/heldout_tables.sh: per
split and case, the best fixed row, the oracle's room over it, and each row trained on the score
against its own zero action and the best fixed row (paired 95 % intervals over the seeds).

    .venv/bin/python scripts/heldout_summary.py [results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import reduction
from dualarm_gym.evaluation.report import change_text, jacobian_name
from dualarm_gym.experiments.heldout import LABELS, ROWS
from dualarm_gym.experiments.score_cards import SCORE_ROWS, base_row

SPLITS = (("indist", "heldout_indist", "In distribution"), ("heldout", "heldout", "Extrapolation"))
SHORT = {
    "residual_score": "PPO on the score",
    "residual_score_fallback": "PPO on the score, fallback",
    "search": "policy search",
    "search_fallback": "policy search, fallback",
}


def _rmse(case, row):
    return [float(e["force_rmse"]) for e in case["per_seed"][row]]


def main(argv: list[str]) -> int:
    root = Path(argv[0]) if argv else Path("results")
    for split, folder, title in SPLITS:
        report = json.loads((root / folder / "report.json").read_text())
        seeds = report["seeds"]
        print(f"**{title}** (split `{split}`, seeds {seeds[0]}-{seeds[-1]}): force RMSE [N]; changes "
              "are paired changes of the force RMSE (negative: lower), 95 % intervals.\n")  # fmt: skip
        print("| case | best fixed | oracle (room) | row | force RMSE | vs its zero action | vs best fixed | "
              "share of the room |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|")
        for key, case in report["cases"].items():
            task, jac = key.split()
            best = case["best_fixed"]
            s = case["summaries"]
            oracle = case.get("oracle")
            room = "-"
            if oracle:
                o, b = s[oracle]["force_rmse"]["mean"], s[best]["force_rmse"]["mean"]
                room = f"{o:.2f} ({1 - o / b:.0%})"
            first = True
            for row in SCORE_ROWS:
                if row not in case["per_seed"]:
                    continue
                kwargs = (
                    json.loads(Path(case["sources"][row]).read_text())["env_kwargs"]
                    if row.startswith("search")
                    else json.loads((Path(case["sources"][row]) / "config.json").read_text())["env_kwargs"]
                )
                zero = base_row(kwargs, report["env"])
                z = stats.bootstrap_ci(reduction, [_rmse(case, zero), _rmse(case, row)], 10_000)
                vs_zero = change_text({"estimate": -z[0], "ci95": [-z[2], -z[1]]})
                red = case["against_best_fixed"].get(row, {}).get("force_rmse_reduction")
                vs_best = (
                    change_text({"estimate": -red["estimate"], "ci95": [-red["ci95"][1], -red["ci95"][0]]})
                    if red
                    else "-"
                )
                rooms = case.get("oracle_room", {})
                share = change_text(rooms[row]) if row in rooms else "-"
                fixed = f"{LABELS[best]}, {s[best]['force_rmse']['mean']:.2f}"
                lead = f"| {task} {jacobian_name(jac)} | {fixed} | {room} " if first else "| | | "
                first = False
                print(
                    f"{lead}| {SHORT[row]} | {s[row]['force_rmse']['mean']:.2f} | {vs_zero} | {vs_best} "
                    f"| {share} |"
                )
        print()
    assert set(SHORT) == set(SCORE_ROWS) and all(r in ROWS for r in SHORT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
