"""The relative Jacobians against finite differences of the relative pose, and the mounting."""

import mujoco
import numpy as np
import pytest
from helpers import fd_relative_twist, random_config, rot_y, rot_z

from dualarm_gym import DualArmError, kinematics, load_model
from dualarm_gym.model import ArmIndices, arm_index

H = 1e-6


@pytest.fixture(scope="module")
def model():
    return load_model("table")


@pytest.mark.parametrize("reference", ["left", "right"])
def test_relative_jacobian_matches_finite_differences(model, reference):
    rng = np.random.default_rng(7)
    dofs = kinematics.relative_dofs(model, reference)
    for _ in range(20):
        data = random_config(model, rng)
        qdot = rng.normal(size=14)
        jac = kinematics.relative_jacobian(model, data, reference)
        assert jac.shape == (6, 14)
        twist_fd = fd_relative_twist(model, data, reference, dofs, qdot)
        np.testing.assert_array_less(np.abs(jac @ qdot - twist_fd).max(), 1e-5)


@pytest.mark.parametrize("reference", ["left", "right"])
def test_jr_prime_is_not_the_relative_twist(model, reference):
    """J'_R misses the S(p) ω_A term: it disagrees with finite differences (the paper's point)."""
    rng = np.random.default_rng(8)
    dofs = kinematics.relative_dofs(model, reference)
    data = random_config(model, rng)
    qdot = rng.normal(size=14)
    jac_prime = kinematics.relative_jacobian(model, data, reference, wrench_transform=False)
    twist_fd = fd_relative_twist(model, data, reference, dofs, qdot)
    assert np.abs(jac_prime @ qdot - twist_fd).max() > 1e-2


@pytest.mark.parametrize("reference", ["left", "right"])
def test_jr_and_jr_prime_differ_by_psi_in_reference_columns(model, reference):
    rng = np.random.default_rng(9)
    for _ in range(5):
        data = random_config(model, rng)
        jac = kinematics.relative_jacobian(model, data, reference, wrench_transform=True)
        jac_prime = kinematics.relative_jacobian(model, data, reference, wrench_transform=False)
        p_23, _ = kinematics.relative_pose(model, data, reference)
        psi = kinematics.wrench_transformation_matrix(p_23)
        np.testing.assert_array_equal(jac[:, 7:], jac_prime[:, 7:])
        np.testing.assert_allclose(jac[:, :7], psi @ jac_prime[:, :7], atol=1e-12)
        assert np.abs(jac[:, :7] - jac_prime[:, :7]).max() > 1e-3


def test_arm_jacobian_matches_finite_differences_in_base_frame(model):
    rng = np.random.default_rng(10)
    for side in ("left", "right"):
        data = random_config(model, rng)
        idx = arm_index(model, side)
        jac = kinematics.arm_jacobian(model, data, side)
        qdot = rng.normal(size=7)
        ps = []
        for sign in (1, -1):
            d2 = mujoco.MjData(model)
            d2.qpos[:] = data.qpos
            d2.qpos[idx.qpos_adr] += sign * H * qdot
            mujoco.mj_kinematics(model, d2)
            ps.append(kinematics.ee_pose_in_base(model, d2, side)[0])
        np.testing.assert_array_less(np.abs(jac[:3] @ qdot - (ps[0] - ps[1]) / (2 * H)).max(), 1e-5)


def test_skew_psi_omega():
    p = np.array([0.1, -0.2, 0.3])
    x = np.array([1.0, 2.0, -0.5])
    np.testing.assert_allclose(kinematics.skew(p) @ x, np.cross(p, x))
    psi = kinematics.wrench_transformation_matrix(p)
    f, m = np.array([1.0, 0, 2]), np.array([0.0, 1, 0])
    # Ψᵀ [f; m] = [f; m + p × f]
    np.testing.assert_allclose(psi.T @ np.r_[f, m], np.r_[f, m + np.cross(p, f)])
    r = rot_z(30) @ rot_y(20)
    om = kinematics.rotation_block(r)
    np.testing.assert_allclose(om[:3, :3], r)
    np.testing.assert_allclose(om[3:, 3:], r)
    assert not om[:3, 3:].any() and not om[3:, :3].any()


