"""The modular relative Jacobian of a dual-arm (Jamisola et al., eqs. 1-6) as pure functions.

Frames (docs/design.md#frames): S1 is the reference arm's base, S2 its end-effector, S3 the tool
end-effector, S4 the tool arm's base. Twists and wrenches are ``[linear; angular]``;
``J_R q̇ = [²v₃; ²ω₃]``: the velocity of S3's origin relative to S2 and the angular velocity of
S3 relative to S2, both in S2 coordinates.

Every function takes ``(model, data, ...)`` and reads the kinematics already in ``data``
(``mj_kinematics`` and ``mj_comPos``, or ``mj_forward``, must have run for the current ``qpos``).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from dualarm_gym.errors import DualArmError
from dualarm_gym.model import (
    BASE_JOINT_SUFFIXES,
    ArmIndex,
    ArmIndices,
    arm_index,
    check_data,
    mobile_base_dofs,
    other_arm,
)


def skew(p: np.ndarray) -> np.ndarray:
    """The skew-symmetric matrix ``S(p)`` of eq. (3): ``S(p) @ x == np.cross(p, x)``.

    Args:
        p: (3,) vector.

    Returns:
        (3, 3) matrix.
    """
    p = _vector(p, 3, "p")
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def wrench_transformation_matrix(p_ref_to_tool: np.ndarray) -> np.ndarray:
    """The wrench transformation matrix ``²Ψ₃ = [[I, -S(²p₃)], [0, I]]`` of eq. (2).

    Args:
        p_ref_to_tool: (3,) position ``²p₃`` of the tool end-effector in the reference frame [m].

    Returns:
        (6, 6) matrix.
    """
    psi = np.eye(6)
    psi[:3, 3:] = -skew(p_ref_to_tool)
    return psi


def rotation_block(rot: np.ndarray) -> np.ndarray:
    """``Ω = blockdiag(R, R)`` of eq. (2), which rotates a ``[linear; angular]`` twist.

    Args:
        rot: (3, 3) rotation matrix.

    Returns:
        (6, 6) matrix.
    """
    rot = _matrix(rot, (3, 3), "rot")
    omega = np.zeros((6, 6))
    omega[:3, :3] = rot
    omega[3:, 3:] = rot
    return omega


def base_pose(model: mujoco.MjModel, data: mujoco.MjData, arm: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose ``(p, R)`` of an arm's base frame (S1 for the left arm, S4 for the right)."""
    check_data(model, data)
    idx = arm_index(model, arm)
    return data.xpos[idx.base_body].copy(), data.xmat[idx.base_body].reshape(3, 3).copy()


def ee_pose_in_base(model: mujoco.MjModel, data: mujoco.MjData, arm: str) -> tuple[np.ndarray, np.ndarray]:
    """Pose ``(p_A, R_A)`` of an arm's end-effector site in its own base frame."""
    check_data(model, data)
    idx = arm_index(model, arm)
    p_base, r_base = _base(data, idx)
    p_ee = data.site_xpos[idx.ee_site]
    r_ee = data.site_xmat[idx.ee_site].reshape(3, 3)
    return r_base.T @ (p_ee - p_base), r_base.T @ r_ee


def arm_jacobian(model: mujoco.MjModel, data: mujoco.MjData, arm: str) -> np.ndarray:
    """Geometric Jacobian of an arm's end-effector site in its own base frame.

    Args:
        model: the dual-arm model.
        data: its data, kinematics up to date.
        arm: ``"left"`` or ``"right"``.

    Returns:
        (6, n_joints) ``[linear; angular]`` Jacobian over that arm's joints (j1..j7 on the LWR),
        in base coordinates.
    """
    check_data(model, data)
    idx = arm_index(model, arm)
    jac = world_site_jacobian(model, data, idx.ee_site)[:, idx.dof_adr]
    r_base = data.xmat[idx.base_body].reshape(3, 3)
    return rotation_block(r_base.T) @ jac


