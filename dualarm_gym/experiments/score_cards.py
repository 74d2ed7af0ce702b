"""The model cards of the rows trained on the score (residual PPO of ``score.yml`` and the policy
search), from both test splits' reports: what each is, how it was made (command, budget, wall
time, the choice among seeds or generations) and its numbers on the in-distribution and the
extrapolation split against its own zero action and the best fixed row, with paired intervals.

    python -m dualarm_gym.experiments.score_cards results/heldout/report.json \\
        results/heldout_indist/report.json

writes ``README.md`` and ``split_metrics.json`` beside each ``<case>_score`` folder and
``<case>_search.md`` / ``<case>_search.metrics.json`` beside each schedule file.
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path
from typing import Any

from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import reduction
from dualarm_gym.evaluation.report import change_text, ci_text, jacobian_name
from dualarm_gym.experiments.heldout import ANALYTIC, BASE_KEYS, LABELS
from dualarm_gym.storage import atomic_write_json, atomic_write_text

# the search's settings that its command names where they are not policy_search's defaults:
# (flag, the record's value, the keyword of policy_search.search that holds the default)
_SEARCH_FLAGS = (
    ("--popsize", lambda rec: rec["popsize"], "popsize"),
    ("--episodes", lambda rec: rec["episodes_per_generation"], "episodes_per_generation"),
    ("--sigma", lambda rec: rec["sigma0"], "sigma0"),
    ("--validation-episodes", lambda rec: rec["validation"]["episodes"], "validation_episodes"),
    ("--seed", lambda rec: rec["seed"], "seed"),
)


def search_flags(rec: dict[str, Any]) -> str:
    """The flags that make ``policy_search`` repeat the search of record ``rec`` beyond its budget,
    start, CVaR and hold: those of its settings that differ from the command's defaults."""
    from dualarm_gym.experiments import policy_search

    defaults = inspect.signature(policy_search.search).parameters
    out = ""
    for flag, value, keyword in _SEARCH_FLAGS:
        if value(rec) != defaults[keyword].default:
            out += f" {flag} {value(rec)}"
    return out


SCORE_ROWS = ("residual_score", "residual_score_fallback", "residual_hold", "residual_hold_fallback",
              "search", "search_fallback", "search_constant", "search_constant_fallback", "search_cvar",
              "search_cvar_fallback", "search_hold", "search_hold_fallback")  # fmt: skip
SPLIT_NAMES = {"indist": "in distribution (split indist)", "heldout": "extrapolation (split heldout)"}
_METRICS = ("force_rmse", "reading_rmse", "out_of_contact", "err_x", "err_z")


def base_row(env_kwargs: dict[str, Any], env: dict[str, Any]) -> str:
    """The analytic row a learned row's zero action is (its robot side and gains)."""
    mine = {k: env_kwargs.get(k, env[k]) for k in BASE_KEYS}
    for row, over in ANALYTIC.items():
        if {**{k: env[k] for k in BASE_KEYS}, **over} == mine:
            return row
    raise DualArmError(f"no analytic row has the robot side and gains {mine}")


def row_kwargs(row: str, path: str | Path) -> dict[str, Any]:
    """The env kwargs a score row was made with (a schedule's file, or a policy's ``config.json``)."""
    p = Path(path)
    return json.loads((p if row.startswith("search") else p / "config.json").read_text())["env_kwargs"]


def _series(case: dict[str, Any], row: str) -> list[float]:
    return [float(e["force_rmse"]) for e in case["per_seed"][row]]


