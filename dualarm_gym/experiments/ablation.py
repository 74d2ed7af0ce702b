"""``dualarm-eval --ablation``: which robot-side effects decide the paper's J_R vs J'_R findings.

The paper's two experiments with its own gains at 125 Hz, for ``J_R`` and ``J'_R``, under both
null-space projectors (the dynamically consistent default and eq. 14 as printed), from the ideal
robot through each FRI effect alone to the full ``robot="fri"`` (docs/fri.md), plus sweeps of the
effects that have no public figure, and the full FRI robot at 1 kHz (the paper's conjecture that
1 kHz would widen the gap). Every row is scored on the paper's three findings:

* **(a) table**: ``J_R`` closer to -20 N than ``J'_R``: its force RMSE (on MuJoCo's contact
  force) is lower, the paired 95 % interval of the difference below zero; the force ranges
  (5-95 %) are printed beside the paper's ``[-4, -12]`` N (``J_R``) and ``[-4, -10]`` N (``J'_R``);
* **(b) cabinet**: ``J_R``'s peak force (the 5th percentile, the hardest press) 1.5 to 3 times
  ``J'_R``'s ("around double the maximum force") and ``J'_R`` out of contact at least 10 % of the
  time ("consistently loses contact");
* **(c) table**: relative position errors of the paper's order: mean ``|e_z|`` of both Jacobians
  within a factor of 3 of the paper's ≈ 0.2 m (0.07 to 0.6 m).

The thresholds turn the paper's words into tests; they are stated here and in the README so that
a reader can apply others to the stored numbers (``ablation.json``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.controller import JACOBIANS
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import SETTLE_SECONDS
from dualarm_gym.evaluation.runner import Contender, load_metrics, run_all
from dualarm_gym.evaluation.store import write_results
from dualarm_gym.storage import json_text
from dualarm_gym.tasks import EXPERIMENTS, env_id_of

# (label, robot setting, control rate [Hz])
ROWS: tuple[tuple[str, Any, int], ...] = (
    ("ideal", "ideal", 125),
    ("Cartesian damping ξ 0.7", {"cartesian_damping": 0.7}, 125),
    ("delay 1 cycle", {"delay_cycles": 1}, 125),
    ("delay 1 cycle + jitter ≤ 3 ms", {"delay_cycles": 1, "jitter_ms": 3}, 125),
    ("F/T filter 30 Hz", {"ft_cutoff_hz": 30.0}, 125),
    ("F/T bias drift 0.03 N/√s", {"ft_drift": 0.03}, 125),
    ("joint friction ×1", {"friction_scale": 1.0}, 125),
    ("model error 5 % / 1 cm", {"model_error": 0.05, "com_error": 0.01}, 125),
    ("fri (all of the above but jitter)", "fri", 125),
    # sweeps of the ranges without a public figure (docs/fri.md)
    ("sweep: Cartesian damping, k 200 N/m",
     {"cartesian_damping": 0.7, "cartesian_stiffness": (200.0, 20.0)}, 125),
    ("sweep: F/T filter 10 Hz", {"ft_cutoff_hz": 10.0}, 125),
    ("sweep: joint friction ×3", {"friction_scale": 3.0}, 125),
    ("sweep: joint friction ×10", {"friction_scale": 10.0}, 125),
    ("sweep: model error 10 % / 2 cm", {"model_error": 0.10, "com_error": 0.02}, 125),
    ("sweep: delay 2 cycles", {"delay_cycles": 2}, 125),
    # the paper's 1 kHz conjecture under the real loop
    ("ideal, 1 kHz", "ideal", 1000),
    ("fri, 1 kHz", "fri", 1000),
)  # fmt: skip
TASKS = {name: env_id_of(name) for name in EXPERIMENTS}
PROJECTORS = ("dynamic", "static")
PAPER = {
    "table_range_JR": (-4.0, -12.0),
    "table_range_JR_prime": (-4.0, -10.0),
    "cabinet_range_JR": (0.0, -11.0),
    "cabinet_range_JR_prime": (2.0, -5.0),
}
PAPER_ERR_Z = 0.2  # the paper's table experiment, mean |e_z| [m], both Jacobians (Fig. 4)
PEAK_RATIO = (1.5, 3.0)
CONTACT_LOSS = 0.10
ERROR_FACTOR = 3.0


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in text).strip("_").lower()


def contenders(duration: float, rows=None) -> list[tuple[int, str, str, str, Contender]]:
    """``(row index, task, projector, jacobian, contender)`` for every case of the ablation (of
    the :data:`ROWS` indexed by ``rows``; ``None``: all)."""
    out = []
    for i, (label, robot, hz) in enumerate(ROWS):
        if rows is not None and i not in rows:
            continue
        for task, env_id in TASKS.items():
            for projector in PROJECTORS:
                for jac in JACOBIANS:
                    kwargs = {
                        "jacobian": jac,
                        "control_hz": hz,
                        "gains": "paper",
                        "episode_seconds": duration,
                        "null_space": projector,
                        "robot": robot,
                    }
                    name = f"abl{i:02d}_{_slug(label)}_{task}_{projector}_{jac}"
                    out.append((i, task, projector, jac, Contender(name, label, "analytic", env_id, kwargs)))
    return out


def _mean(values) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def findings(per: dict[str, list[dict]], seeds) -> dict[str, Any]:
    """The three findings for one row and projector from the per-seed metrics of its four cases
    (keys ``<task>_<jacobian>``)."""
    t_jr, t_p, c_jr, c_p = (per[k] for k in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime"))
    diff = [a["force_rmse"] - b["force_rmse"] for a, b in zip(t_jr, t_p, strict=True)]
    d_mean, d_lo, d_hi = stats.mean_ci(diff)
    a_held = bool(d_mean < 0 and (d_hi < 0 if math.isfinite(d_hi) else True))
    peak_jr, peak_p = _mean([e["force_p5"] for e in c_jr]), _mean([e["force_p5"] for e in c_p])
    ratio = peak_jr / peak_p if peak_p < 0 else float("inf")
    loss_p = _mean([e["out_of_contact"] for e in c_p])
    b_held = bool(PEAK_RATIO[0] <= ratio <= PEAK_RATIO[1] and loss_p >= CONTACT_LOSS)
    ez = (_mean([e["err_z"] for e in t_jr]), _mean([e["err_z"] for e in t_p]))
    lo, hi = PAPER_ERR_Z / ERROR_FACTOR, PAPER_ERR_Z * ERROR_FACTOR
    c_held = bool(all(lo <= e <= hi for e in ez))

    def rng(eps):
        return (_mean([e["force_p95"] for e in eps]), _mean([e["force_p5"] for e in eps]))

    return {
        "a": {
            "held": a_held,
            "d_force_rmse": [d_mean, d_lo, d_hi],
            "force_rmse": [_mean([e["force_rmse"] for e in t_jr]), _mean([e["force_rmse"] for e in t_p])],
            "range_JR": rng(t_jr),
            "range_JR_prime": rng(t_p),
        },
        "b": {
            "held": b_held,
            "peak": [peak_jr, peak_p],
            "peak_ratio": ratio,
            "out_of_contact": [_mean([e["out_of_contact"] for e in c_jr]), loss_p],
            "range_JR": rng(c_jr),
            "range_JR_prime": rng(c_p),
        },
        "c": {"held": c_held, "err_z": list(ez)},
        "diverged": int(sum(e["diverged"] for eps in per.values() for e in eps)),
    }


def run(
    out_dir: Path,
    seeds=(0, 1, 2),
    duration: float = 30.0,
    workers: int | None = None,
    progress: bool = True,
    settle_seconds: float = SETTLE_SECONDS,
    rows=None,
) -> dict[str, Any]:
    """Run (or resume) the ablation into ``out_dir`` and write ``ablation.md`` / ``ablation.json``
    (``rows``: indices into :data:`ROWS`, default all). ``out_dir`` is a results folder of kind
    ``"ablation"`` (:func:`dualarm_gym.evaluation.store.results_folder`: a folder of other files is
    refused)."""
    out_dir = Path(out_dir)
    cases = contenders(duration, rows)
    run_all(out_dir, [c for *_, c in cases], seeds, workers, progress, kind="ablation")
    chosen = sorted({i for i, *_ in cases})
    rows = []
    for i in chosen:
        label, robot, hz = ROWS[i]
        for projector in PROJECTORS:
            per = {}
            for j, task, proj, jac, c in cases:
                if j == i and proj == projector:
                    per[f"{task}_{jac}"] = [load_metrics(out_dir, c, s, settle_seconds) for s in seeds]
            rows.append(
                {
                    "row": label,
                    "robot": robot if isinstance(robot, str) else dict(robot),
                    "control_hz": hz,
                    "null_space": projector,
                    **findings(per, seeds),
                }
            )
    report = {
        "settings": {
            "gains": "paper",
            "seeds": list(seeds),
            "duration": duration,
            "settle_seconds": settle_seconds,
        },
        "thresholds": {"peak_ratio": PEAK_RATIO, "contact_loss": CONTACT_LOSS, "error_factor": ERROR_FACTOR},
        "paper": {**PAPER, "table_err_z": PAPER_ERR_Z},
        "rows": rows,
    }
    text = format_table(report)
    write_results(out_dir, "ablation", {"ablation.json": json_text(report), "ablation.md": text})
    print(text)
    return report


def _yes(flag: bool) -> str:
    return "**held**" if flag else "not held"


def format_table(report: dict[str, Any]) -> str:
    """The ablation as a Markdown table, one line per robot setting and projector."""
    lines = [
        "| robot side | N | (a) table: force RMSE J_R / J'_R (N); Δ [95 % CI] | table ranges J_R; J'_R (N) "
        "(paper [-4, -12]; [-4, -10]) | (b) cabinet: peak J_R / J'_R (N), ratio; J'_R out of contact "
        "| (c) table mean abs e_z J_R / J'_R (m) (paper ≈ 0.2) |",
        "|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        a, b, c = r["a"], r["b"], r["c"]
        rate = "" if r["control_hz"] == 125 or "kHz" in r["row"] else f" @ {r['control_hz']} Hz"
        d_rmse = a["d_force_rmse"]
        cells = [
            f"{r['row']}{rate}",
            r["null_space"],
            f"{a['force_rmse'][0]:.1f} / {a['force_rmse'][1]:.1f}; "
            f"{d_rmse[0]:+.1f} [{d_rmse[1]:+.1f}, {d_rmse[2]:+.1f}]: {_yes(a['held'])}",
            f"[{a['range_JR'][0]:.0f}, {a['range_JR'][1]:.0f}]; "
            f"[{a['range_JR_prime'][0]:.0f}, {a['range_JR_prime'][1]:.0f}]",
            f"{b['peak'][0]:.0f} / {b['peak'][1]:.0f}, ×{b['peak_ratio']:.1f}; "
            f"{100 * b['out_of_contact'][1]:.0f} %: {_yes(b['held'])}",
            f"{c['err_z'][0]:.3f} / {c['err_z'][1]:.3f}: {_yes(c['held'])}",
        ]
        lines.append(
            "| " + " | ".join(cells) + " |" + (f" diverged: {r['diverged']}" if r["diverged"] else "")
        )
    lines.append("")
    lines.append(
        "N: the null-space projector (dynamic: I - J_Rᵀ Λ_R J_R M⁻¹; static: eq. 14 as printed). "
        f"(a) held: Δ < 0 with its interval below 0; (b) held: ratio in {list(PEAK_RATIO)} and "
        f"J'_R out of contact ≥ {CONTACT_LOSS:.0%}; (c) held: both within ×{ERROR_FACTOR:g} of 0.2 m. "
        "Forces are MuJoCo's contact force, paper gains, "
        f"{len(report['settings']['seeds'])} seeds of {report['settings']['duration']:g} s."
    )
    return "\n".join(lines) + "\n"


def load(out_dir: Path) -> dict[str, Any]:
    return json.loads((Path(out_dir) / "ablation.json").read_text())
