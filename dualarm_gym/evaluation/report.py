"""The evaluation's tables and figures: the J_R/J'_R comparison's Markdown tables and CSV
(:func:`format_tables`, :func:`csv_text`), the agent report's table, CSV, JSON and bar chart
(:func:`format_table`, :func:`write_report`), and the number formats both share."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.evaluation.metrics import AGENT_METRICS, METRICS
from dualarm_gym.evaluation.store import write_results
from dualarm_gym.storage import json_text


def csv_text(rows) -> str | None:
    """``rows`` (dicts with the same keys) as CSV text with a header; ``None`` for no rows."""
    if not rows:
        return None
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def settings_line(settings: dict[str, Any]) -> str:
    """The paragraph that ends a Markdown summary: the settings it summarises and their key, the
    ``"key"`` of its folder's ``config.json`` (which records each row's fingerprint): a summary
    whose key is not its folder's is another run's."""
    shown = []
    for name, value in sorted(settings.items()):
        if name in ("key", "agents"):  # the agents: the rows above
            continue
        if name == "seeds" and isinstance(value, list) and len(value) > 3:
            value = f"{value[0]}..{value[-1]} ({len(value)})"
        shown.append(f"{name} {value}")
    return f"\nSettings: {'; '.join(shown)}. Key {settings['key']} (config.json).\n"


def jacobian_name(j: str) -> str:
    return "J_R" if j == "JR" else "J'_R"


def ci_text(stat: dict[str, Any], scale: float = 1.0, digits: int = 2) -> str:
    """``{"mean": m, "ci95": [lo, hi]}`` as ``"m [lo, hi]"``, each times ``scale``."""
    lo, hi = stat["ci95"]
    return f"{stat['mean'] * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def change_text(stat: dict[str, Any]) -> str:
    """``{"estimate": e, "ci95": [lo, hi]}``, fractions, as signed percentages ``"+e % [lo %, hi %]"``."""
    lo, hi = stat["ci95"]
    return f"{stat['estimate']:+.1%} [{lo:+.1%}, {hi:+.1%}]".replace("%", " %")


# -- the J_R / J'_R comparison -----------------------------------------------------------------


def format_tables(rows, comparison) -> str:
    """Markdown tables of the summary (mean over seeds) and of the J_R − J'_R comparison."""
    lines = [
        "| task | gains | rate | Jacobian | contact force mean [5 %, 95 %] (N) | force RMSE (N) | "
        "F/T reading RMSE (N) | out of contact | mean abs rel. error x / y / z (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {_task_label(r)} | {r['gains']} | {r['control_hz']} Hz | {jacobian_name(r['jacobian'])} | "
            f"{r['force_mean']:.1f} [{r['force_p5']:.1f}, {r['force_p95']:.1f}] | "
            f"{r['force_rmse']:.2f} ± {_half(r, 'force_rmse'):.2f} | {r['reading_rmse']:.2f} | "
            f"{100 * r['out_of_contact']:.1f} % | "
            f"{1e3 * r['err_x']:.1f} / {1e3 * r['err_y']:.1f} / {1e3 * r['err_z']:.1f} |"
            + (f" diverged: {r['diverged']}" if r["diverged"] else "")
        )
    lines += [
        "",
        "| task | gains | rate | Δ force RMSE, J_R − J'_R (N) [95 % CI] | Δ out of contact (pp) | "
        "Δ error x (mm) | Δ error z (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in comparison:
        lines.append(
            f"| {_task_label(c)} | {c['gains']} | {c['control_hz']} Hz | "
            f"{c['d_force_rmse']:+.2f} [{c['d_force_rmse_ci_lo']:+.2f}, {c['d_force_rmse_ci_hi']:+.2f}] | "
            f"{100 * c['d_out_of_contact']:+.1f} | "
            f"{1e3 * c['d_err_x']:+.1f} [{1e3 * c['d_err_x_ci_lo']:+.1f}, {1e3 * c['d_err_x_ci_hi']:+.1f}] | "
            f"{1e3 * c['d_err_z']:+.1f} [{1e3 * c['d_err_z_ci_lo']:+.1f}, {1e3 * c['d_err_z_ci_hi']:+.1f}] |"
        )
    return "\n".join(lines) + "\n"


def _task_label(row) -> str:
    """The task, with the robot where it is not the paper's LWR pair."""
    robot = row.get("robot_model", "lwr")
    return row["task"] if robot == "lwr" else f"{row['task']} ({robot})"


def _half(r, k) -> float:
    return (r[k + "_ci_hi"] - r[k + "_ci_lo"]) / 2


# -- the agent report --------------------------------------------------------------------------


def _cell(stat: dict[str, Any], scale: float, digits: int) -> str:
    mean, (lo, hi) = stat["mean"], stat["ci95"]
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def format_table(report: dict[str, Any]) -> str:
    """The agent report as a Markdown table (mean [95 % CI] over seeds) plus the comparison lines."""
    digits = {
        "force_rmse": 2,
        "reading_rmse": 2,
        "out_of_contact": 1,
        "err_x": 2,
        "err_z": 2,
        "episode_return": 0,
    }
    head = ["agent"] + [f"{METRICS[m][0]} [{METRICS[m][1]}]" for m in AGENT_METRICS] + ["diverged"]
    rows = []
    n = len(report["seeds"])
    for a in report["agents"]:
        s = a["summary"]
        cells = [_cell(s[m], METRICS[m][2], digits[m]) for m in AGENT_METRICS]
        rows.append([a["label"], *cells, f"{s['diverged']}/{n}"])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in [head, *rows]
    ]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for c in report["comparisons"]:
        r = c["force_rmse_reduction"]
        lo, hi = r["ci95"]
        red = f"{r['estimate']:.1%} [{lo:.1%}, {hi:.1%}]"
        text = f"- {c['agent']} vs {c['baseline']}: force RMSE reduction {red}"
        for axis in ("err_x", "err_z"):
            d = c[f"{axis}_change"]
            text += f"; {METRICS[axis][0]} change {d['mean'] * 1000:+.2f} mm"
            text += f" [{d['ci95'][0] * 1000:+.2f}, {d['ci95'][1] * 1000:+.2f}]"
        text += f"; target {'met' if c['target_met'] else 'NOT met'}"
        lines.append(text)
        if "jr_gap_closed" in c:
            g = c["jr_gap_closed"]
            lines.append(
                f"- {c['agent']} closes {g['estimate']:.1%} [{g['ci95'][0]:.1%}, {g['ci95'][1]:.1%}] of the "
                f"JR_prime-vs-JR force-RMSE gap ({g['gap_N']:.2f} N)"
            )
    if "run" in report:  # the settings it summarises (evaluate_agents)
        lines.append(settings_line(report["run"]).rstrip("\n"))
    return "\n".join(lines)


