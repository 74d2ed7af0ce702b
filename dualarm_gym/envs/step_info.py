"""The step's ``info`` made from the step outputs (:data:`dualarm_gym.layout.STEP_OUTPUTS`),
defined once (:func:`_info`) for one env (:class:`~dualarm_gym.envs.DualArmEnv`, Python numbers)
and for a batch of them (:class:`~dualarm_gym.envs.DualArmVectorEnv`, arrays)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dualarm_gym import layout
from dualarm_gym.errors import ConfigError

_NORMAL = layout.OUT["normal_force"].start
_DESIRED = layout.OUT["desired_force"].start
_CONTACT = layout.OUT["contact_normal_force"].start
_REL_ERR = layout.OUT["rel_pos_error"]
# the weighted terms, then the objective's end penalty (nonzero at the step that ends an episode)
REWARD_TERM_KEYS = (*(f"reward_{t}" for t in layout.REWARD_TERMS), "reward_end")
_REWARD_TERM_COLUMNS = tuple(layout.OUT[key].start for key in REWARD_TERM_KEYS)
# every step's keys, in their order; the reward terms follow where the step did not diverge
INFO_KEYS = ("normal_force", "desired_force", "force_error", "contact_normal_force", "in_contact",
             "rel_pos_error", "time", "diverged", "contact_lost")  # fmt: skip
_CONTACT_LOST = layout.OUT["contact_lost"].start
_SUCCESS = layout.OUT["success"].start


def _info(column: Callable[[Any], Any], measured: Callable[[Any], Any], time: Any, diverged: Any) -> dict:
    """The ``info`` values, the same for one step or many: ``column(i)`` reads output ``i`` (an
    index or a slice); ``measured(x)`` keeps ``x`` where the step did not diverge and zeroes it
    where it did (a diverged step reports zeros for what it could not measure)."""
    normal = measured(column(_NORMAL))
    desired = column(_DESIRED)
    contact = measured(column(_CONTACT))
    return {
        "normal_force": normal,
        "desired_force": desired,
        "force_error": measured(desired - normal),
        "contact_normal_force": contact,
        "in_contact": contact < layout.IN_CONTACT_FORCE,
        "rel_pos_error": measured(column(_REL_ERR)),
        "time": time,
        "diverged": diverged,
        "contact_lost": measured(column(_CONTACT_LOST)) > 0,
        **{key: column(j) for key, j in zip(REWARD_TERM_KEYS, _REWARD_TERM_COLUMNS, strict=True)},
    }


def step_info(out: np.ndarray, diverged: bool, time: float, success: bool = False) -> dict[str, Any]:
    """One step's ``info``: Python numbers, ``rel_pos_error`` a (3,) array; a diverged step has
    no ``reward_*`` entries.

    Args:
        out: (N_OUT,) the step's outputs.
        diverged: whether the step diverged.
        time: the time after the step [s].
        success: the task defines a success (:class:`dualarm_gym.tasks.Success`): ``info`` has
            ``is_success``, the key SB3 and Gymnasium's wrappers read (a task without one has none,
            so that no success rate of 0 is logged for it).
    """
    o = out.tolist()

    def column(i):
        return np.array(o[i]) if isinstance(i, slice) else o[i]

    def measured(x):
        return x if not diverged else (np.zeros(np.shape(x)) if isinstance(x, np.ndarray) else 0.0)

    info = _info(column, measured, time, diverged)
    if diverged:
        for key in REWARD_TERM_KEYS:
            del info[key]
    if success:
        info["is_success"] = not diverged and o[_SUCCESS] > 0
    return info


def step_infos(
    out: np.ndarray, diverged: np.ndarray, times: np.ndarray, success: bool = False
) -> dict[str, np.ndarray]:
    """The ``info`` values of ``k`` steps, each key a (k, ...) array (the reward terms too).

    Args:
        out: (k, N_OUT) the steps' outputs.
        diverged: (k,) bool, which steps diverged.
        times: (k,) the time after each step [s].
        success: the task defines a success: ``is_success`` (k,) bool too (as :func:`step_info`).
    """
    ok = ~diverged

    def column(i):
        return out[:, i].copy()

    def measured(x):
        return np.where(ok.reshape(-1, *([1] * (x.ndim - 1))), x, 0.0)

    info = _info(column, measured, np.array(times, dtype=float), np.array(diverged, dtype=bool))
    if success:
        info["is_success"] = ok & (out[:, _SUCCESS] > 0)
    return info


def step_info_list(
    out: np.ndarray, diverged: np.ndarray, times: np.ndarray, success: bool = False
) -> list[dict[str, Any]]:
    """Each env's ``info`` of a batch's step: ``[step_info(out[i], diverged[i], times[i], success)
    for i]`` (the same keys in the same order, the same Python numbers), built from the batch's
    arrays at once instead of env by env (SB3's ``VecEnv`` wants one dict per env at every step).

    Args:
        out: (k, N_OUT) the steps' outputs.
        diverged: (k,) bool, which steps diverged.
        times: (k,) the time after each step [s].
        success: the task defines a success (as :func:`step_info`).
    """
    values = step_infos(out, diverged, times, success)
    keys = INFO_KEYS + REWARD_TERM_KEYS + (("is_success",) if success else ())
    # rows of a (k, 3) array stay arrays; (k,) columns become Python floats and bools
    columns = [list(values[key]) if values[key].ndim > 1 else values[key].tolist() for key in keys]
    infos = [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]
    for i in np.flatnonzero(diverged).tolist():
        for key in REWARD_TERM_KEYS:
            del infos[i][key]
    return infos


def check_tare(tare_seconds: float, time: Any, in_contact: Any, envs: Any = None) -> None:
    """Refuse an F/T tare window that a contact overlaps: a reading taken while the stylus touches
    the surface would make its force part of the sensor's bias (the robot side averages the
    readings of the control cycles that start within ``robot.ft_tare_seconds``).

    Args:
        tare_seconds: ``robot.ft_tare_seconds`` [s] (0: no tare, nothing to check).
        time, in_contact: the step's time after it [s] and whether it ends in contact (scalars,
            or arrays of a batch).
        envs: the indices of a batch's envs (``None``: one env), for the message.

    Raises:
        ConfigError: a step in contact ends before the tare window does.
    """
    if tare_seconds <= 0 or float(np.min(time)) >= tare_seconds:  # no tare, or past its window
        return
    bad = np.asarray(in_contact, dtype=bool) & (np.asarray(time, dtype=float) < tare_seconds)
    if bad.any():
        t = float(np.min(np.broadcast_to(np.asarray(time, dtype=float), bad.shape)[bad]))
        who = "the stylus" if envs is None else f"the stylus of envs {np.asarray(envs)[bad].tolist()}"
        raise ConfigError(
            f"the F/T tare (robot.ft_tare_seconds={tare_seconds!r} s) overlaps contact: {who} touched "
            f"the surface at t = {t:.3f} s, inside the tare window, and the tare would take the contact "
            "force for the sensor's bias; give robot.ft_tare_seconds shorter than the time to first "
            "contact (robot='fri_tare' tares for 0.048 s), or 0"
        )