def _eq1_block_form(model, data, reference, wrench_transform):
    """``[-²Ψ₃ ²Ω₁ J_A, ²Ω₄ J_B]`` of eq. (1) as printed, from each arm's Jacobian in its base."""
    tool = "right" if reference == "left" else "left"
    jac_a = kinematics.arm_jacobian(model, data, reference)  # in S1
    jac_b = kinematics.arm_jacobian(model, data, tool)  # in S4
    _, r_a = kinematics.ee_pose_in_base(model, data, reference)  # ¹R₂
    _, r_1 = kinematics.base_pose(model, data, reference)
    _, r_4 = kinematics.base_pose(model, data, tool)
    omega_21 = kinematics.rotation_block(r_a.T)
    omega_24 = kinematics.rotation_block(r_a.T @ r_1.T @ r_4)
    p_23, _ = kinematics.relative_pose(model, data, reference)
    psi = kinematics.wrench_transformation_matrix(p_23) if wrench_transform else np.eye(6)
    return np.hstack([-psi @ omega_21 @ jac_a, omega_24 @ jac_b])


@pytest.mark.parametrize("scene", ["table", "cabinet"])
@pytest.mark.parametrize("reference", ["left", "right"])
def test_relative_jacobian_is_the_block_form_of_eq_1(scene, reference):
    """The one J_R implementation (world-frame site Jacobians, :func:`kinematics.relative_state`)
    equals eq. (1)'s block form, with and without Ψ, and its relative pose is
    :func:`kinematics.relative_pose`."""
    model = load_model(scene)
    rng = np.random.default_rng(4)
    for _ in range(3):
        data = random_config(model, rng)
        for wrench_transform in (True, False):
            jac = kinematics.relative_jacobian(model, data, reference, wrench_transform)
            block_form = _eq1_block_form(model, data, reference, wrench_transform)
            np.testing.assert_allclose(jac, block_form, atol=1e-12)
        rel = kinematics.relative_state(model, data, ArmIndices(model, reference))
        p_lib, r_lib = kinematics.relative_pose(model, data, reference)
        np.testing.assert_allclose(rel.p_rel, p_lib, atol=1e-12)
        np.testing.assert_allclose(rel.r_rel, r_lib, atol=1e-12)


@pytest.mark.parametrize("scene", ["table", "cabinet", "mobile_table"])  # mobile: at zero base joints
def test_mounting_reproduces_eqs_7_to_10(scene):
    model = load_model(scene)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    p_1, r_1 = kinematics.base_pose(model, data, "left")
    p_4, r_4 = kinematics.base_pose(model, data, "right")
    r_14 = rot_z(-30) @ rot_y(-120) @ rot_z(150)
    p_14 = rot_z(-30) @ rot_y(-150) @ np.array([0, 0, 0.22])
    np.testing.assert_allclose(r_1.T @ r_4, r_14, atol=1e-9)
    np.testing.assert_allclose(r_1.T @ (p_4 - p_1), p_14, atol=1e-9)
    g = -model.opt.gravity
    np.testing.assert_allclose(g, [0, 0, 9.81])
    np.testing.assert_allclose(r_1.T @ g, [-7.36, 4.25, 4.91], atol=0.01)
    np.testing.assert_allclose(r_4.T @ g, [-7.36, -4.25, 4.91], atol=0.01)


def test_bad_input_is_a_clear_error(model):
    data = mujoco.MjData(model)
    with pytest.raises(DualArmError, match=r"unknown arm 'middle'.*\['left', 'right'\]"):
        kinematics.relative_jacobian(model, data, reference="middle")
    other = load_model("table")
    with pytest.raises(DualArmError, match="another model"):
        kinematics.relative_pose(other, data)
    with pytest.raises(DualArmError, match=r"shape \(3,\)"):
        kinematics.skew(np.zeros(4))
    with pytest.raises(DualArmError, match=r"shape \(3, 3\)"):
        kinematics.rotation_block(np.eye(4))
    with pytest.raises(DualArmError, match=r"unknown scene 'kitchen'.*'cabinet'.*'table'"):
        load_model("kitchen")
