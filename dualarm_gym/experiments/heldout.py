"""The held-out comparison: where the best fixed controller falls short, does learning do better?

Every controller runs the same held-out episodes of the randomised FRI robot (``robot="fri"``,
``conditions="all"``, ``split="heldout"``: the outer parts of every condition's range, which no
training saw; docs/conditions.md), on the table and the cabinet, with ``J_R`` and ``J'_R``:

* the fixed controllers: the analytic ``paper`` and ``tuned`` presets; the tuned preset on the
  tared F/T sensor (``robot="fri_tare"``); the classical adaptive force laws on it (the adaptive
  impedance of Jung, Hsia & Bonitz and the indirect law of Seraji & Colbaugh, docs/adaptive.md);
  the best constant residual (CMA-ES on the training conditions,
  :func:`dualarm_gym.experiments.baselines.search`) on the tuned preset and on each case's best
  analytic row (picked on the training conditions, ``scripts/heldout_best_analytic.sh``);
* the per-condition oracles: the best constant residual searched on each held-out episode itself
  (:func:`dualarm_gym.experiments.baselines.oracle`), the most any fixed gain can do there, on the
  same two bases;
* the learned policies, trained on the training conditions (``train/hyperparams/heldout.yml``):
  on the tuned preset the gains residual, the VICES-style impedance action and the delta-pose
  action (:data:`dualarm_gym.layout.ACTION_MODES`); on each case's best analytic row the gains
  residual rewarded on the F/T reading and on MuJoCo's contact force (``reward_force="contact"``,
  a privileged signal the policy does not observe), the latter also with a window of its last 8
  observations as input, or an LSTM (sb3-contrib's ``RecurrentPPO``; memory;
  ``scripts/heldout_best_learned.sh``); and the per-condition
  oracle distilled (:mod:`dualarm_gym.experiments.distill`): a model from the features of a
  0.32 s probe to one held action, fitted to oracles searched on training conditions
  (``scripts/heldout_distilled.sh``).

    python -m dualarm_gym.experiments.heldout   # = dualarm-eval --heldout; results/heldout/

The controllers come from :data:`HELDOUT_DIR` (``agents/pretrained/heldout``: the policies, with
their model cards, and ``baselines/``: the constant residuals and the oracles); ``--dir`` points
elsewhere. Episodes are files of the unified evaluation (:func:`dualarm_gym.evaluation.runner.run_all`:
resumable, fingerprinted), one per controller and seed, the seeds shared by every row.

Per task and Jacobian the report gives each row's metrics (mean and 95 % t-interval over seeds)
and, for each row, its force-RMSE reduction against the best fixed controller (the lowest mean
force RMSE of the fixed rows), with a paired bootstrap interval, its share of the room the
strongest oracle shows over that row (``oracle_room``), the change of
contact loss and of the x/z errors, and whether it meets the target (a reduction of at least
:data:`TARGET_REDUCTION` with no more contact loss and no larger x or z error); the oracle's
reduction says how much room any fixed gain had; for ``J'_R``, the share of the tuned
``J'_R``-to-``J_R`` gap that each row closes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym import controller
from dualarm_gym.conditions import CONDITION_PRESETS, CONDITIONS, Conditions
from dualarm_gym.console import int_at_least
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import SETTLE_SECONDS, gap_closed, metric_summary, reduction
from dualarm_gym.evaluation.report import change_text, ci_text, jacobian_name
from dualarm_gym.evaluation.runner import Contender, agent_settings, load_metrics, run_all
from dualarm_gym.evaluation.store import write_results
from dualarm_gym.experiments import cards
from dualarm_gym.experiments.heldout_rows import (  # noqa: F401  (re-exported: heldout.ROWS, ...)
    ANALYTIC,
    BASE_KEYS,
    FILE_SUFFIX,
    FOLDER_SUFFIX,
    LABELS,
    OWN_CARDS,
    ROWS,
)
from dualarm_gym.storage import json_text
from dualarm_gym.tasks import EXPERIMENTS, env_id_of

TASK_IDS = {name: env_id_of(name) for name in EXPERIMENTS}
JACOBIANS = controller.JACOBIANS
# the episodes every row runs (the learned rows' own env kwargs must agree, split aside; the
# reward's weights, which shape training but not an episode, may differ)
HELDOUT_ENV: dict[str, Any] = {
    "gains": "tuned",
    "control_hz": 125,
    "episode_seconds": 10,
    "robot": "fri",
    "conditions": "all",
    "split": "heldout",
}
# env kwargs that change the reward only, not what happens (the episodes run on the default objective)
NOT_EPISODE = ("reward_weights", "reward_force", "reward")
TARGET_REDUCTION = 0.25
SEEDS = tuple(range(1000, 1030))
INDIST_SEEDS = tuple(range(2000, 2030))  # the in-distribution split's (its oracle's) seeds
# Diagnostics: held-out episodes with some conditions at (about) zero (ranges of +-1e-9, so that the
# others draw what they draw in the held-out table); the oracle is searched on their own episodes.
_TINY = (-1e-9, 1e-9)
MADE_ON_DIAGNOSTIC = " (made on the diagnostic's conditions)"
DIAGNOSTICS: dict[str, dict[str, tuple[float, float]]] = {
    # no F/T offset: no F/T bias and no tool-mass error in the F/T compensation (the bias's random
    # walk, robot.ft_drift, and the filter stay): is the offset the floor of the force error?
    "no_ft_offset": {"ft_bias": _TINY, "tool_mass": _TINY},
}
BEST_ANALYTIC_REPORT = Path("results/heldout_analytic_train/report.json")


def best_analytic(task: str, jacobian: str, report: str | Path = BEST_ANALYTIC_REPORT) -> str:
    """The analytic row (:data:`ANALYTIC`) with the lowest mean force RMSE of ``task`` x
    ``jacobian`` in ``report``, the analytic rows run on the training conditions
    (``--split train``; ``scripts/heldout_best_analytic.sh``): the case's best analytic row,
    chosen without the held-out episodes."""
    try:
        case = json.loads(Path(report).read_text())["cases"][f"{task} {jacobian}"]
        means = {r: s["force_rmse"]["mean"] for r, s in case["summaries"].items() if r in ANALYTIC}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DualArmError(
            f"cannot read the case {task} {jacobian} of the analytic rows' report {str(report)!r}: {e!r}"
        ) from None
    if not means:
        raise DualArmError(f"{str(report)!r} holds no analytic row of {task} {jacobian}")
    return min(means, key=lambda r: means[r])


def _heldout_dir() -> Path:
    from dualarm_gym.agents.policies import PRETRAINED_DIR

    return PRETRAINED_DIR / "heldout"


def source(directory: Path, task: str, jacobian: str, row: str, diagnostic: str | None = None,
           split: str = "heldout") -> Path | None:  # fmt: skip
    """Where row ``row`` of ``task`` x ``jacobian`` comes from (``None``: an analytic row); the
    oracle of a diagnostic or of another split than ``"heldout"`` is its own file
    (``oracle_<task>_<jacobian>_<diagnostic or split>.json``): searched on its own episodes."""
    if row in ANALYTIC:
        return None
    kind = row.split("_")[0]
    if kind == "oracle" and (diagnostic is not None or split != "heldout"):
        tag = diagnostic if diagnostic is not None else split
        return directory / "baselines" / f"oracle_{task}_{jacobian}{FILE_SUFFIX.get(row, '')}_{tag}.json"
    if kind == "search":  # a linear gain schedule's file (dualarm_gym.experiments.policy_search)
        return directory / f"{task}_{jacobian}_{row}.json"
    if kind in ("constant", "oracle", "distilled"):
        return directory / "baselines" / f"{kind}_{task}_{jacobian}{FILE_SUFFIX.get(row, '')}.json"
    return directory / f"{task}_{jacobian}{FOLDER_SUFFIX[row]}"


def diagnostic_conditions(name: str) -> dict[str, tuple[float, float]]:
    """The ``conditions`` mapping of diagnostic ``name`` (:data:`DIAGNOSTICS`): the ``"all"``
    preset's ranges with the diagnostic's replaced."""
    if name not in DIAGNOSTICS:
        raise DualArmError(f"unknown diagnostic {name!r}; valid choices: {sorted(DIAGNOSTICS)}")
    preset = CONDITION_PRESETS["all"]
    ranges = {c.name: getattr(preset, c.name) for c in CONDITIONS if getattr(preset, c.name) is not None}
    return {**ranges, **DIAGNOSTICS[name]}


def _same_conditions(a: Any, b: Any) -> bool:
    return Conditions.parse(a) == Conditions.parse(b)


def contenders(
    directory: Path,
    tasks: Sequence[str] = tuple(TASK_IDS),
    env: dict[str, Any] | None = None,
    diagnostic: str | None = None,
    rows: Sequence[str] | None = None,
    jacobians: Sequence[str] = JACOBIANS,
) -> tuple[list, list[str]]:
    """The rows that exist in ``directory`` as evaluation contenders, and notes on those missing.

    A learned or constant row runs on its own env kwargs with ``split="heldout"``; those must be
    ``env``'s (default :data:`HELDOUT_ENV`; action mode and Jacobian aside), else the comparison
    would not be on identical episodes and this is an error. With a ``diagnostic``
    (:data:`DIAGNOSTICS`) every row runs on the diagnostic's conditions instead, and the oracle
    row is the one searched on them; a learned or constant row may be made on the held-out
    table's conditions (``"all"``) or on the diagnostic's own (its label then ends in
    :data:`MADE_ON_DIAGNOSTIC`). ``rows`` and ``jacobians`` keep only those (default: all).
    """
    env = HELDOUT_ENV if env is None else env
    override = None if diagnostic is None else diagnostic_conditions(diagnostic)
    out, missing = [], []
    for task in tasks:
        env_id = TASK_IDS[task]
        for jac in jacobians:
            for row, (label, _) in ROWS.items():
                if rows is not None and row not in rows:
                    continue
                path = source(directory, task, jac, row, diagnostic, env["split"])
                kwargs = {**env, "jacobian": jac, **ANALYTIC.get(row, {})}
                if path is not None:
                    if not path.exists():
                        missing.append(f"{task} {jac} {label}: {path} not found")
                        continue
                    found_id, found = agent_settings(path)
                    if ROWS[row][1] == "oracle" and found.get("split") != env["split"]:
                        missing.append(
                            f"{task} {jac} {label}: {path} was searched on split {found.get('split')}"
                        )
                        continue
                    made_on_diagnostic = override is not None and _same_conditions(
                        found.get("conditions"), override
                    )
                    if ROWS[row][1] == "oracle" and override is not None and not made_on_diagnostic:
                        missing.append(
                            f"{task} {jac} {label}: {path} was not searched on the conditions of "
                            f"diagnostic {diagnostic}"
                        )
                        continue
                    if made_on_diagnostic:  # checked; the rest as any row's
                        found["conditions"] = env["conditions"]
                        if ROWS[row][1] != "oracle":
                            label = f"{label}{MADE_ON_DIAGNOSTIC}"
                    found = {**found, "split": env["split"]}  # trained on "train", scored on env's
                    mode = found.pop("action_mode", "gains")
                    for key in NOT_EPISODE:
                        found.pop(key, None)
                    base = {key: found.get(key, env[key]) for key in BASE_KEYS}
                    if base in [
                        {**{k: env[k] for k in BASE_KEYS}, **a} for r, a in ANALYTIC.items() if r != "paper"
                    ]:
                        kwargs.update(base)  # made on the tared or adaptive controller: scored on it
                    if found_id != env_id or found != kwargs:
                        raise DualArmError(
                            f"{path} was made for {found_id} {found}, not for the episodes "
                            f"{env_id} {kwargs}; the rows would not be comparable"
                        )
                    if mode != "gains":
                        kwargs["action_mode"] = mode
                if override is not None:
                    kwargs["conditions"] = override
                name = f"heldout_{task}_{jac}_{row}"
                out.append(
                    Contender(name, label, row, env_id, kwargs, None if path is None else str(path.resolve()))
                )
    return out, missing


def _series(episodes: list[dict], name: str) -> list[float]:
    return [float(e[name]) for e in episodes]


SUMMARY_METRICS = ("force_rmse", "reading_rmse", "sensor_offset", "out_of_contact", "err_x", "err_z")


def _finished(*series: list[float]) -> list[list[float]]:
    """Paired series on the seeds where every one is finite: a diverged episode (no force RMSE) is
    left out of a paired comparison as it is left out of its row's means (the table counts it)."""
    keep = np.all(np.isfinite(np.asarray(series, dtype=float)), axis=0)
    return [np.asarray(s, dtype=float)[keep].tolist() for s in series]


