"""What an episode scores: :data:`METRICS` from its logged time series, and their summaries.

Metrics are computed from the time series each episode logs at :data:`LOG_HZ` (every step at
125 Hz, every 8th at 1 kHz), leaving out the first ``settle_seconds`` (the desired force ramps in
over the first second): every table keeps the samples at ``time > settle_seconds``. A diverged
episode has nan metrics and is counted apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from dualarm_gym.errors import ConfigError
from dualarm_gym.evaluation import stats

SETTLE_SECONDS = 1.0  # the desired force ramps in over the first second (tasks.TaskSpec.force_ramp)
LOG_HZ = 125.0  # time series are stored at this rate whatever the control rate
LOG_COLUMNS = (
    "time",
    "normal_force",
    "desired_force",
    "contact_normal_force",
    "in_contact",
    "e_x",
    "e_y",
    "e_z",
)

METRICS = {
    # name: (label, unit, scale for printed tables); definitions in episode_metrics
    "force_mean": ("contact force mean", "N", 1.0),
    "force_p5": ("contact force 5 %", "N", 1.0),
    "force_p95": ("contact force 95 %", "N", 1.0),
    "force_rmse": ("force RMSE", "N", 1.0),
    "reading_rmse": ("F/T reading RMSE", "N", 1.0),
    "out_of_contact": ("contact loss", "%", 100.0),
    "err_x": ("|e_x|", "mm", 1000.0),
    "err_y": ("|e_y|", "mm", 1000.0),
    "err_z": ("|e_z|", "mm", 1000.0),
    "episode_return": ("return", "-", 1.0),
    "sensor_offset": ("F/T reading offset", "N", 1.0),
}
SWEEP_METRICS = tuple(
    m for m in METRICS if m not in ("episode_return", "sensor_offset")
)  # the J_R/J'_R tables' columns
# what an episode of a task with a success scores (dualarm_gym.tasks.Success, the insertion)
INSERTION_METRICS = {
    "success": ("success rate", "%", 100.0),
    "insert_time": ("time to insert", "s", 1.0),
    "peak_force": ("peak contact force", "N", 1.0),
}
AGENT_METRICS = ("force_rmse", "reading_rmse", "out_of_contact", "err_x", "err_z", "episode_return")


def insertion_metrics(log: np.ndarray, diverged: bool, success: bool, end_time: float) -> dict[str, float]:
    """The :data:`INSERTION_METRICS` of one episode: whether it reached the task's success (0 or
    1; a diverged episode: nan), the time it took [s] (nan where it did not), and the peak of the
    pressing contact force on the task's surfaces, ``max(-contact_normal_force)`` over every
    logged sample, the force ramp too [N] (0 where it never touched; nan if diverged)."""
    if diverged:
        return {name: math.nan for name in INSERTION_METRICS}
    contact = log[:, LOG_COLUMNS.index("contact_normal_force")]
    return {
        "success": float(bool(success)),
        "insert_time": float(end_time) if success else math.nan,
        "peak_force": float(max(0.0, -contact.min())) if len(contact) else 0.0,
    }


def episode_metrics(
    log: np.ndarray,
    diverged: bool,
    episode_return: float = float("nan"),
    settle_seconds: float = SETTLE_SECONDS,
) -> dict[str, float]:
    """The :data:`METRICS` of one episode from its log (:attr:`dualarm_gym.evaluation.runner.Episode.log`).

    Taken over the logged samples at ``time > settle_seconds``. Forces are scored on what the
    surface really feels, MuJoCo's contact force along ``y_R`` (``contact_normal_force``), not on
    the F/T reading the controller tracks (filtered, biased and noisy on a real robot): its mean
    and 5th / 95th
    percentiles [N] and the force RMSE ``sqrt(mean((contact_force - desired_force)²))`` [N]; beside
    them the F/T reading's RMSE against the desired force, ``reading_rmse`` [N]; the fraction of
    samples out of contact [-]; mean ``|rel_pos_error|`` per axis [m]; the episode return; and
    ``sensor_offset``, ``|mean(reading - contact_force)|`` [N], the F/T reading's mean error on
    the contact force (bias, tool-mass error, filter lag): about the force RMSE of a controller
    that tracked the reading perfectly.
    A diverged episode, or one with no sample after ``settle_seconds``, has nan metrics;
    ``diverged`` is 1.0 for a diverged episode (0.0 otherwise).
    """
    keep = log[:, 0] > settle_seconds
    if diverged or not keep.any():
        return {**dict.fromkeys(METRICS, float("nan")), "diverged": float(diverged)}
    reading, desired, force = log[keep, 1], log[keep, 2], log[keep, 3]
    contact, err = log[keep, 4], log[keep, 5:8]
    return {
        "force_mean": float(force.mean()),
        "force_p5": float(np.percentile(force, 5)),
        "force_p95": float(np.percentile(force, 95)),
        "force_rmse": float(np.sqrt(np.mean((force - desired) ** 2))),
        "reading_rmse": float(np.sqrt(np.mean((reading - desired) ** 2))),
        "out_of_contact": float(1.0 - contact.mean()),
        "err_x": float(np.abs(err[:, 0]).mean()),
        "err_y": float(np.abs(err[:, 1]).mean()),
        "err_z": float(np.abs(err[:, 2]).mean()),
        "episode_return": float(episode_return),
        "sensor_offset": float(abs(np.mean(reading - force))),
        "diverged": 0.0,
    }


def check_settle_seconds(settle_seconds: float, episode_seconds: float) -> float:
    """``settle_seconds`` as a float, or :class:`~dualarm_gym.errors.ConfigError` unless it is
    finite, >= 0 and shorter than an episode of ``episode_seconds`` [s] (so that the metrics have
    samples to take)."""
    settle = float(settle_seconds)
    if not (math.isfinite(settle) and 0.0 <= settle < float(episode_seconds)):
        raise ConfigError(
            f"settle_seconds (--settle-seconds) must be finite, >= 0 and shorter than the episode "
            f"(duration {float(episode_seconds):g} s), got {settle_seconds!r}"
        )
    return settle


def check_duration(duration: float) -> float:
    value = float(duration)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"duration (--episode-seconds) must be a finite number of seconds > 0, got {duration!r}"
        )
    return value


# -- summaries over seeds ----------------------------------------------------------------------


def metric_summary(episodes: list[dict[str, Any]], metrics: Sequence[str] = AGENT_METRICS) -> dict[str, Any]:
    """Per metric its mean, 95 % t-interval and number of finite values; and the diverged count."""
    out: dict[str, Any] = {}
    for name in metrics:
        values = [e[name] for e in episodes]
        mean, lo, hi = stats.mean_ci(values)
        out[name] = {"mean": mean, "ci95": [lo, hi], "n": int(np.isfinite(values).sum())}
    out["diverged"] = int(sum(e["diverged"] for e in episodes))
    return out


def reduction(base, new):
    return 1.0 - np.mean(new) / np.mean(base)


def gap_closed(base_prime, base_jr, res_prime):
    return (np.mean(base_prime) - np.mean(res_prime)) / (np.mean(base_prime) - np.mean(base_jr))
