"""Trained policies beside the analytic controllers (``dualarm-eval --agent PATH [--agent PATH ...]``).

Each trained policy runs on its own ``env_id`` and ``env_kwargs``, beside the analytic ``JR`` and
``JR_prime`` controllers at the same settings, all on the same seeds (one episode per seed: the
seed fixes friction and sensor noise, so results are paired across agents). For every policy: its
force-RMSE reduction against the analytic controller with its Jacobian and, for a policy on
``JR_prime``, the share of the JR_prime-vs-JR force-RMSE gap it closes, with paired bootstrap
intervals over seeds. It writes ``table.md``, ``summary.csv``, ``report.json`` (with per-seed
values) and ``metrics.png`` (:func:`dualarm_gym.evaluation.report.write_report`). Its metrics keep
the samples at ``time > settle_seconds``, as every table does.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym import controller
from dualarm_gym.config import EnvConfig
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import (
    LOG_HZ,
    SETTLE_SECONDS,
    check_duration,
    check_settle_seconds,
    gap_closed,
    metric_summary,
    reduction,
)
from dualarm_gym.evaluation.report import write_report
from dualarm_gym.evaluation.runner import (
    Contender,
    agent_settings,
    check_contenders,
    contender_settings,
    load_metrics,
    run_all,
)
from dualarm_gym.evaluation.store import fingerprint, results_folder, start_run

JACOBIANS = controller.JACOBIANS
TARGET_FORCE_REDUCTION = 0.30


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


def agent_contenders(
    agent_paths: Sequence[str | Path], episode_seconds: float | None = None
) -> list[list[Contender]]:
    """Contenders for the agent table, grouped by settings.

    Each saved policy runs on its own ``env_id`` and ``env_kwargs`` (``episode_seconds``, if given,
    replaces theirs). Policies whose settings agree apart from the Jacobian share a group, which
    starts with the analytic ``JR`` and ``JR_prime`` controllers at those settings.

    A row is its agent's content (its files as read here, once: :attr:`Contender.agent`), not its
    folder's name: two agents in folders of one name (``a/best``, ``h/best``) are two rows, labelled
    by the shortest ends of their paths that tell them apart; one agent given twice (the same
    files, at one path or two) is one row.
    """
    from dualarm_gym.agents import read_agent

    if not agent_paths:
        raise DualArmError("give at least one trained agent (a run folder, agent folder or model .zip)")
    snaps = {}  # sha256 -> (path as given, its files)
    for path in agent_paths:
        snap = read_agent(path)
        if snap.sha256 in snaps:  # the same agent again: one row
            continue
        snaps[snap.sha256] = (Path(path), snap)
    shown = _distinct_names([p for p, _ in snaps.values()])
    groups: dict[str, list[Contender]] = {}
    for (path, snap), display in zip(snaps.values(), shown, strict=True):
        env_id, kwargs = agent_settings(snap)
        if episode_seconds is not None:
            kwargs["episode_seconds"] = float(episode_seconds)
        common = {k: v for k, v in kwargs.items() if k != "jacobian"}
        group = _digest([env_id, common])
        if group not in groups:
            groups[group] = [
                Contender(
                    f"analytic_{env_id}_{j}_{group}",
                    f"analytic {j}",
                    "analytic",
                    env_id,
                    {**common, "jacobian": j},
                )
                for j in JACOBIANS
            ]
        jac = kwargs.get("jacobian", "JR")
        groups[group].append(
            Contender(
                f"agent_{path.name}_{_digest([snap.sha256, env_id, kwargs])}",
                f"residual {jac} ({display})",
                "residual",
                env_id,
                kwargs,
                str(path.resolve()),
                snap,
            )
        )
    if len(groups) > 1:  # one table: tell the settings apart in the labels
        for members in groups.values():
            c = members[0]
            tag = " ".join(
                [c.env_id, *(f"{k}={v}" for k, v in sorted(c.env_kwargs.items()) if k != "jacobian")]
            )
            members[:] = [dataclasses.replace(m, label=f"{m.label} @ {tag}") for m in members]
    return list(groups.values())


def _distinct_names(paths: Sequence[Path]) -> list[str]:
    """Each path's shortest end (``best``, then ``a/best``) that no other path of ``paths`` ends
    in, so that agents in folders of one name get labels of their own."""
    parts = [p.resolve().parts for p in paths]
    depth = [1] * len(paths)
    while True:
        names = ["/".join(q[-d:]) for q, d in zip(parts, depth, strict=True)]
        clash = [i for i, n in enumerate(names) if names.count(n) > 1 and depth[i] < len(parts[i])]
        if not clash:
            return names
        for i in clash:
            depth[i] += 1


def compare_agents(group: list[Contender], episodes: dict[str, list[dict]], n_resamples: int) -> list[dict]:
    """Each residual policy against the analytic controller of its Jacobian, in one group."""
    baselines = {c.jacobian: c.name for c in group if c.kind == "analytic"}
    labels = {c.name: c.label for c in group}

    def series(name, metric):  # a row's own episodes, by its name: one per agent's content
        return [e[metric] for e in episodes[name]]

    out = []
    for c in group:
        if c.kind != "residual" or c.jacobian not in baselines:
            continue
        base = baselines[c.jacobian]
        red = stats.bootstrap_ci(
            reduction, [series(base, "force_rmse"), series(c.name, "force_rmse")], n_resamples
        )
        entry: dict[str, Any] = {
            "agent": c.label,
            "baseline": labels[base],
            "force_rmse_reduction": {"estimate": red[0], "ci95": [red[1], red[2]]},
        }
        worse = []
        for axis in ("err_x", "err_z"):
            mean, lo, hi = stats.mean_ci(np.subtract(series(c.name, axis), series(base, axis)))
            entry[f"{axis}_change"] = {"mean": mean, "ci95": [lo, hi]}
            if mean > 0:
                worse.append(axis)
        entry["position_error_worse_on"] = worse
        entry["target_met"] = bool(red[0] >= TARGET_FORCE_REDUCTION and not worse)
        if c.jacobian == "JR_prime" and "JR" in baselines:
            jr = baselines["JR"]
            gap = stats.bootstrap_ci(
                gap_closed,
                [series(base, "force_rmse"), series(jr, "force_rmse"), series(c.name, "force_rmse")],
                n_resamples,
            )
            entry["jr_gap_closed"] = {
                "estimate": gap[0],
                "ci95": [gap[1], gap[2]],
                "gap_N": float(np.mean(series(base, "force_rmse")) - np.mean(series(jr, "force_rmse"))),
            }
        out.append(entry)
    return out


def evaluate_agents(
    out_dir: Path,
    agent_paths: Sequence[str | Path],
    seeds: Sequence[int] = tuple(range(1000, 1020)),
    episode_seconds: float | None = None,
    settle_seconds: float = SETTLE_SECONDS,
    workers: int | None = None,
    n_resamples: int = 10_000,
    progress: bool = True,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the saved policies and their analytic baselines on ``seeds``; write and
    return the report.

    Args:
        out_dir: results folder of kind ``"agent_eval"`` (resumable: ``episodes/`` holds one file
            per episode; :func:`~dualarm_gym.evaluation.store.results_folder`: a folder of other
            files is refused).
        agent_paths: saved policies (run folders, agent folders or ``model.zip`` files).
        seeds: evaluation seeds, one episode each, the same for every agent.
        episode_seconds: episode length [s]; default each policy's own.
        settle_seconds: leading part of each episode left out of the metrics [s].
        workers: worker processes (default: all cores).
        n_resamples: bootstrap resamples for the reduction and gap-closure intervals.
        ray_address: run the episodes as Ray tasks (:func:`~dualarm_gym.evaluation.runner.run_all`);
            ``None``: worker processes.

    Returns:
        A JSON-ready report: settings, per-agent summaries and per-seed values, comparisons.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise DualArmError("give at least one seed")
    if episode_seconds is not None:
        episode_seconds = check_duration(episode_seconds)
    groups = agent_contenders(agent_paths, episode_seconds)
    contenders = [c for g in groups for c in g]
    settle_seconds = check_settle_seconds(settle_seconds, min(map(_episode_seconds, contenders)))
    with results_folder(out_dir, "agent_eval") as out_dir:
        check_contenders(contenders, seeds)  # every agent loads, before the folder is touched
        keys = {c.name: fingerprint(contender_settings(c)) for c in contenders}
        config = {
            "agents": [
                {"label": c.label, "source": c.agent_path, "agent_sha256": c.agent.sha256}
                for c in contenders
                if c.agent is not None
            ],
            "seeds": seeds,
            "episode_seconds": episode_seconds,
            "settle_seconds": settle_seconds,
            "fingerprints": keys,
            "command": sys.argv,
        }
        config = start_run(out_dir, "agent_eval", config)  # the summaries of other settings go first
        keys = run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind="agent_eval")
        episodes = {
            c.name: [load_metrics(out_dir, c, s, settle_seconds, keys[c.name]) for s in seeds]
            for c in contenders
        }
        _warn_changed(contenders)
        report = _report(groups, contenders, episodes, seeds, settle_seconds, keys, config, n_resamples)
        write_report(report, out_dir)
    return report


def _warn_changed(contenders: Sequence[Contender]) -> None:
    """Say so where an agent's folder changed while it was evaluated: its row is of the content
    read when the evaluation started (its ``agent_sha256``), every episode of it."""
    from dualarm_gym.agents import read_agent

    for c in contenders:
        if c.agent is None or c.agent_path is None:
            continue
        try:
            now = read_agent(c.agent_path).sha256
        except DualArmError:
            now = None
        if now != c.agent.sha256:
            warnings.warn(
                f"the agent {c.agent_path!r} changed while it was evaluated; its row {c.label!r} is of "
                f"its files as read at the start (sha256 {c.agent.sha256[:16]}), every episode of it",
                RuntimeWarning,
                stacklevel=3,
            )


def _report(groups, contenders, episodes, seeds, settle_seconds, keys, config, n_resamples) -> dict[str, Any]:
    report = {
        "settings": [
            {
                "env_id": g[0].env_id,
                "env_kwargs": {k: v for k, v in g[0].env_kwargs.items() if k != "jacobian"},
            }
            for g in groups
        ],
        "seeds": seeds,
        "settle_seconds": settle_seconds,
        "metric_samples": f"logged at {LOG_HZ:g} Hz, time > settle_seconds",
        "target": f"force RMSE >= {TARGET_FORCE_REDUCTION:.0%} below the same-Jacobian analytic baseline "
        "with mean |e_x| and |e_z| no larger than the baseline's",
        "agents": [
            {
                "label": c.label,
                "kind": c.kind,
                "jacobian": c.jacobian,
                "env_id": c.env_id,
                "env_kwargs": c.env_kwargs,
                "source": c.agent_path,
                "agent_sha256": None if c.agent is None else c.agent.sha256,
                "fingerprint": keys[c.name],
                "summary": metric_summary(episodes[c.name]),
                "episodes": episodes[c.name],
            }
            for c in contenders
        ],
        "comparisons": [e for g in groups for e in compare_agents(g, episodes, n_resamples)],
        "run": {k: v for k, v in config.items() if k not in ("fingerprints", "command")},
    }
    return report


def _episode_seconds(c: Contender) -> float:
    """The episode length of ``c``'s env [s]: its own setting, else the env's default."""
    default = next(f.default for f in dataclasses.fields(EnvConfig) if f.name == "episode_seconds")
    return float(c.env_kwargs.get("episode_seconds", default))