def compare(rows: dict[str, list[dict]], tuned_jr: list[dict] | None, n_resamples: int) -> dict[str, Any]:
    """The comparisons of one task x Jacobian: rows by key -> per-seed metrics (the same seeds)."""
    fixed = [r for r in rows if ROWS[r][1] == "fixed"]
    means = {r: float(np.nanmean(_series(rows[r], "force_rmse"))) for r in rows}
    best = min(fixed, key=lambda r: means[r])
    base = rows[best]
    out: dict[str, Any] = {
        "summaries": {r: metric_summary(eps, SUMMARY_METRICS) for r, eps in rows.items()},
        "best_fixed": best,
        "against_best_fixed": {},
        "oracle_room": {},
    }
    oracles = [r for r in rows if ROWS[r][1] == "oracle"]
    if oracles:  # each row's share of the room the strongest oracle shows over the best fixed row
        oracle = min(oracles, key=lambda r: means[r])
        out["oracle"] = oracle
        for r, eps in rows.items():
            if r != best:
                series = [
                    _series(base, "force_rmse"),
                    _series(rows[oracle], "force_rmse"),
                    _series(eps, "force_rmse"),
                ]
                g = stats.bootstrap_ci(gap_closed, _finished(*series), n_resamples)
                out["oracle_room"][r] = {"estimate": g[0], "ci95": [g[1], g[2]]}
    for r, eps in rows.items():
        if r == best:
            continue
        red = stats.bootstrap_ci(
            reduction, _finished(_series(base, "force_rmse"), _series(eps, "force_rmse")), n_resamples
        )
        entry: dict[str, Any] = {"force_rmse_reduction": {"estimate": red[0], "ci95": [red[1], red[2]]}}
        worse = []
        for metric in ("out_of_contact", "err_x", "err_z"):
            mine, theirs = _finished(_series(eps, metric), _series(base, metric))
            mean, lo, hi = stats.mean_ci(np.subtract(mine, theirs).tolist())
            entry[f"{metric}_change"] = {"mean": mean, "ci95": [lo, hi]}
            if mean > (1e-4 if metric == "out_of_contact" else 0.0):
                worse.append(metric)
        entry["worse_on"] = worse
        if ROWS[r][1] == "learned":
            diverged = sum(e["diverged"] for e in eps)
            entry["target_met"] = bool(red[0] >= TARGET_REDUCTION and not worse and not diverged)
        out["against_best_fixed"][r] = entry
    if tuned_jr is not None and "tuned" in rows:  # J'_R: the share of the tuned J'_R-J_R gap closed
        prime, jr = _series(rows["tuned"], "force_rmse"), _series(tuned_jr, "force_rmse")
        out["tuned_gap_N"] = float(np.mean(prime) - np.mean(jr))
        out["gap_closed"] = {}
        for r, eps in rows.items():
            if r in ("paper", "tuned"):
                continue
            g = stats.bootstrap_ci(gap_closed, _finished(prime, jr, _series(eps, "force_rmse")), n_resamples)
            out["gap_closed"][r] = {"estimate": g[0], "ci95": [g[1], g[2]]}
    return out


