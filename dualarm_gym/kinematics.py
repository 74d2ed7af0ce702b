"""The modular relative Jacobian of a dual-arm (Jamisola et al., eqs. 1-6) as pure functions.

Frames (DESIGN.md): S1 is the reference arm's base, S2 its end-effector, S3 the tool
end-effector, S4 the tool arm's base. Twists and wrenches are ``[linear; angular]``;
``J_R q̇ = [²v₃; ²ω₃]``: the velocity of S3's origin relative to S2 and the angular velocity of
S3 relative to S2, both in S2 coordinates.

Every function takes ``(model, data, ...)`` and reads the kinematics already in ``data``
(``mj_kinematics`` and ``mj_comPos``, or ``mj_forward``, must have run for the current ``qpos``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from dualarm_gym.errors import DualArmError
from dualarm_gym.model import ArmIndex, arm_index, check_data, other_arm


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
        (6, 7) ``[linear; angular]`` Jacobian over that arm's joints j1..j7, in base coordinates.
    """
    check_data(model, data)
    idx = arm_index(model, arm)
    jac = _world_site_jacobian(model, data, idx.ee_site)[:, idx.dof_adr]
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


def relative_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    reference: str = "left",
    wrench_transform: bool = True,
) -> np.ndarray:
    """The modular relative Jacobian ``J_R`` of eq. (1), or ``J'_R`` without ``Ψ``.

    ``J_R = [-²Ψ₃ ²Ω₁ J_A, ²Ω₄ J_B]`` with ``J_A`` the reference arm's Jacobian in its base S1,
    ``J_B`` the tool arm's in its base S4, ``²Ω₁ = blockdiag(R_Aᵀ, R_Aᵀ)`` (eq. 5 prints ``²Ω₃``;
    see DESIGN.md) and ``²Ω₄ = blockdiag(R_Aᵀ ¹R₄, R_Aᵀ ¹R₄)``. With
    ``wrench_transform=False`` this is ``J'_R`` of the earlier literature (``²Ψ₃ = I``).

    Args:
        model: the dual-arm model.
        data: its data, kinematics up to date.
        reference: the reference arm, ``"left"`` or ``"right"``.
        wrench_transform: include ``²Ψ₃`` (``J_R``) or not (``J'_R``).

    Returns:
        (6, 14) Jacobian; columns are the reference arm's j1..j7, then the tool arm's j1..j7.
    """
    check_data(model, data)
    tool = other_arm(reference)
    jac_a = arm_jacobian(model, data, reference)  # in S1
    jac_b = arm_jacobian(model, data, tool)  # in S4
    p_a, r_a = ee_pose_in_base(model, data, reference)  # ¹p₂, ¹R₂
    _, r_1 = base_pose(model, data, reference)
    _, r_4 = base_pose(model, data, tool)
    r_14 = r_1.T @ r_4  # ¹R₄
    omega_21 = rotation_block(r_a.T)
    omega_24 = rotation_block(r_a.T @ r_14)
    if wrench_transform:
        p_23, _ = relative_pose(model, data, reference)
        left_block = -wrench_transformation_matrix(p_23) @ omega_21 @ jac_a
    else:
        left_block = -omega_21 @ jac_a
    return np.hstack([left_block, omega_24 @ jac_b])


def relative_jacobian_joints(model: mujoco.MjModel, reference: str = "left") -> tuple[str, ...]:
    """Joint names in the column order of :func:`relative_jacobian`."""
    return arm_index(model, reference).joint_names + arm_index(model, other_arm(reference)).joint_names


def relative_dofs(model: mujoco.MjModel, reference: str = "left") -> np.ndarray:
    """(14,) dof addresses in the column order of :func:`relative_jacobian`."""
    return np.concatenate(
        [arm_index(model, reference).dof_adr, arm_index(model, other_arm(reference)).dof_adr]
    )


def _base(data: mujoco.MjData, idx: ArmIndex) -> tuple[np.ndarray, np.ndarray]:
    return data.xpos[idx.base_body], data.xmat[idx.base_body].reshape(3, 3)


def _world_site_jacobian(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> np.ndarray:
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