def split_lines(row: str, case: dict[str, Any], env: dict[str, Any], kwargs: dict[str, Any], n: int) -> dict:
    """One split's numbers of ``row``: against its zero action and the best fixed row."""
    base = base_row(kwargs, env)
    s = case["summaries"][row]
    zero = stats.bootstrap_ci(reduction, [_series(case, base), _series(case, row)], n)
    out = {
        "force_rmse": s["force_rmse"],
        "zero_action": base,
        "vs_zero_action": {"estimate": zero[0], "ci95": [zero[1], zero[2]]},
        "best_fixed": case["best_fixed"],
        "vs_best_fixed": case["against_best_fixed"].get(row, {}).get("force_rmse_reduction"),
        "oracle_room": case["oracle_room"].get(row),
        "out_of_contact": s["out_of_contact"],
        "err_x": s["err_x"],
        "err_z": s["err_z"],
    }
    return out


def search_selection_lines(sel: dict[str, Any], searched: str) -> list[str]:
    """A search card's lines on the choice between its training seeds (``experiments.select``)."""
    runs, p = sel["runs"], sel.get("paired_validation")
    names = " ".join(Path(r["file"]).name for r in runs)
    flags = f" --paired-episodes {p['episodes']} --alpha {p['alpha']}" if p else ""
    why = (
        f"whose choice lost least to the zero action on {p['episodes']} fresh validation episodes "
        f"(seeds {p['seed']}-{p['seed'] + p['episodes'] - 1}): the highest mean of its worst "
        f"{p['alpha']:.0%} paired improvements over the zero action"
        if p
        else f"whose choice scored best on the {sel['validation']['episodes']} validation episodes"
    )
    own = f"; the first columns on the searches' own {sel['validation']['episodes']} validation episodes"
    own = own if p else ""
    head, rule = "| seed | zero action | its choice | chosen |", "|---|---|---|---|"
    if p:
        head += f" mean improvement | worst | worst {p['alpha']:.0%} |"
        rule += "---|---|---|"

    def row(r: dict[str, Any]) -> str:
        cells = f"| {r['seed']} | {r['zero_action']:.1f} | {r['best']:.1f} | {r['selected']} |"
        if p:
            q = r["paired"]
            cells += f" {q['mean']:+.1f} | {q['worst']:+.1f} | {q['cvar']:+.1f} |"
        return f"{cells} {'shipped' if r['seed'] == sel['selected_seed'] else ''} |"

    return [
        f"- seeds: the same command with `--seed S` for S in {[r['seed'] for r in runs]}, "
        f"{sum(r['env_steps'] for r in runs)} env steps and {sum(r['seconds'] for r in runs):.0f} s in all; "
        f"then `python -m dualarm_gym.experiments.select {names}{flags} --out {searched}` shipped seed "
        f"{sel['selected_seed']}, {why} (return: minus the summed squared contact-force errors [N²], "
        f"per episode{own}):",
        "",
        f"{head} |",
        f"{rule}---|",
        *[row(r) for r in runs],
    ]