def _budget(path: str | None) -> dict[str, Any]:
    """The env steps (and, for a policy, the wall time) that made a row."""
    if path is None:
        return {}
    p = Path(path)
    if p.suffix == ".json":
        doc = json.loads(p.read_text())
        if "steps_by_seed" in doc:
            return {"env_steps_per_condition": float(np.mean(list(doc["steps_by_seed"].values())))}
        if "search" in doc:  # a policy search's schedule: its generations and its choice
            rec = doc["search"]
            return {
                "env_steps": int(rec["env_steps"] + rec["validation_steps"]),
                "wall_seconds": rec["seconds"],
            }
        wall = {"wall_seconds": float(doc["wall_seconds"])} if "wall_seconds" in doc else {}
        return {"env_steps": int(doc["steps_used"]), **wall}
    if (p / "selection.json").is_file():  # chosen among training seeds: every seed's run counts
        runs = json.loads((p / "selection.json").read_text())["runs"]
        return {
            "env_steps": sum(r["env_steps"] for r in runs),
            "wall_seconds": sum(r["seconds"] for r in runs),
        }
    meta = json.loads((p / "agent.json").read_text())
    out: dict[str, Any] = {"env_steps": int(meta["num_timesteps"]) * int(meta.get("action_hold", 1))}
    config = p / "config.json"
    if "wall_seconds" in meta:  # an RMA student: its teacher's training and its own
        out["wall_seconds"] = float(meta["wall_seconds"])
    elif config.is_file():
        sessions = json.loads(config.read_text()).get("sessions", [])
        out["wall_seconds"] = float(sum(s.get("seconds", 0.0) for s in sessions))
    return out


