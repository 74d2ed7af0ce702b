"""``dualarm-eval --insertion``: experiment III, the bimanual peg-in-hole (``DualArmInsertion-v0``).

The left arm holds a block with a blind hole and turns it while the right arm's peg presses along
the hole's axis (docs/insertion.md). Every row runs the same episodes (one per seed) under the
insertion's randomised conditions (the ``"insertion"`` preset: the held block's pose error and
tilt, which the controller is not told, friction, contact stiffness, the robot side's effects),
on two splits: ``"indist"`` (fresh draws of the training ranges) and ``"heldout"`` (their outer
parts, where the block is farthest off). The fixed rows: ``J_R`` and ``J'_R``, each alone (the
relative controller holding the relative pose, compliant across the axis) and with the spiral
search of industrial insertion (``trajectory="spiral"``), on the ideal robot, the FRI robot, and
the FRI robot with its F/T sensor tared before the first contact (``"fri_tare"``: the same
episodes, the tare is the controller's). Learned rows are saved policies given as
``(label, path, env kwargs)``.

Metrics per row (:data:`dualarm_gym.evaluation.metrics.INSERTION_METRICS`): the success rate
within the time limit with its 95 % Wilson interval, the time to insert over the episodes that
succeeded, and the peak pressing contact force, each mean with its 95 % t-interval; and, per
robot and search, the paired difference ``J_R - J'_R`` of the success rate (95 % bootstrap over
the seeds); per learned row, its paired differences from the best fixed row of the FRI robot
(tared or not; the highest success rate of the split, then the shortest time): success, the
ratio of the mean times over the seeds where both succeed, and the peak force.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.controller import JACOBIANS
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.report import jacobian_name
from dualarm_gym.evaluation.runner import Contender, agent_settings, load_metrics, run_all
from dualarm_gym.evaluation.store import write_results
from dualarm_gym.storage import json_text
from dualarm_gym.tasks import env_id_of

ENV_ID = env_id_of("insertion")
SPLITS = ("indist", "heldout")
ROBOTS = ("ideal", "fri", "fri_tare")
FRI_ROBOTS = ("fri", "fri_tare")  # the FRI robot's episodes, without and with the F/T tare
SEARCHES = ("none", "spiral")  # the relative controller alone, or with the spiral search
GAINS = "tuned"


def _row_kwargs(split: str, robot: str, search: str, jacobian: str, gains: Any, duration: float) -> dict:
    kwargs: dict[str, Any] = {
        "jacobian": jacobian,
        "gains": gains,
        "robot": robot,
        "conditions": "insertion",
        "split": split,
        "episode_seconds": duration,
    }
    if search != "none":
        kwargs["trajectory"] = search
    return kwargs


def contenders(
    splits: Sequence[str] = SPLITS,
    gains: Any = GAINS,
    duration: float = 10.0,
    agents: Sequence[tuple[str, str, dict]] = (),
) -> list[tuple[dict[str, str], Contender]]:
    """``(row key, contender)`` of every row: the fixed rows of each split, robot, search and
    Jacobian, then each learned row ``(label, path, env kwargs)`` on each split (its kwargs with
    the split's conditions)."""
    out = []
    for split in splits:
        for robot in ROBOTS:
            for search in SEARCHES:
                for jac in JACOBIANS:
                    key = {"split": split, "robot": robot, "search": search, "jacobian": jac, "row": "fixed"}
                    name = f"ins_{split}_{robot}_{search}_{jac}"
                    label = f"{jacobian_name(jac)}" + (" + spiral search" if search != "none" else "")
                    kwargs = _row_kwargs(split, robot, search, jac, gains, duration)
                    out.append((key, Contender(name, label, "analytic", ENV_ID, kwargs)))
        for i, (label, path, env_kwargs) in enumerate(agents):
            kwargs = {**env_kwargs, "conditions": "insertion", "split": split, "episode_seconds": duration}
            key = {
                "split": split,
                "robot": str(kwargs.get("robot", "ideal")),
                "search": str(kwargs.get("trajectory", "none")),
                "jacobian": str(kwargs.get("jacobian", "JR")),
                "row": label,
            }
            out.append((key, Contender(f"ins_{split}_agent{i}", label, "residual", ENV_ID, kwargs, path)))
    return out


def agent_kwargs(path: str | Path) -> dict[str, Any]:
    """The env kwargs a saved policy was trained with (a learned row runs them, with each split's
    conditions); a policy of another env is an error that names it."""
    env_id, kwargs = agent_settings(path)
    if env_id != ENV_ID:
        raise DualArmError(f"{path} is a policy of {env_id}; the insertion study scores {ENV_ID} policies")
    return {k: v for k, v in kwargs.items() if k not in ("conditions", "split", "episode_seconds")}


def row_summary(episodes: Sequence[dict]) -> dict[str, Any]:
    """A row's metrics over its episodes (each :func:`~dualarm_gym.evaluation.runner.load_metrics`)."""
    finished = [e for e in episodes if math.isfinite(e["success"])]
    k = int(sum(e["success"] for e in finished))
    return {
        "episodes": len(episodes),
        "diverged": len(episodes) - len(finished),
        "success": list(stats.wilson_ci(k, len(episodes))),  # a diverged episode is a failure
        "insert_time": list(stats.mean_ci([e["insert_time"] for e in finished if e["success"]])),
        "peak_force": list(stats.mean_ci([e["peak_force"] for e in finished])),
    }


def paired_success(a: Sequence[dict], b: Sequence[dict]) -> list[float]:
    """``[difference, lo, hi]``: the paired success-rate difference ``a - b`` (seed by seed; a
    diverged episode counts as a failure) with its 95 % bootstrap interval."""
    xa = [1.0 if e["success"] == 1.0 else 0.0 for e in a]
    xb = [1.0 if e["success"] == 1.0 else 0.0 for e in b]
    return list(stats.bootstrap_ci(lambda x, y: float(np.mean(x - y)), [xa, xb]))


def best_fixed(rows: Sequence[dict], split: str) -> dict:
    """The fixed row of ``split`` on the FRI robot with the highest success rate (then the
    shortest mean time to insert): what a learned row on that robot is compared with."""
    fixed = [r for r in rows if r["split"] == split and r["row"] == "fixed" and r["robot"] in FRI_ROBOTS]
    return max(fixed, key=lambda r: (r["success"][0], -np.nan_to_num(r["insert_time"][0], nan=np.inf)))


def paired_with(a: Sequence[dict], b: Sequence[dict]) -> dict[str, Any]:
    """Row ``a`` against row ``b`` on the same seeds (95 % bootstrap intervals): the success
    difference, the ratio of mean times to insert where both succeed, the peak force difference."""
    both = [(x["insert_time"], y["insert_time"]) for x, y in zip(a, b, strict=True)
            if x["success"] == 1.0 and y["success"] == 1.0]  # fmt: skip
    ratio = [math.nan] * 3
    if len(both) >= 2:
        ta, tb = (list(t) for t in zip(*both, strict=True))
        ratio = list(stats.bootstrap_ci(lambda x, y: float(np.mean(x) / np.mean(y)), [ta, tb]))
    peaks = [[e["peak_force"] for e in r] for r in (a, b)]
    return {
        "success": paired_success(a, b),
        "time_ratio": ratio,
        "both_succeeded": len(both),
        "peak_force": list(stats.bootstrap_ci(lambda x, y: float(np.mean(x - y)), peaks)),
    }


def run(
    out_dir: Path,
    seeds: Sequence[int] = tuple(range(30)),
    gains: Any = GAINS,
    duration: float = 10.0,
    workers: int | None = None,
    progress: bool = True,
    agents: Sequence[tuple[str, str, dict]] = (),
    splits: Sequence[str] = SPLITS,
) -> dict[str, Any]:
    """Run (or resume) the insertion study into ``out_dir`` (a results folder of kind
    ``"insertion"``) and write ``insertion.json`` and ``insertion.md``; returns the report."""
    unknown = sorted(set(splits) - set(SPLITS))
    if unknown:
        raise DualArmError(f"unknown insertion splits {unknown}; valid: {list(SPLITS)}")
    out_dir = Path(out_dir)
    cases = contenders(splits, gains, duration, agents)
    run_all(out_dir, [c for _, c in cases], seeds, workers, progress, kind="insertion")
    per = {c.name: [load_metrics(out_dir, c, s) for s in seeds] for _, c in cases}
    rows = [{**key, "label": c.label, "name": c.name, **row_summary(per[c.name])} for key, c in cases]
    paired = []
    for split in splits:
        for robot in ROBOTS:
            for search in SEARCHES:
                a, b = (per[f"ins_{split}_{robot}_{search}_{jac}"] for jac in JACOBIANS)
                paired.append(
                    {
                        "split": split,
                        "robot": robot,
                        "search": search,
                        "success_JR_minus_JR_prime": paired_success(a, b),
                    }
                )
    learned = []
    for row in rows:
        if row["row"] != "fixed":
            best = best_fixed(rows, row["split"])
            entry = {"split": row["split"], "label": row["label"], "best_fixed": best["name"]}
            learned.append({**entry, **paired_with(per[row["name"]], per[best["name"]])})
    report = {
        "settings": {"env_id": ENV_ID, "gains": gains, "seeds": list(seeds), "duration": duration},
        "rows": rows,
        "paired": paired,
        "learned": learned,
    }
    text = format_table(report)
    write_results(out_dir, "insertion", {"insertion.json": json_text(report), "insertion.md": text})
    if progress:
        print(text)
    return report


def _ci(stat: Sequence[float], scale: float = 1.0, digits: int = 1) -> str:
    mean, lo, hi = (scale * v for v in stat)
    if not math.isfinite(mean):
        return "-"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_table(report: dict[str, Any]) -> str:
    """One Markdown table per split: every row's success rate, time to insert and peak force,
    then the paired ``J_R - J'_R`` success differences."""
    s = report["settings"]
    lines = []
    for split in dict.fromkeys(r["split"] for r in report["rows"]):
        lines += [
            f"### split `{split}`",
            "",
            "| robot | row | success (%) [95 % Wilson] | time to insert (s) | peak force (N) | diverged |",
            "|---|---|---|---|---|---|",
        ]
        for r in report["rows"]:
            if r["split"] == split:
                lines.append(
                    f"| {r['robot']} | {r['label']} | {_ci(r['success'], 100.0, 0)} | "
                    f"{_ci(r['insert_time'], 1.0, 2)} | {_ci(r['peak_force'])} | {r['diverged']} |"
                )
        lines += ["", "| robot | search | success J_R - J'_R (points) [95 % bootstrap] |", "|---|---|---|"]
        for p in report["paired"]:
            if p["split"] == split:
                lines.append(
                    f"| {p['robot']} | {p['search']} | {_ci(p['success_JR_minus_JR_prime'], 100.0, 0)} |"
                )
        mine = [p for p in report.get("learned", ()) if p["split"] == split]
        if mine:
            names = {r["name"]: f"{r['robot']}, {r['label']}" for r in report["rows"]}
            lines += ["", "| learned row | against | success (points) | time (ratio; seeds where both "
                      "succeed) | peak force (N) |", "|---|---|---|---|---|"]  # fmt: skip
            for p in mine:
                lines.append(
                    f"| {p['label']} | {names[p['best_fixed']]} | {_ci(p['success'], 100.0, 0)} | "
                    f"{_ci(p['time_ratio'], 1.0, 2)} ({p['both_succeeded']}) | {_ci(p['peak_force'])} |"
                )
        lines.append("")
    lines.append(
        f"`{s['env_id']}`, gains `{s['gains']}`, {len(s['seeds'])} seeds of {s['duration']:g} s, "
        "conditions `insertion`. Time to insert: over the episodes that succeeded. Peak force: the "
        "largest pressing contact force of peg on block at the control rate, the ramp included."
    )
    return "\n".join(lines) + "\n"