def card_text(row: str, key: str, path: Path, splits: dict[str, dict], seeds: dict[str, list[int]]) -> str:
    """The card of ``row`` of case ``key`` (``"<task> <jacobian>"``), its file or folder ``path``."""
    task, jac = key.split()
    hold = 1  # control cycles a PPO row's decision is held (its config's action_hold)
    if row.startswith("search"):
        doc = json.loads(path.read_text())
        searched = path.name.replace("_fallback", "")  # the search's own file
        env_id, kwargs, rec = doc["env_id"], doc["env_kwargs"], doc["search"]
        start = f" --start baselines/constant_{task}_{jac}_best.json" if rec.get("start") else ""
        robust = f" --cvar {rec['cvar']}" if rec.get("cvar", 1.0) != 1.0 else ""
        robust += f" --hold {rec['hold']}" if rec.get("hold", 1) != 1 else ""
        robust += search_flags(rec)
        chosen = rec.get("selected") or (
            "the zero action" if rec["zero_action_won"] else f"generation {rec['selected_generation']}"
        )
        also = "the zero action and the start also candidates" if start else "the zero action also one"
        sel = doc.get("selection")
        made_out = Path(sel["selected_file"]).name if sel else searched
        made = [
            f"- made by: `python -m dualarm_gym.experiments.policy_search {env_id} --env-kwargs "
            f"'{json.dumps({k: kwargs[k] for k in ('jacobian', 'robot', 'gains')})}' --budget "
            f"{rec['budget_steps']}{start}{robust} --out {made_out}` (CMA-ES, popsize {rec['popsize']}, "
            f"{rec['episodes_per_generation']} paired training episodes each, sigma0 {rec['sigma0']})",
            f"- budget: {rec['env_steps']} env steps in {rec['seconds']:.0f} s "
            f"({rec['steps_per_second']:.0f} env steps/s), then {rec['validation_steps']} for the choice",
            f"- choice: {chosen} of {len(rec['history'])} generations ({also}) on "
            f"{rec['validation']['episodes']} validation episodes of the training conditions",
        ]
        if sel:
            made += search_selection_lines(sel, searched)
        what = "A linear gain schedule (`agents/schedule.py`) found by CMA-ES on the score itself"
        if "fallback" in doc:
            what += ", with its fallback to the analytic controller (`agents/fallback.py`)"
            made += [""] if sel else []  # after the seeds' table
            made.append(
                f"- then: `python -m dualarm_gym.experiments.fallback {searched} --out {path.name}` (the "
                f"bounds of {doc['fallback']['episodes']} validation rollouts of the schedule)"
            )
    else:
        config = json.loads((path / "config.json").read_text())
        sel = json.loads((path / "selection.json").read_text())
        env_id, kwargs = config["env_id"], config["env_kwargs"]
        runs = sel["runs"]
        seconds = [r["seconds"] for r in runs]
        base = {k: kwargs[k] for k in ("robot", "gains")}
        hyper = Path(config.get("hyperparams_file", "score.yml")).name
        made = [
            f"- command (per seed): `dualarm-train {env_id} --hyperparams train/hyperparams/{hyper} "
            f"--jacobian {jac} --env-kwargs '{json.dumps(base)}' --timesteps {config['total_timesteps']} "
            f"--seed S` for S in {[r['seed'] for r in runs]}, then `experiments.select`",
            f"- budget: {sum(r['env_steps'] for r in runs)} env steps ({len(runs)} seeds), "
            f"{sum(seconds):.0f} s of training on 2 CPU cores shared with other jobs",
            f"- choice: seed {sel['selected_seed']} at env step {sel['selected_step']} (step 0 is the zero "
            f"action); every seed's validation return (8 episodes of the training conditions):",
            "",
            "| seed | zero action | best | at env step |",
            "|---|---|---|---|",
            *[f"| {r['seed']} | {r['zero_action']:.1f} | {r['best']:.1f} | {r['best_step']} |" for r in runs],
        ]
        what = 'A residual PPO policy trained on the score (`reward="score"`, zero-initialised)'
        hold = int(config.get("ppo", {}).get("action_hold", 1))
        if hold > 1:
            what += f", each of its decisions held for {hold} control cycles (`action_hold`)"
        if (path / "fallback.json").is_file():
            fb = json.loads((path / "fallback.json").read_text())
            made += [
                "",
                f"- fallback (`agents/fallback.py`, `python -m dualarm_gym.experiments.fallback`): the "
                f"zero action for the rest of an episode once a task-space observation leaves the ranges "
                f"of {fb['episodes']} validation rollouts of this policy (widened by half their width) or "
                f"the force error's spread over {fb['window_steps']} steps passes "
                f"{fb['max_force_error_std']:.3f} N",
            ]
            what += ", with its fallback to the analytic controller"
    lines = [
        f"# {LABELS[row]} on {env_id}, {jacobian_name(jac)}",
        "",
        f"{what}, acting on the gains of the analytic `{kwargs['gains']}` controller on the "
        f"`{kwargs['robot']}` robot side, trained on the training conditions of the randomised FRI robot.",
        "",
        "## Usage",
        "",
        "```python",
        "from dualarm_gym import agents",
        f'agent = agents.load(agents.PRETRAINED_DIR / "heldout" / "{path.name}")'
        if not row.startswith("search")
        else f'agent, env_id, kw = agents.load_constant(agents.PRETRAINED_DIR / "heldout" / "{path.name}")',
        *(
            [
                f"# it holds each decision for {hold} control cycles in its state",
                "action, state = agent.predict(obs, episode_start=[True])  # then pass state back each step",
            ]
            if hold > 1
            else []
        ),
        "```",
        "",
        "## Training",
        "",
        *made,
        "",
        "## Evaluation",
        "",
        "Force RMSE on MuJoCo's contact force after the 1 s ramp, deterministic actions; reductions "
        "are paired over seeds (bootstrap 95 % interval; positive: lower force RMSE).",
        "",
        "| split | seeds | force RMSE [N] | vs its zero action | vs the best fixed row | share of the "
        "oracle's room | contact loss [%] | mean abs e_x / e_z [mm] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for split in ("indist", "heldout"):
        if split not in splits:
            continue
        v = splits[split]
        room = change_text(v["oracle_room"]) if v["oracle_room"] else "no oracle"
        best = change_text(v["vs_best_fixed"]) if v["vs_best_fixed"] else "it is the best fixed row"
        lines.append(
            f"| {SPLIT_NAMES[split]} | {seeds[split][0]}-{seeds[split][-1]} | {ci_text(v['force_rmse'])} | "
            f"{change_text(v['vs_zero_action'])} ({LABELS[v['zero_action']]}) | {best} "
            f"({LABELS[v['best_fixed']]}) | {room} | {ci_text(v['out_of_contact'], 100, 1)} | "
            f"{ci_text(v['err_x'], 1000, 2)} / {ci_text(v['err_z'], 1000, 2)} |"
        )
    return "\n".join([*lines, ""])


def write_cards(reports: dict[str, dict[str, Any]], n_resamples: int = 10_000) -> list[Path]:
    """The card and per-split metrics of every score row in ``reports`` (split -> report)."""
    found: dict[tuple[str, str], dict[str, Any]] = {}
    for split, report in reports.items():
        if report["env"]["split"] != split or report.get("diagnostic"):
            raise DualArmError(f"the {split!r} report is of split {report['env']['split']!r}")
        for key, case in report["cases"].items():
            for row in SCORE_ROWS:
                path = case["sources"].get(row)
                if path is None:
                    continue
                kwargs = row_kwargs(row, path)
                entry = found.setdefault((key, row), {"path": Path(path), "splits": {}, "seeds": {}})
                entry["splits"][split] = split_lines(row, case, report["env"], kwargs, n_resamples)
                entry["seeds"][split] = report["seeds"]
                per_seed = {str(e["seed"]): {m: e[m] for m in _METRICS} for e in case["per_seed"][row]}
                entry.setdefault("per_seed", {})[split] = per_seed
    written = []
    for (key, row), e in sorted(found.items()):
        path = e["path"]
        card = path.with_suffix(".md") if row.startswith("search") else path / "README.md"
        metrics = (
            path.with_name(f"{path.stem}.metrics.json")
            if row.startswith("search")
            else path / "split_metrics.json"
        )
        atomic_write_text(card, card_text(row, key, path, e["splits"], e["seeds"]))
        atomic_write_json(metrics, {"splits": e["splits"], "per_seed": e["per_seed"]})
        written.append(card)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("heldout_report", type=Path, help="results/heldout/report.json")
    parser.add_argument("indist_report", type=Path, help="results/heldout_indist/report.json")
    args = parser.parse_args(argv)
    reports = {
        "heldout": json.loads(args.heldout_report.read_text()),
        "indist": json.loads(args.indist_report.read_text()),
    }
    for path in write_cards(reports):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