def heldout(
    out_dir: str | Path = "results/heldout",
    directory: str | Path | None = None,
    seeds: Sequence[int] = SEEDS,
    tasks: Sequence[str] = tuple(TASK_IDS),
    workers: int | None = None,
    n_resamples: int = 10_000,
    progress: bool = True,
    env: dict[str, Any] | None = None,
    split: str = "heldout",
    diagnostic: str | None = None,
    rows: Sequence[str] | None = None,
    jacobians: Sequence[str] = JACOBIANS,
) -> dict[str, Any]:
    """Run (or resume) every row on ``seeds``; write ``report.json`` and ``table.md``; return the
    report. ``env``: the episodes' env kwargs (default :data:`HELDOUT_ENV`); ``split``: which
    conditions they draw (``"train"``: the training conditions, to tell a policy's extrapolation
    from what it learned; the oracle is then left out); ``diagnostic``: a name of
    :data:`DIAGNOSTICS`, the same episodes with some conditions held at zero; ``rows`` and
    ``jacobians``: only those (the best fixed row and the oracle then of the rows given, with at
    least one fixed row). ``out_dir`` is a
    results folder of kind ``"heldout"`` (:func:`dualarm_gym.evaluation.store.results_folder`: a folder
    of other files is refused)."""
    out_dir = Path(out_dir)
    directory = Path(directory) if directory is not None else _heldout_dir()
    for t in tasks:
        if t not in TASK_IDS:
            raise DualArmError(f"unknown task {t!r}; valid choices: {list(TASK_IDS)}")
    unknown = sorted(set(rows or ()) - set(ROWS)) + sorted(set(jacobians) - set(JACOBIANS))
    if unknown or (rows is not None and not any(ROWS[r][1] == "fixed" for r in rows)):
        raise DualArmError(
            f"rows {list(rows or [])}, Jacobians {list(jacobians)}: unknown {unknown}, or no fixed row to "
            f"compare with; valid rows: {list(ROWS)}, Jacobians: {list(JACOBIANS)}"
        )
    seeds = [int(s) for s in seeds]
    if len(seeds) < 2:
        raise DualArmError(f"give at least two seeds for intervals, got {seeds}")
    env = {**(HELDOUT_ENV if env is None else env), "split": split}
    runs, missing = contenders(directory, tasks, env, diagnostic, rows, jacobians)
    keys = run_all(out_dir, runs, seeds, workers, progress, kind="heldout")
    metrics = {
        c.name: [load_metrics(out_dir, c, s, SETTLE_SECONDS, keys[c.name]) for s in seeds] for c in runs
    }
    report: dict[str, Any] = {
        "seeds": seeds,
        "env": env,
        "diagnostic": diagnostic,
        "diagnostic_conditions": None if diagnostic is None else DIAGNOSTICS[diagnostic],
        "target": f"force RMSE >= {TARGET_REDUCTION:.0%} below the best fixed controller (paper, tuned, "
        "tared, adaptive, indirect, best constant residuals), with no more contact loss and no larger "
        "mean |e_x| or |e_z|",
        "missing": missing,
        "cases": {},
    }
    for task in tasks:
        for jac in jacobians:
            mine = [c for c in runs if c.env_id == TASK_IDS[task] and c.jacobian == jac]
            here = {c.kind: metrics[c.name] for c in mine}
            if not any(ROWS[r][1] == "fixed" for r in here):
                continue
            tuned_jr = None
            if jac == "JR_prime":
                tuned_jr = metrics.get(f"heldout_{task}_JR_tuned")
            case = compare(here, tuned_jr, n_resamples)
            case["budgets"] = {c.kind: _budget(c.agent_path) for c in mine}
            case["sources"] = {c.kind: c.agent_path for c in mine}
            case["per_seed"] = here
            case["made_on_diagnostic"] = sorted(c.kind for c in mine if c.label.endswith(MADE_ON_DIAGNOSTIC))
            report["cases"][f"{task} {jac}"] = case
    write_results(out_dir, "heldout", {"report.json": json_text(report), "table.md": format_report(report)})
    return report


