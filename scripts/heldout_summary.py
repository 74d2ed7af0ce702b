"""The two short tables of docs/heldout.md, from the reports of scripts/heldout_tables.sh: per
split and case, the best fixed row, the oracle's room over it, and each row trained on the score
against its own zero action and the best fixed row (paired 95 % intervals over the seeds).

    .venv/bin/python scripts/heldout_summary.py [results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dualarm_gym.evaluation.report import change_text, jacobian_name
from dualarm_gym.experiments.heldout import LABELS, ROWS
from dualarm_gym.experiments.score_cards import SCORE_ROWS, row_kwargs, split_lines

SPLITS = (("indist", "heldout_indist", "In distribution"), ("heldout", "heldout", "Extrapolation"))
SHORT = {
    "residual_score": "PPO on the score",
    "residual_score_fallback": "PPO on the score, fallback",
    "residual_hold": "PPO held 5 cycles",
    "residual_hold_fallback": "PPO held 5 cycles, fallback",
    "search": "policy search",
    "search_fallback": "policy search, fallback",
    "search_constant": "search from the best constant, 32 episodes a candidate",
    "search_constant_fallback": "search from the best constant, fallback",
    "search_cvar": "search on the CVaR, 32 episodes a candidate",
    "search_cvar_fallback": "search on the CVaR, fallback",
    "search_hold": "search held 25 cycles",
    "search_hold_fallback": "search held 25 cycles, fallback",
}


def _change(red) -> str:
    """A paired reduction (positive: lower) as a change (negative: lower); "-" where there is none."""
    if not red:
        return "-"
    return change_text({"estimate": -red["estimate"], "ci95": [-red["ci95"][1], -red["ci95"][0]]})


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
                v = split_lines(row, case, report["env"], row_kwargs(row, case["sources"][row]), 10_000)
                vs_zero, vs_best = _change(v["vs_zero_action"]), _change(v["vs_best_fixed"])
                share = change_text(v["oracle_room"]) if v["oracle_room"] else "-"
                fixed = f"{LABELS[best]}, {s[best]['force_rmse']['mean']:.2f}"
                lead = f"| {task} {jacobian_name(jac)} | {fixed} | {room} " if first else "| | | "
                first = False
                print(
                    f"{lead}| {SHORT[row]} | {s[row]['force_rmse']['mean']:.2f} | {vs_zero} | {vs_best} "
                    f"| {share} |"
                )
        print()
    return 0


# a new score row needs its short name here
assert set(SHORT) == set(SCORE_ROWS) and all(r in ROWS for r in SHORT)

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
