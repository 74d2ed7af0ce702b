"""The paper's comparison of ``J_R`` and ``J'_R`` (``dualarm-eval`` without ``--agent``): the
analytic controllers (zero residual) for each task × Jacobian × control rate × gain preset × seed.

Its episodes are files of the evaluation's results folder (:mod:`dualarm_gym.evaluation.store`:
resumable, fingerprinted). Then it writes

* ``summary.csv`` / ``summary.json`` / ``summary.md``: per case, mean and 5-95 % range of the
  normal force, force RMSE, fraction of time out of contact, mean absolute relative position error
  per axis (mean and 95 % confidence interval over seeds);
* ``comparison.csv`` (and in ``summary.json``): per task, rate and preset, the ``J_R - J'_R``
  difference in force RMSE and in relative position error, paired by seed, with a 95 % CI;
* ``fig_force_<task>_<gains>_<hz>hz.png`` and ``fig_error_...png`` in the style of the paper's
  Figs. 3/6 and 4/7 (``J_R`` beside ``J'_R``); with ``--video``, an MP4 of one episode per case.

Its metrics keep the samples at ``time > settle_seconds``, as every table does.
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from dualarm_gym.controller import GAIN_PRESETS, JACOBIANS, JacobianMode
from dualarm_gym.envs import ENV_IDS
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import (
    SETTLE_SECONDS,
    SWEEP_METRICS,
    check_duration,
    check_settle_seconds,
)
from dualarm_gym.evaluation.report import csv_text, format_tables, jacobian_name, settings_line
from dualarm_gym.evaluation.runner import Contender, contender_settings, load_metrics, run_all, run_contender
from dualarm_gym.evaluation.store import (
    LOCK_FILE,
    fingerprint,
    read_episode,
    results_folder,
    settings_key,
    start_run,
    write_results,
)
from dualarm_gym.robots import LWR, task_for
from dualarm_gym.robots import robot_models as known_robots
from dualarm_gym.storage import claim_results_folder
from dualarm_gym.tasks import PAPER_TASKS, TASKS


def check_distinct(options: Mapping[str, Sequence]) -> None:
    """Refuse a value given twice for one option (``{"rates": (125, 125)}``): its rows would be one
    case twice, and its tables pair rows that do not exist.

    Raises:
        DualArmError: naming the option and the repeated value.
    """
    for option, values in options.items():
        seen: list = []
        for v in values:
            if v in seen:
                raise DualArmError(f"{option} gives {v!r} twice ({list(values)}); give each value once")
            seen.append(v)


@dataclasses.dataclass(frozen=True)
class Case:
    task: str
    jacobian: str
    control_hz: int
    gains: str
    robot_model: str = LWR

    @property
    def name(self) -> str:
        robot = "" if self.robot_model == LWR else f"{self.robot_model}_"
        return f"{robot}{self.task}_{self.gains}_{self.jacobian}_{self.control_hz}hz"

    def contender(self, duration: float) -> Contender:
        env_id = next(i for i, task in ENV_IDS.items() if task == self.task)
        kwargs: dict = dict(jacobian=self.jacobian, control_hz=self.control_hz, gains=self.gains)
        if self.robot_model != LWR:  # the LWR's settings (and so its fingerprints) as they were
            kwargs["robot_model"] = self.robot_model
        return Contender(self.name, self.name, "analytic", env_id, {**kwargs, "episode_seconds": duration})


def evaluate(
    out_dir: Path,
    tasks=PAPER_TASKS,
    jacobians=JACOBIANS,
    rates=(125, 1000),
    gains=("paper", "tuned"),
    seeds=(0, 1, 2),
    duration: float = 30.0,
    workers: int | None = None,
    video: bool = False,
    progress: bool = True,
    settle_seconds: float = SETTLE_SECONDS,
    ray_address: str | None = None,
    robot_models=(LWR,),
) -> dict:
    """Run (or resume) the J_R/J'_R evaluation and write its tables and plots; returns the summary.

    ``robot_models``: the dual-arm robots (:data:`dualarm_gym.robots.ROBOT_MODELS`), each task on
    each of them.

    ``out_dir`` is a results folder of kind ``"eval"``
    (:func:`~dualarm_gym.evaluation.store.results_folder`: a folder of other
    files is refused). ``ray_address``: run the episodes as Ray tasks
    (:func:`~dualarm_gym.evaluation.runner.run_all`); ``None``:
    worker processes.
    """
    check_distinct(
        {"tasks": tasks, "jacobians": jacobians, "rates": rates, "gains": gains, "robot_models": robot_models}
    )
    for name, values, allowed in (
        ("task", tasks, TASKS),
        ("jacobian", jacobians, [m.value for m in JacobianMode]),
        ("gains preset", gains, GAIN_PRESETS),
        ("robot model", robot_models, known_robots()),
    ):
        for v in values:
            if v not in allowed:
                raise DualArmError(f"unknown {name} {v!r}; valid choices: {sorted(allowed)}")
    duration = check_duration(duration)
    settle_seconds = check_settle_seconds(settle_seconds, duration)  # numpy's too; JSON needs plain
    for robot in robot_models:
        for task in tasks:
            task_for(TASKS[task], robot)  # a task the robot has start poses for
    cases = [
        Case(t, j, int(r), g, m)
        for m, t, g, r, j in itertools.product(robot_models, tasks, gains, rates, jacobians)
    ]
    contenders = [c.contender(duration) for c in cases]
    with results_folder(out_dir, "eval") as out_dir:
        keys = {c.name: fingerprint(contender_settings(c)) for c in contenders}
        config: dict = {
            "tasks": list(tasks),
            "jacobians": list(jacobians),
            "rates": [int(r) for r in rates],
            "gains": list(gains),
            "robot_models": list(robot_models),
            "seeds": [int(s) for s in seeds],
            "duration": duration,
            "settle_seconds": settle_seconds,
            "fingerprints": keys,
            "command": sys.argv,
        }
        config = start_run(out_dir, "eval", config)  # the summaries of other settings go first
        run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind="eval")
        summary = summarize(out_dir, cases, seeds, duration, settle_seconds, keys, config)
        plot(out_dir, cases, seeds[0])
        if video:
            videos = {case.name: f"video_{case.name}.mp4" for case in cases}
            claim_results_folder(out_dir, "eval", list(videos.values()), (LOCK_FILE,))
            for case, c in zip(cases, contenders, strict=True):
                run_contender(c, seeds[0], video=out_dir / videos[case.name])
    return summary


def summarize(
    out_dir: Path,
    cases,
    seeds,
    duration: float,
    settle_seconds: float = SETTLE_SECONDS,
    keys: Mapping[str, str] | None = None,
    config: Mapping | None = None,
) -> dict:
    """Summarise the stored episodes of ``cases`` on ``seeds`` and write the J_R/J'_R tables into
    the results folder ``out_dir`` (kind ``"eval"``); returns the summary. ``keys``: each
    contender's fingerprint by name (default: the one
    :func:`~dualarm_gym.evaluation.runner.run_all` gives it now). ``config``: the run's
    ``config.json`` (:func:`~dualarm_gym.evaluation.store.start_run`), whose settings and key
    every summary records (default: these arguments' settings)."""
    per_case = {}
    keys = dict(keys or {})
    for case in cases:
        c = case.contender(duration)
        keys.setdefault(c.name, fingerprint(contender_settings(c)))
        key = keys[c.name]
        eps = []
        for seed in seeds:
            m = load_metrics(out_dir, c, seed, settle_seconds, key)
            eps.append({k: m[k] for k in (*SWEEP_METRICS, "diverged")})
        row = {
            "case": case.name,
            **dataclasses.asdict(case),
            "seeds": len(seeds),
            "first_seed": int(seeds[0]),
            "duration": float(duration),
            "settle_seconds": float(settle_seconds),
            "fingerprint": key,
            "diverged": int(sum(e["diverged"] for e in eps)),
        }
        for k in SWEEP_METRICS:
            mean, lo, hi = stats.mean_ci([e[k] for e in eps])
            row[k], row[k + "_ci_lo"], row[k + "_ci_hi"] = mean, lo, hi
        row["per_seed"] = eps
        per_case[case.name] = row

    comparison = []
    for robot, task, gains, hz in sorted({(c.robot_model, c.task, c.gains, c.control_hz) for c in cases}):
        a = per_case.get(Case(task, "JR", hz, gains, robot).name)
        b = per_case.get(Case(task, "JR_prime", hz, gains, robot).name)
        if a is None or b is None:
            continue
        row = {"task": task, "gains": gains, "control_hz": hz, "robot_model": robot}
        for k in ("force_rmse", "out_of_contact", "err_x", "err_y", "err_z"):
            diffs = [ea[k] - eb[k] for ea, eb in zip(a["per_seed"], b["per_seed"], strict=True)]
            mean, lo, hi = stats.mean_ci(diffs)
            row[f"d_{k}"], row[f"d_{k}_ci_lo"], row[f"d_{k}_ci_hi"] = mean, lo, hi
        comparison.append(row)

    if config is None:
        config = {"seeds": [int(s) for s in seeds], "duration": duration, "settle_seconds": settle_seconds,
                  "fingerprints": keys}  # fmt: skip
        config = {**config, "key": settings_key(config)}
    settings = {k: v for k, v in config.items() if k not in ("fingerprints", "command")}
    for r in comparison:
        r["key"] = settings["key"]
    flat = [
        {k: v for k, v in r.items() if k != "per_seed"} | {"key": settings["key"]} for r in per_case.values()
    ]
    text = format_tables(flat, comparison) + settings_line(settings)
    tables = {"summary.csv": csv_text(flat), "comparison.csv": csv_text(comparison)}
    contents = {name: t for name, t in tables.items() if t is not None}
    contents["summary.json"] = json.dumps(
        {"settings": settings, "fingerprints": config.get("fingerprints", keys),
         "cases": list(per_case.values()), "comparison": comparison}, indent=2,
    )  # fmt: skip
    contents["summary.md"] = text
    write_results(out_dir, "eval", contents)
    print(text)
    return {"cases": per_case, "comparison": comparison}


def plot(out_dir: Path, cases, seed: int) -> None:
    """Figures in the style of the paper's Figs. 3/6 (force) and 4/7 (relative position error)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = sorted({(c.robot_model, c.task, c.gains, c.control_hz) for c in cases})
    figures: dict[str, bytes] = {}
    for robot, task, gains, hz in groups:
        pair = [
            c for c in cases if (c.robot_model, c.task, c.gains, c.control_hz) == (robot, task, gains, hz)
        ]
        pair.sort(key=lambda c: c.jacobian)
        logs = {
            c.jacobian: read_episode(Path(out_dir) / "episodes" / f"{c.name}_s{seed}.npz", None, c.name, seed)
            for c in pair
        }
        for kind in ("force", "error"):
            fig, axes = plt.subplots(1, len(pair), figsize=(6 * len(pair), 3.6), sharey=True, squeeze=False)
            for ax, c, letter in zip(axes[0], pair, "AB"[: len(pair)], strict=True):
                log = logs[c.jacobian]["log"]
                if kind == "force":
                    ax.plot(log[:, 0], log[:, 1], lw=0.8, label="F/T reading $y_R$")
                    ax.plot(log[:, 0], log[:, 3], lw=0.8, alpha=0.8, label="contact force (MuJoCo)")
                    ax.plot(log[:, 0], log[:, 2], "k--", lw=0.8, label="desired")
                    ax.set_ylabel("force [N]")
                else:
                    for i, axis in enumerate("xyz"):
                        ax.plot(log[:, 0], log[:, 5 + i], lw=0.8, label=f"${axis}_R$")
                    ax.set_ylabel("relative position error [m]")
                on = "" if robot == LWR else f"{robot}, "
                ax.set_title(f"{letter}: {jacobian_name(c.jacobian)}  ({on}{task}, {gains} gains, {hz} Hz)")
                ax.set_xlabel("time [s]")
                ax.grid(alpha=0.3)
                ax.legend(loc="best", fontsize=8)
            fig.tight_layout()
            buffer = io.BytesIO()
            fig.savefig(buffer, format="png", dpi=110)
            plt.close(fig)
            prefix = "" if robot == LWR else f"{robot}_"
            figures[f"fig_{kind}_{prefix}{task}_{gains}_{hz}hz.png"] = buffer.getvalue()
    write_results(out_dir, "eval", figures)
