"""The kinds of relative trajectory a task declares (``Task.trajectory``), as Python functions.

A kind maps ``(task, t)``, the task and the times (n,) [s], to the relative target's shift from
its start pose and that shift's time derivative, (n, 3) each, in S2 coordinates [m], [m/s], and
optionally a factor (n,) on the desired force (a search that presses lightly). It is
sampled once per episode into the target table (:meth:`dualarm_gym.tasks.Task.target_table`) that
both backends read, so a new kind is one function (:func:`register_trajectory`), with no edit of
the compiled step. A kind's own settings are the task's ``trajectory_params``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from dualarm_gym.errors import ConfigError

Trajectory = Callable[[Any, np.ndarray], tuple[np.ndarray, ...]]


def _eq15(task, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (15) along ``z_R``: ``A (cos ωt - cos(ωt - φ))``; the other axes hold."""
    a, w, phi = task.amplitude, task.omega, task.phase_lag
    shift, velocity = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    shift[:, 2] = a * (np.cos(w * t) - np.cos(w * t - phi))
    velocity[:, 2] = -a * w * (np.sin(w * t) - np.sin(w * t - phi))
    return shift, velocity


def _hold(task, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every relative axis holds its start value (force regulation on a still surface)."""
    return np.zeros((len(t), 3)), np.zeros((len(t), 3))


def _spiral(task, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The classical search of industrial insertion: from ``start`` [s] an Archimedean spiral
    across the pressing axis ``y_R`` (in the x-z plane of S2), ``pitch`` [m] between turns, at the
    tangential speed ``speed`` [m/s], so that after a search time τ its radius is
    ``sqrt(pitch speed τ / π)``, under a light press: the desired force times ``force_scale``
    from ``start`` on (a full press would hold the part by friction). ``trajectory_params``:
    pitch, speed, start, force_scale; defaults 1 mm, 10 mm/s, the force ramp, 0.2."""
    params = {"pitch": 0.001, "speed": 0.01, "start": task.force_ramp, "force_scale": 0.2}
    params.update(dict(task.trajectory_params))
    pitch, speed = params["pitch"], params["speed"]
    tau = np.maximum(np.asarray(t, dtype=float) - params["start"], 0.0)
    theta = np.sqrt(4.0 * math.pi * speed * tau / pitch)
    radius = pitch * theta / (2.0 * math.pi)
    shift, velocity = np.zeros((len(tau), 3)), np.zeros((len(tau), 3))
    shift[:, 0], shift[:, 2] = radius * np.cos(theta), radius * np.sin(theta)
    # d/dτ: radial speed v / θ (bounded by v over the first radian), tangential speed v
    radial = np.where(tau > 0, speed / np.maximum(theta, 1.0), 0.0)
    tangential = np.where(tau > 0, speed, 0.0)
    velocity[:, 0] = radial * np.cos(theta) - tangential * np.sin(theta)
    velocity[:, 2] = radial * np.sin(theta) + tangential * np.cos(theta)
    return shift, velocity, np.where(np.asarray(t) >= params["start"], params["force_scale"], 1.0)


TRAJECTORIES: dict[str, Trajectory] = {"eq15": _eq15, "hold": _hold, "spiral": _spiral}


def register_trajectory(name: str, trajectory: Trajectory, *, replace: bool = False) -> None:
    """Add a kind of relative trajectory (``Task.trajectory``): ``trajectory(task, t)`` returns the
    relative target's shift (n, 3) [m] and its velocity (n, 3) [m/s] at the times ``t`` (n,) [s],
    in S2 coordinates. Both backends read it through :meth:`Task.target_table`."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a trajectory's name must be a non-empty string, got {name!r}")
    if not callable(trajectory):
        raise ConfigError(f"trajectory {name!r} must be a function (task, t) -> (shift, velocity)")
    if name in TRAJECTORIES and not replace:
        raise ConfigError(f"a trajectory named {name!r} exists; pass replace=True to replace it")
    TRAJECTORIES[name] = trajectory