def _agent_csv(report: dict[str, Any]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    header = ["agent", "kind", "jacobian", "env_id", "n_seeds", "diverged"]
    for m in AGENT_METRICS:
        header += [f"{m}_mean", f"{m}_ci95_lo", f"{m}_ci95_hi"]
    header += ["first_seed", "settle_seconds", "fingerprint", "agent_sha256", "key"]
    writer.writerow(header)
    key = report.get("run", {}).get("key", "")
    for a in report["agents"]:
        s = a["summary"]
        row = [a["label"], a["kind"], a["jacobian"], a["env_id"], len(report["seeds"]), s["diverged"]]
        for m in AGENT_METRICS:
            row += [repr(s[m]["mean"]), repr(s[m]["ci95"][0]), repr(s[m]["ci95"][1])]
        row += [report["seeds"][0], report["settle_seconds"], a.get("fingerprint", ""),
                a.get("agent_sha256") or "", key]  # fmt: skip
        writer.writerow(row)
    return buffer.getvalue()


def _plot_png(report: dict[str, Any]) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    shown = [m for m in AGENT_METRICS if m != "episode_return"]
    fig = Figure(figsize=(3.2 * len(shown), 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    labels = [a["label"] for a in report["agents"]]
    colors = ["#777777" if a["kind"] == "analytic" else "#1f77b4" for a in report["agents"]]
    for ax, m in zip(fig.subplots(1, len(shown)), shown, strict=True):
        label, unit, scale = METRICS[m]
        means = np.array([a["summary"][m]["mean"] for a in report["agents"]]) * scale
        cis = np.array([a["summary"][m]["ci95"] for a in report["agents"]]) * scale
        err = np.nan_to_num(np.abs(np.stack([means - cis[:, 0], cis[:, 1] - means])))
        ax.bar(range(len(labels)), means, yerr=err, color=colors, capsize=3)
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=7)
        ax.set_title(f"{label} [{unit}]", fontsize=9)
    envs = ", ".join(s["env_id"] for s in report["settings"])
    fig.suptitle(f"{envs}: mean and 95 % CI over {len(report['seeds'])} seeds", fontsize=9)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()


def write_report(report: dict[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write ``table.md``, ``summary.csv``, ``report.json`` and ``metrics.png`` into ``out_dir``,
    a results folder of kind ``"agent_eval"`` (:func:`~dualarm_gym.evaluation.store.results_folder`)."""
    out = Path(out_dir)
    names = {"table": "table.md", "csv": "summary.csv", "json": "report.json", "plot": "metrics.png"}
    contents: dict[str, bytes | str] = {
        names["table"]: format_table(report) + "\n",
        names["csv"]: _agent_csv(report),
        names["json"]: json_text(report),
        names["plot"]: _plot_png(report),
    }
    write_results(out, "agent_eval", contents)
    return {k: out / v for k, v in names.items()}
