"""The controller update, ``tool_wrench`` + ``dual_arm_torque``, and a breakdown of its cost.

:func:`measure_native` times the update the environment runs by default, the compiled step's
(``env.unwrapped.native``), stage by stage through its C entry points; a call from Python to an
empty C function is timed too, as the interface's own cost. :func:`measure` times the numpy
reference path of :mod:`dualarm_gym.control`, where the env falls back without a C compiler.

For the numpy path, the total calls :mod:`dualarm_gym.control`'s functions by name on a state
in contact. The breakdown times equivalent sub-steps written here with the same MuJoCo calls and
numpy operations (the controller does not expose them one by one), so it shows where a
straightforward implementation spends its time; the difference between the total and the items'
sum is the rest (Python glue, allocations, and whatever the real implementation does
differently). An item whose inputs the installed version no longer provides is reported as
``None`` ("n/a") instead of failing.
"""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import mujoco
import numpy as np

from benchmarks.common import make_env, time_per_call_us

BREAKDOWN = (
    "tool_wrench",
    "mj_jacSite x2",
    "building J_R",
    "mj_solveM + Lambda factor",
    "hybrid law",
    "null-space projection",
)
ENV_GAINS = "paper"  # as common.ENV_KWARGS
ENV_JACOBIAN = "JR"