def _budget_text(b: dict[str, Any]) -> str:
    if "env_steps_per_condition" in b:
        return f"{b['env_steps_per_condition'] / 1e3:.0f}k per condition"
    if "env_steps" not in b:
        return "-"
    text = f"{b['env_steps'] / 1e3:.0f}k"
    if "wall_seconds" in b:
        text += f" ({b['wall_seconds']:.0f} s)"
    return text


def _diverged(summary: dict[str, Any]) -> str:
    n = summary["diverged"]
    return f" ({n} diverged, left out of its means)" if n else ""


def _diagnostic_text(report: dict[str, Any]) -> str:
    held = ", ".join(sorted(report["diagnostic_conditions"]))
    made = sorted(
        {ROWS[r][0] for case in report["cases"].values() for r in case.get("made_on_diagnostic", [])}
    )
    return (
        f" Diagnostic {report['diagnostic']}: {held} held at zero (every other condition as in "
        "the held-out table, seed for seed). "
        + (
            f"Made on the diagnostic's own training conditions: {', '.join(made)}."
            if made
            else "Every policy and constant residual as made for the held-out table."
        )
    )


def format_report(report: dict[str, Any]) -> str:
    """The report as Markdown: one table of every row, then one of the comparisons."""
    n = len(report["seeds"])
    lines = [
        f"Randomised FRI robot, conditions of split {report['env']['split']}, {n} seeds "
        f"{report['seeds'][0]}-{report['seeds'][-1]}, {report['env']['episode_seconds']:g} s episodes; "
        "mean [95 % CI] over seeds; forces on MuJoCo's contact force."
        + (_diagnostic_text(report) if report.get("diagnostic") else ""),
        "",
        "| task | Jacobian | controller | force RMSE (N) | F/T reading RMSE (N) | F/T reading offset (N) | "
        "out of contact | \\|e_x\\| (mm) | \\|e_z\\| (mm) | env steps to make it |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, case in report["cases"].items():
        task, jac = key.split()
        for r, s in case["summaries"].items():
            budget = _budget_text(case["budgets"].get(r, {}))
            lines.append(
                f"| {task} | {jacobian_name(jac)} | {ROWS[r][0]}{_diverged(s)} | "
                f"{ci_text(s['force_rmse'])} | {ci_text(s['reading_rmse'])} | "
                f"{ci_text(s['sensor_offset'])} | {s['out_of_contact']['mean']:.1%} | "
                f"{ci_text(s['err_x'], 1e3, 1)} | {ci_text(s['err_z'], 1e3, 1)} | {budget} |"
            )
    lines += [
        "",
        "| task | Jacobian | best fixed | controller | force RMSE change vs best fixed [95 % CI] | "
        "Δ out of contact (pp) | Δ \\|e_x\\| / Δ \\|e_z\\| (mm) | target (≥ 25 % lower, no worse) | "
        "share of the oracle's room [95 % CI] | J'_R gap closed [95 % CI] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, case in report["cases"].items():
        task, jac = key.split()
        for r, c in case["against_best_fixed"].items():
            red = c["force_rmse_reduction"]
            change = {"estimate": -red["estimate"], "ci95": [-red["ci95"][1], -red["ci95"][0]]}
            gap = case.get("gap_closed", {}).get(r)
            room = case.get("oracle_room", {}).get(r)
            target = "-" if "target_met" not in c else ("**met**" if c["target_met"] else "not met")
            errors = f"{c['err_x_change']['mean'] * 1e3:+.1f} / {c['err_z_change']['mean'] * 1e3:+.1f}"
            lines.append(
                f"| {task} | {jacobian_name(jac)} | {ROWS[case['best_fixed']][0]} | {ROWS[r][0]} | "
                f"{change_text(change)} | "
                f"{c['out_of_contact_change']['mean'] * 100:+.1f} | {errors} | {target} | "
                f"{'-' if room is None else change_text(room)} | {'-' if gap is None else change_text(gap)} |"
            )
    if report["missing"]:
        lines += ["", "Not in this table (no file): " + "; ".join(report["missing"])]
    return "\n".join(lines) + "\n"


def build_parser(prog: str = "python -m dualarm_gym.experiments.heldout") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument(
        "--out", help="results folder, resumable (default results/heldout, or results/heldout_<diagnostic>)"
    )
    p.add_argument("--dir", help="where the policies and baselines are (default agents/pretrained/heldout)")
    p.add_argument(
        "--seeds", type=int_at_least(2), default=len(SEEDS), help="number of held-out seeds (default 30)"
    )
    p.add_argument("--seed-start", type=int_at_least(0), default=SEEDS[0], help="first seed (default 1000)")
    p.add_argument("--tasks", nargs="+", default=list(TASK_IDS), help="table cabinet")
    p.add_argument("--jacobians", nargs="+", default=list(JACOBIANS), help=" ".join(JACOBIANS))
    p.add_argument(
        "--rows", nargs="+", help="only these rows, with at least one fixed row (default: all; "
        "the best fixed row and the oracle are then of these)",
    )  # fmt: skip
    p.add_argument("--workers", type=int_at_least(1), help="worker processes (default: all cores)")
    p.add_argument(
        "--split",
        default="heldout",
        choices=["heldout", "indist", "train"],
        help="the conditions the episodes draw: heldout (the extrapolation split), indist (the "
        "in-distribution test split: the training ranges from a stream of their own) or train "
        "(the training conditions themselves); the oracle where one was searched on that split",
    )
    p.add_argument(
        "--diagnostic",
        choices=sorted(DIAGNOSTICS),
        help="the same episodes with some conditions held at zero (no_ft_offset: no F/T bias, no "
        "tool-mass error); its oracle is baselines/oracle_<task>_<jacobian>_<diagnostic>.json",
    )
    p.add_argument(
        "--best-analytic", nargs=2, metavar=("TASK", "JACOBIAN"),
        help=f"print the env kwargs of the case's best analytic row in {BEST_ANALYTIC_REPORT} "
        "(JSON) and stop",
    )  # fmt: skip
    p.add_argument("--video", action="store_true", help="also an MP4 of each policy's first seed")
    p.add_argument(
        "--cards", action="store_true", help="(re)write the model cards beside the policies from this report"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    out = args.out or ("results/heldout" + (f"_{args.diagnostic}" if args.diagnostic else ""))
    if args.best_analytic:
        try:
            best = best_analytic(*args.best_analytic)
        except DualArmError as e:
            parser.error(str(e))
        print(
            f"{' '.join(args.best_analytic)}: best analytic row on the training conditions: {LABELS[best]}",
            file=sys.stderr,
        )
        print(json.dumps(ANALYTIC[best]))
        return 0
    try:
        if args.cards and (args.diagnostic or args.split != "heldout"):
            raise DualArmError(
                "--cards writes the held-out table's numbers: give no --diagnostic or --split train"
            )
        report = heldout(
            out,
            args.dir,
            range(args.seed_start, args.seed_start + args.seeds),
            args.tasks,
            args.workers,
            split=args.split,
            diagnostic=args.diagnostic,
            rows=args.rows,
            jacobians=args.jacobians,
        )
        if args.cards:
            for card in write_model_cards(report):
                print(f"wrote {card}")
        if args.video:
            for video in record_videos(report):
                print(f"wrote {video}")
    except DualArmError as e:
        parser.error(str(e))
    print(format_report(report))
    print(f"wrote {Path(out) / 'table.md'} and report.json")
    return 0


# -- the learned rows' model cards and replays (dualarm_gym.experiments.cards) -----------------


def write_model_cards(report: dict[str, Any]) -> list[Path]:
    """The model card and per-seed metrics beside each learned row's policy (:func:`cards.write_cards`)."""
    return cards.write_cards(report, LABELS, {r for r, (_, k) in ROWS.items() if k == "learned"} - OWN_CARDS)


def record_videos(report: dict[str, Any]) -> list[Path]:
    """``replay.mp4`` beside each learned row's policy (:func:`cards.record_videos`)."""
    return cards.record_videos(report, {r for r, (_, k) in ROWS.items() if k == "learned"} - OWN_CARDS)


if __name__ == "__main__":
    sys.exit(main())