def relative_pose(
    model: mujoco.MjModel, data: mujoco.MjData, reference: str = "left"
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of the tool end-effector (S3) in the reference end-effector frame (S2).

    Args:
        model: the dual-arm model.
        data: its data, kinematics up to date.
        reference: the arm whose end-effector is the reference frame, ``"left"`` or ``"right"``.

    Returns:
        ``(p, R)``: (3,) position ``²p₃`` [m] and (3, 3) rotation ``²R₃``.
    """
    check_data(model, data)
    ref = arm_index(model, reference)
    tool = arm_index(model, other_arm(reference))
    p_ref = data.site_xpos[ref.ee_site]
    r_ref = data.site_xmat[ref.ee_site].reshape(3, 3)
    p_tool = data.site_xpos[tool.ee_site]
    r_tool = data.site_xmat[tool.ee_site].reshape(3, 3)
    return r_ref.T @ (p_tool - p_ref), r_ref.T @ r_tool


@dataclasses.dataclass
class RelativeState:
    """The relative kinematics at one state (:func:`relative_state`).

    Attributes:
        jac_full: (6, nv) the relative Jacobian over all model dofs, model order.
        jac: (6, n) the same on the controlled columns (:attr:`~dualarm_gym.model.ArmIndices.dofs`).
        jac_ref: (6, nv) the reference end-effector's world Jacobian ``[J_A 0]`` (lin; ang).
        p_rel: (3,) ``²p₃`` [m]; r_rel: (3, 3) ``²R₃``.
        p_2: (3,) world position of S2 [m]; r_2: (3, 3) its world orientation.
    """

    jac_full: np.ndarray
    jac: np.ndarray
    jac_ref: np.ndarray
    p_rel: np.ndarray
    r_rel: np.ndarray
    p_2: np.ndarray
    r_2: np.ndarray


def relative_state(
    model: mujoco.MjModel, data: mujoco.MjData, arms: ArmIndices, wrench_transform: bool = True
) -> RelativeState:
    """The relative Jacobian (``J_R``, or ``J'_R`` without ``Ψ``) and the relative pose, from
    world-frame site Jacobians: the one implementation of ``J_R`` (eqs. 1 and 4), which
    :func:`relative_jacobian`, :func:`relative_jacobian_mobile` and the controller read.

    ``²Ω₁ J_A = blockdiag(R₂ᵀ) J_A,world`` and ``²Ω₄ J_B = blockdiag(R₂ᵀ) J_B,world`` for fixed
    bases, so this is eq. (1)'s block form (``tests/test_kinematics.py`` builds that form and
    compares). The two arms are separate kinematic chains, so ``J'_R`` over all of the model's
    dofs is simply ``blockdiag(R₂ᵀ) (J_B,world - J_A,world)``, and ``J_R`` adds ``S(²p₃) R₂ᵀ J_ω,A`` to the
    reference columns' linear rows (``-Ψ``).

    With mobile bases the world Jacobians carry the base columns too: the reference side's are
    taken at p₂ (``J_bA``), the tool side's at p₃ (``²Ψ₃ ²Ω₀ J_bB`` with ``J_bB`` at p₂, exactly
    eq. 4's block; without ``Ψ`` the tool-base columns are moved back to p₂).
    """
    jac_ref = world_site_jacobian(model, data, arms.ref.ee_site)
    jac_tool = world_site_jacobian(model, data, arms.tool.ee_site)
    r_2 = data.site_xmat[arms.ref.ee_site].reshape(3, 3).copy()
    p_2 = data.site_xpos[arms.ref.ee_site].copy()
    p_rel = r_2.T @ (data.site_xpos[arms.tool.ee_site] - p_2)
    r_rel = r_2.T @ data.site_xmat[arms.tool.ee_site].reshape(3, 3)
    diff = jac_tool - jac_ref
    full = np.vstack([r_2.T @ diff[:3], r_2.T @ diff[3:]])
    s = skew(p_rel)
    if wrench_transform:
        # -Ψ Ω J_A: the reference columns' linear rows lose S(²p₃) times their angular rows (the
        # reference base's columns too).
        rc = arms.ref_dofs
        full[:3, rc] -= s @ full[3:, rc]
    elif arms.mobile:
        # Without Ψ, eq. (4)'s tool-base block is ²Ω₀ J_bB with J_bB taken at p₂ (not p₃):
        # v(p₂) = v(p₃) + S(p₃ - p₂) ω.
        bc = arms.tool_base_dofs
        full[:3, bc] += s @ full[3:, bc]
    return RelativeState(full, full[:, arms.dofs], jac_ref, p_rel, r_rel, p_2, r_2)


def relative_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    reference: str = "left",
    wrench_transform: bool = True,
) -> np.ndarray:
    """The modular relative Jacobian ``J_R`` of eq. (1), or ``J'_R`` without ``Ψ``.

    ``J_R = [-²Ψ₃ ²Ω₁ J_A, ²Ω₄ J_B]`` with ``J_A`` the reference arm's Jacobian in its base S1,
    ``J_B`` the tool arm's in its base S4, ``²Ω₁ = blockdiag(R_Aᵀ, R_Aᵀ)`` (eq. 5 prints ``²Ω₃``;
    see docs/design.md#paper-errata) and ``²Ω₄ = blockdiag(R_Aᵀ ¹R₄, R_Aᵀ ¹R₄)``. With
    ``wrench_transform=False`` this is ``J'_R`` of the earlier literature (``²Ψ₃ = I``). Computed
    by :func:`relative_state` (from world-frame site Jacobians, the same matrix).

    Args:
        model: the dual-arm model.
        data: its data, kinematics up to date.
        reference: the reference arm, ``"left"`` or ``"right"``.
        wrench_transform: include ``²Ψ₃`` (``J_R``) or not (``J'_R``).

    Returns:
        (6, n) Jacobian; columns are the reference arm's joints, then the tool arm's (n = 14 on the LWR pair).
    """
    check_data(model, data)
    jac = relative_state(model, data, ArmIndices(model, reference), wrench_transform).jac_full
    return jac[:, relative_dofs(model, reference)]


def relative_jacobian_joints(model: mujoco.MjModel, reference: str = "left") -> tuple[str, ...]:
    """Joint names in the column order of :func:`relative_jacobian`."""
    return arm_index(model, reference).joint_names + arm_index(model, other_arm(reference)).joint_names


def relative_dofs(model: mujoco.MjModel, reference: str = "left") -> np.ndarray:
    """(n,) dof addresses in the column order of :func:`relative_jacobian`."""
    return np.concatenate(
        [arm_index(model, reference).dof_adr, arm_index(model, other_arm(reference)).dof_adr]
    )


def _base(data: mujoco.MjData, idx: ArmIndex) -> tuple[np.ndarray, np.ndarray]:
    return data.xpos[idx.base_body], data.xmat[idx.base_body].reshape(3, 3)


def world_site_jacobian(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> np.ndarray:
    """(6, nv) ``[linear; angular]`` Jacobian of ``site``'s origin over all model dofs, world frame."""
    jac = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
    return jac


def _vector(x, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (n,):
        raise DualArmError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def _matrix(x, shape: tuple[int, int], name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != shape:
        raise DualArmError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


# --- Mobile bases: the relative Jacobian J_RT of eq. (4) -------------------------------------------
#
# S0 is the world frame. In a model with mobile bases (``load_model("mobile_table")``) each arm base
# rides a holonomic platform with joints ``<arm>_base_x``, ``<arm>_base_y`` (slides along world x,
# y) and ``<arm>_base_yaw`` (hinge about world z), in that order, so S1 and S4 move.


def base_jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, arm: str, reference: str = "left"
) -> np.ndarray:
    """Jacobian ``J_bX`` of the mobile base under ``arm``, as eq. (4) needs it.

    Definition: ``J_bX q̇_bX = [v; ω]`` is the twist of base X's rigid motion (the motion that the
    base joints alone give the arm base and everything it carries), **taken at the point that is
    momentarily at the origin of the reference end-effector frame S2** (the ``reference`` arm's
    end-effector site, for the tool's base as well as the reference's), in world (S0) coordinates,
    ``[linear; angular]``. ``ω`` is the base's angular velocity; ``v`` is the velocity of that
    point as if it were fixed to the base.

    Why this point: with only base X moving at ``[v_c; ω]`` taken at a point ``c``, a point ``p``
    it carries moves at ``v_c + ω × (p - c)``, and the relative twist is
    ``²v₃ = ⁰R₂ᵀ (ṗ₃ - ṗ₂ - ω₂ × (p₃ - p₂))``, ``²ω₃ = ⁰R₂ᵀ (ω₃ - ω₂)``. Base A carries S2
    (``ṗ₂ = v_c + ω × (p₂ - c)``, ``ω₂ = ω``, S3 still), base B carries S3, so

    - base A: ``[²v₃; ²ω₃] = -[⁰R₂ᵀ (v_c + ω × (p₃ - c)); ⁰R₂ᵀ ω]``,
    - base B: ``[²v₃; ²ω₃] = +[⁰R₂ᵀ (v_c + ω × (p₃ - c)); ⁰R₂ᵀ ω]``,

    while ``²Ψ₃ ²Ω₀ [v_c; ω] = [⁰R₂ᵀ (v_c + ω × (p₃ - p₂)); ⁰R₂ᵀ ω]`` (because
    ``-S(²p₃) ⁰R₂ᵀ ω = ⁰R₂ᵀ (ω × (p₃ - p₂))``). Both base blocks of eq. (4),
    ``-²Ψ₃ ²Ω₀ J_bA`` and ``+²Ψ₃ ²Ω₀ J_bB``, are therefore exact, with the signs as printed, if and
    only if ``c = p₂`` for both bases. (Taking base B's twist at its own end-effector ``p₃``
    instead would give the block ``²Ω₀ J_bB`` without ``²Ψ₃``; with the printed ``²Ψ₃`` that choice
    is wrong by ``⁰R₂ᵀ ω × (p₃ - p₂)``.)

    The columns, for joints x, y, yaw: ``[e_x; 0]``, ``[e_y; 0]``, ``[e_z × (p₂ - a); e_z]`` with ``a``
    any point on the base's yaw axis.

    Args:
        model: a model with mobile bases (``load_model("mobile_table")``).
        data: its data, kinematics up to date (``mj_kinematics`` and ``mj_comPos``).
        arm: the arm whose base this is, ``"left"`` or ``"right"``.
        reference: the reference arm, whose end-effector origin is the point the twist is taken at.

    Returns:
        (6, 3) Jacobian over ``<arm>_base_x`` [m], ``<arm>_base_y`` [m], ``<arm>_base_yaw`` [rad],
        in world coordinates.
    """
    check_data(model, data)
    base_dofs = mobile_base_dofs(model, arm)
    ref = arm_index(model, reference)
    jac = np.zeros((6, model.nv))
    point = data.site_xpos[ref.ee_site].copy()
    # Any body carried by the base gives the base's motion in the base dofs' columns.
    mujoco.mj_jac(model, data, jac[:3], jac[3:], point, arm_index(model, arm).base_body)
    return jac[:, base_dofs]


def relative_jacobian_mobile(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    reference: str = "left",
    wrench_transform: bool = True,
) -> np.ndarray:
    """The relative Jacobian ``J_RT`` of eq. (4) for arms on mobile bases, or ``J'_RT`` without ``Ψ``.

    ``J_RT = [-²Ψ₃ ²Ω₀ J_bA, -²Ψ₃ ²Ω₁ J_A, ²Ψ₃ ²Ω₀ J_bB, ²Ω₄ J_B]`` with S0 the world frame,
    ``²Ω₀ = blockdiag(⁰R₂ᵀ, ⁰R₂ᵀ)``, ``J_bA``, ``J_bB`` from :func:`base_jacobian` (both base twists
    taken at the reference end-effector's origin: with that definition eq. (4) holds exactly with
    its printed signs), and the arm blocks those of :func:`relative_jacobian` (eq. 1), whose
    ``¹R₄``, ``R_A`` are read from the current, moving, base poses. ``J_RT q̇ = [²v₃; ²ω₃]`` as in
    eq. (1). With ``wrench_transform=False`` every ``²Ψ₃`` is replaced by ``I`` (the mobile analogue
    of ``J'_R``); it is then not the relative twist. Computed by :func:`relative_state`.

    Args:
        model: a model with mobile bases (``load_model("mobile_table")``).
        data: its data, kinematics up to date (``mj_kinematics`` and ``mj_comPos``).
        reference: the reference arm, ``"left"`` or ``"right"``.
        wrench_transform: include ``²Ψ₃`` (``J_RT``) or not (``J'_RT``).

    Returns:
        (6, 20) Jacobian; columns as :func:`relative_jacobian_mobile_joints`: the reference base
        (x, y, yaw), the reference arm's j1..j7, the tool base (x, y, yaw), the tool arm's j1..j7.
    """
    check_data(model, data)
    jac = relative_state(model, data, ArmIndices(model, reference), wrench_transform).jac_full
    return jac[:, relative_mobile_dofs(model, reference)]


def relative_jacobian_mobile_joints(model: mujoco.MjModel, reference: str = "left") -> tuple[str, ...]:
    """The 20 joint names in the column order of :func:`relative_jacobian_mobile`."""
    names: tuple[str, ...] = ()
    for arm in (reference, other_arm(reference)):
        mobile_base_dofs(model, arm)  # raises if the model has no mobile bases
        names += tuple(f"{arm}_base_{s}" for s in BASE_JOINT_SUFFIXES) + arm_index(model, arm).joint_names
    return names


def relative_mobile_dofs(model: mujoco.MjModel, reference: str = "left") -> np.ndarray:
    """(20,) dof addresses in the column order of :func:`relative_jacobian_mobile`."""
    return np.concatenate(
        [
            np.concatenate([mobile_base_dofs(model, arm), arm_index(model, arm).dof_adr])
            for arm in (reference, other_arm(reference))
        ]
    )