def _rot_error(r_des: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``0.5 Σ rᵢ × dᵢ`` as ``0.5 vee(D Rᵀ - R Dᵀ)`` (one 3×3 product)."""
    e = r_des @ r.T
    return 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])


def _settled_env(control_hz: float, settle_steps: int, seed: int):
    """The benchmarked env after ``settle_steps`` zero-action steps (in contact)."""
    env = make_env(control_hz)
    env.reset(seed=seed)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    for _ in range(settle_steps):
        env.step(action)
    return env


def _setup(control_hz: float, settle_steps: int, seed: int):
    """An env settled in contact, and the controller's inputs built from public names."""
    from dualarm_gym import control

    env = _settled_env(control_hz, settle_steps, seed)
    u = env.unwrapped
    m = u.model
    d = mujoco.MjData(m)
    mujoco.mj_copyData(d, m, u.data)  # the env's state after its step: kinematics and qM factor current
    ws = getattr(u, "ws", None)
    if ws is None:
        ws = control.Workspace(m)
    gains = control.make_gains(ENV_GAINS)
    mode = control.JacobianMode.parse(ENV_JACOBIAN)
    dt = float(getattr(u, "dt", 1.0 / control_hz))
    return env, control, m, d, ws, gains, mode, dt


def _target(control, m, d, ws, mode):
    """A target near the current state (the cost does not depend on its values)."""
    _, p_rel, r_rel, r_2 = control.relative_state(m, d, ws, mode)
    return control.Target(
        p_rel=p_rel + np.array([0.01, 0.0, 0.0]),
        r_rel=r_rel.copy(),
        v_rel=np.zeros(3),
        force=-5.0,
        p_null=d.site_xpos[ws.ref.ee_site].copy(),
        r_null=r_2.copy(),
    )


def _breakdown_items(
    control, m, d, ws, gains, mode, errors: dict[str, str]
) -> dict[str, Callable[[], object]]:
    """Zero-argument callables, one per breakdown item that could be built (the others go into
    ``errors``). Each is a lean version of its sub-step (preallocated buffers, MuJoCo's small-matrix
    routines), so the items are close to a lower bound and ``total - sum`` is the glue around them;
    an item's inputs are computed once, outside the timed call."""
    ref_site, tool_site = ws.ref.ee_site, ws.tool.ee_site
    ref_dofs, tool_dofs, dofs = ws.ref.dof_adr, ws.tool.dof_adr, ws.dofs
    rc = slice(int(ref_dofs[0]), int(ref_dofs[0]) + len(ref_dofs))
    tc = slice(int(tool_dofs[0]), int(tool_dofs[0]) + len(tool_dofs))
    nv = m.nv
    jac_world = np.zeros((4, 3, nv))  # reference linear, angular; tool linear, angular
    jac = np.zeros((6, 14))
    skew = np.zeros((3, 3))
    jac_rel_full = np.zeros((6, nv))
    minv_jt_full = np.zeros((6, nv))
    chol = np.zeros((6, 6))
    buf6 = np.zeros(6)
    fa = int(getattr(ws, "force_axis", 1))
    with_psi = getattr(mode, "value", mode) == "JR"

    def jac_sites():
        mujoco.mj_jacSite(m, d, jac_world[0], jac_world[1], ref_site)
        mujoco.mj_jacSite(m, d, jac_world[2], jac_world[3], tool_site)

    def build_jr():
        r_2 = d.site_xmat[ref_site].reshape(3, 3)
        r_2t = r_2.T
        rot = np.matmul(r_2t, jac_world)
        p_rel = r_2t @ (d.site_xpos[tool_site] - d.site_xpos[ref_site])
        r_rel = r_2t @ d.site_xmat[tool_site].reshape(3, 3)
        np.negative(rot[0][:, rc], out=jac[:3, :7])
        np.negative(rot[1][:, rc], out=jac[3:, :7])
        jac[:3, 7:] = rot[2][:, tc]
        jac[3:, 7:] = rot[3][:, tc]
        if with_psi:
            skew[0, 1], skew[0, 2], skew[1, 2] = -p_rel[2], p_rel[1], -p_rel[0]
            skew[1, 0], skew[2, 0], skew[2, 1] = p_rel[2], -p_rel[1], p_rel[0]
            jac[:3, :7] += skew @ rot[1][:, rc]
        return p_rel, r_rel, r_2

    jac_sites()
    p_rel, r_rel, r_2 = build_jr()

    def solve_lambda():
        # M⁻¹ Jᵀ for the 6 rows of J, then a Cholesky factor of Λ⁻¹ = J M⁻¹ Jᵀ (Λ applied by solves)
        jac_rel_full[:, dofs] = jac
        mujoco.mj_solveM(m, d, minv_jt_full, jac_rel_full)
        np.matmul(minv_jt_full[:, dofs], jac.T, out=chol)
        mujoco.mju_cholFactor(chol, 1e-10)

    solve_lambda()
    minv_jt = minv_jt_full[:, dofs]
    # The remaining inputs: the real target and wrench where the installed API provides them.
    try:
        target = _target(control, m, d, ws, mode)
    except Exception as exc:
        errors["target"] = f"{type(exc).__name__}: {exc}"
        target = SimpleNamespace(
            p_rel=p_rel.copy(),
            r_rel=r_rel.copy(),
            v_rel=np.zeros(3),
            force=-5.0,
            p_null=d.site_xpos[ref_site].copy(),
            r_null=r_2.copy(),
        )

    def hybrid_law_builder():
        wrench = control.tool_wrench(m, d, ws)
        kp = np.asarray(gains.kp, dtype=float)
        kd = np.asarray(gains.kd, dtype=float)
        kf = float(gains.kf)
        shaping = bool(getattr(gains, "inertia_shaping", False))
        kd_force = float(getattr(gains, "kd_force", 0.0))
        qvel = d.qvel

        def hybrid_law():
            twist = jac @ qvel[dofs]
            err = np.empty(6)
            err[:3] = target.p_rel - p_rel
            err[3:] = _rot_error(target.r_rel, r_rel)
            derr = -twist
            derr[:3] += target.v_rel
            f_cmd = kf * (target.force - wrench[fa])
            accel = kp * err + kd * derr
            if shaping:
                accel[fa] = -kd_force * twist[fa]
                mujoco.mju_cholSolve(buf6, chol, accel)
                cmd = buf6
                cmd[fa] += f_cmd
            else:
                cmd = accel
                cmd[fa] = f_cmd - kd_force * twist[fa]
            return jac.T @ cmd

        return hybrid_law

    def null_space_builder():
        null_kp = np.asarray(gains.null_kp, dtype=float)
        null_kd = np.asarray(gains.null_kd, dtype=float)
        qvel = d.qvel
        site_xpos = d.site_xpos

        def null_space():
            jref = jac_world[:2, :, rc].reshape(6, 7)
            v_ref = jref @ qvel[rc]
            f_null = np.empty(6)
            f_null[:3] = target.p_null - site_xpos[ref_site]
            f_null[3:] = _rot_error(target.r_null, r_2)
            f_null = null_kp * f_null - null_kd * v_ref
            tau0 = np.zeros(14)
            tau0[:7] = jref.T @ f_null
            mujoco.mju_cholSolve(buf6, chol, minv_jt @ tau0)
            return tau0 - jac.T @ buf6

        return null_space

    builders = {
        "tool_wrench": lambda: lambda: control.tool_wrench(m, d, ws),
        "mj_jacSite x2": lambda: jac_sites,
        "building J_R": lambda: build_jr,
        "mj_solveM + Lambda factor": lambda: solve_lambda,
        "hybrid law": hybrid_law_builder,
        "null-space projection": null_space_builder,
    }
    items: dict[str, Callable[[], object]] = {}
    for name, builder in builders.items():
        try:
            fn = builder()
            fn()
            items[name] = fn
        except Exception as exc:  # a name the installed version lacks: report n/a for this item
            errors[name] = f"{type(exc).__name__}: {exc}"
    return items


def measure(
    calls: int, repeats: int, control_hz: float = 125, settle_steps: int = 300, seed: int = 0
) -> dict:
    """Median cost [µs] of one controller update and of its sub-steps, on a state in contact."""
    env, control, m, d, ws, gains, mode, dt = _setup(control_hz, settle_steps, seed)
    result: dict = {"calls": calls, "repeats": repeats, "state": f"after {settle_steps} env steps"}
    errors: dict[str, str] = {}
    try:
        target = _target(control, m, d, ws, mode)
        scale_motion = np.ones(6)

        def update():
            wrench = control.tool_wrench(m, d, ws)
            return control.dual_arm_torque(m, d, ws, gains, mode, target, wrench, dt, scale_motion, 1.0)

        tau = update()
        if np.shape(tau) != (14,):
            raise ValueError(f"dual_arm_torque returned shape {np.shape(tau)}, expected (14,)")
        result["total_us"] = time_per_call_us(update, calls, repeats)
    except Exception as exc:  # the API under test may change while this script stays the same
        result["total_us"] = None
        errors["total"] = f"{type(exc).__name__}: {exc}"
    try:
        result["relative_state_us"] = time_per_call_us(
            lambda: control.relative_state(m, d, ws, mode), calls, repeats
        )
    except Exception as exc:
        result["relative_state_us"] = None
        errors["relative_state"] = f"{type(exc).__name__}: {exc}"

    breakdown: dict[str, float | None] = dict.fromkeys(BREAKDOWN)
    try:
        items = _breakdown_items(control, m, d, ws, gains, mode, errors)
    except Exception as exc:
        items = {}
        errors["breakdown"] = f"{type(exc).__name__}: {exc}"
    for name, fn in items.items():
        try:
            breakdown[name] = time_per_call_us(fn, calls, repeats)
        except Exception as exc:
            errors[name] = f"{type(exc).__name__}: {exc}"
    result["breakdown_us"] = breakdown
    known = [v for v in breakdown.values() if v is not None]
    result["breakdown_sum_us"] = sum(known) if known else None
    if result["total_us"] is not None and len(known) == len(BREAKDOWN):
        result["rest_us"] = result["total_us"] - result["breakdown_sum_us"]
    else:
        result["rest_us"] = None
    result["errors"] = errors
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
    t = u.time
    tau = nat.update(t)
    if tau.shape != (14,) or not np.all(np.isfinite(tau)):
        raise ValueError(f"the compiled update returned {tau!r}")
    result["total_us"] = time_per_call_us(lambda: nat.update(t), calls, repeats)
    result["stages_us"] = {name: time_per_call_us(fn, calls, repeats) for name, fn in nat.parts(t).items()}
    result["errors"] = {}
    env.close()
    return result
