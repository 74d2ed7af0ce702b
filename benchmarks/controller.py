"""The controller update and its cost, on the compiled step and on the numpy reference.

:func:`measure_native` times the update the environment runs by default, the compiled step's
(``env.unwrapped.native``), stage by stage through its C entry points; a call from Python to an
empty C function is timed too, as the interface's own cost. :func:`measure` times the numpy
reference (:class:`dualarm_gym.controller.RelativeController`, plainly written, where the env falls
back without a C compiler): the whole update, and the relative kinematics alone.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import make_env, time_per_call_us


def _settled_env(control_hz: float, settle_steps: int, seed: int):
    """The benchmarked env after ``settle_steps`` zero-action steps (in contact)."""
    env = make_env(control_hz)
    env.reset(seed=seed)
    action = np.zeros(6, np.float32)
    for _ in range(settle_steps):
        env.step(action)
    return env


def measure(
    calls: int, repeats: int, control_hz: float = 125, settle_steps: int = 300, seed: int = 0
) -> dict:
    """Median cost [µs] of one numpy-reference controller update (F/T wrench, relative state,
    eq. 14) and of its relative state alone, on a state in contact."""
    from dualarm_gym import controller as control
    from dualarm_gym import kinematics

    env = _settled_env(control_hz, settle_steps, seed)
    u = env.unwrapped
    m, d, cols = u.model, u.data, u.cols
    controller = control.RelativeController(m, cols, u.gains, u.mode, u.dt)
    target = u.task.target(u.task_state, u.time)

    def update():
        return controller.torque(d, target, control.tool_wrench(m, d, cols))

    tau = update()
    if np.shape(tau) != (cols.n,) or not np.all(np.isfinite(tau)):
        raise ValueError(f"the numpy update returned {tau!r}")
    result: dict = {"calls": calls, "repeats": repeats, "state": f"after {settle_steps} env steps"}
    result["total_us"] = time_per_call_us(update, calls, repeats)
    result["relative_state_us"] = time_per_call_us(
        lambda: kinematics.relative_state(m, d, cols, u.mode.wrench_transform), calls, repeats
    )
    env.close()
    return result


def measure_native(
    calls: int, repeats: int, control_hz: float = 125, settle_steps: int = 300, seed: int = 0
) -> dict:
    """Median cost [µs] of the compiled controller update and of its stages, on a state in contact;
    ``total_us`` is ``None`` (with the reason in ``errors``) where the env runs the numpy path."""
    env = _settled_env(control_hz, settle_steps, seed)
    u = env.unwrapped
    result: dict = {"calls": calls, "repeats": repeats, "state": f"after {settle_steps} env steps"}
    nat = getattr(u, "native", None)
    if nat is None:
        env.close()
        return {**result, "total_us": None, "stages_us": {}, "errors": {"native": "the env runs numpy"}}
    step = u._step_count
    tau = nat.update(step)
    if tau.shape != (14,) or not np.all(np.isfinite(tau)):
        raise ValueError(f"the compiled update returned {tau!r}")
    result["total_us"] = time_per_call_us(lambda: nat.update(step), calls, repeats)
    result["stages_us"] = {name: time_per_call_us(fn, calls, repeats) for name, fn in nat.parts(step).items()}
    result["errors"] = {}
    env.close()
    return result
