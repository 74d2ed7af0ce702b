"""J_RT of eq. (4) (arms on mobile bases) against finite differences; the mobile-base model."""

import mujoco
import numpy as np
import pytest
from helpers import fd_relative_twist, random_config

from dualarm_gym import DualArmError, kinematics, load_model
from dualarm_gym.model import arm_index, mobile_base_dofs

H = 1e-6
TOL = 1e-5
N = 7  # arm joints
BASE_SUFFIXES = ("x", "y", "yaw")


@pytest.fixture(scope="module")
def model():
    return load_model("mobile_table")


def _base_qpos(model, arm):
    return [model.jnt_qposadr[model.joint(f"{arm}_base_{s}").id] for s in BASE_SUFFIXES]


@pytest.mark.parametrize("reference", ["left", "right"])
def test_mobile_relative_jacobian_matches_finite_differences(model, reference):
    rng = np.random.default_rng(11)
    dofs = kinematics.relative_mobile_dofs(model, reference)
    assert dofs.shape == (20,)
    for _ in range(20):
        data = random_config(model, rng, mobile_bases=True)
        qdot = rng.normal(size=20)
        jac = kinematics.relative_jacobian_mobile(model, data, reference)
        assert jac.shape == (6, 20)
        twist_fd = fd_relative_twist(model, data, reference, dofs, qdot)
        assert np.abs(jac @ qdot - twist_fd).max() < TOL


@pytest.mark.parametrize("reference", ["left", "right"])
def test_every_column_matches_finite_differences(model, reference):
    """Column by column, so that errors in two blocks cannot cancel in a sum."""
    rng = np.random.default_rng(12)
    dofs = kinematics.relative_mobile_dofs(model, reference)
    for _ in range(3):
        data = random_config(model, rng, mobile_bases=True)
        jac = kinematics.relative_jacobian_mobile(model, data, reference)
        for k in range(20):
            twist_fd = fd_relative_twist(model, data, reference, dofs, np.eye(20)[k])
            assert np.abs(jac[:, k] - twist_fd).max() < TOL, (reference, k)


@pytest.mark.parametrize("reference", ["left", "right"])
def test_without_psi_is_psi_replaced_by_identity(model, reference):
    rng = np.random.default_rng(13)
    dofs = kinematics.relative_mobile_dofs(model, reference)
    psi_cols = np.r_[0 : 3 + N, 3 + N : 6 + N]  # reference base, reference arm, tool base
    for _ in range(5):
        data = random_config(model, rng, mobile_bases=True)
        jac = kinematics.relative_jacobian_mobile(model, data, reference, wrench_transform=True)
        jac_prime = kinematics.relative_jacobian_mobile(model, data, reference, wrench_transform=False)
        p_23, _ = kinematics.relative_pose(model, data, reference)
        psi = kinematics.wrench_transformation_matrix(p_23)
        np.testing.assert_allclose(jac[:, psi_cols], psi @ jac_prime[:, psi_cols], atol=1e-12)
        np.testing.assert_array_equal(jac[:, 6 + N :], jac_prime[:, 6 + N :])
        for block in (slice(0, 3), slice(3, 3 + N), slice(3 + N, 6 + N)):
            assert np.abs(jac[:, block] - jac_prime[:, block]).max() > 1e-3
        # Ψ matters: without it J'_RT q̇ is not the relative twist.
        qdot = rng.normal(size=20)
        twist_fd = fd_relative_twist(model, data, reference, dofs, qdot)
        assert np.abs(jac_prime @ qdot - twist_fd).max() > 1e-2


@pytest.mark.parametrize("reference", ["left", "right"])
def test_arm_columns_are_relative_jacobians(model, reference):
    rng = np.random.default_rng(14)
    arm_cols = np.r_[3 : 3 + N, 6 + N : 6 + 2 * N]
    for _ in range(5):
        data = random_config(model, rng, mobile_bases=True)
        for wrench_transform in (True, False):
            jac = kinematics.relative_jacobian_mobile(model, data, reference, wrench_transform)
            jac_r = kinematics.relative_jacobian(model, data, reference, wrench_transform)
            np.testing.assert_array_equal(jac[:, arm_cols], jac_r)
    names = kinematics.relative_jacobian_mobile_joints(model, reference)
    assert list(np.array(names)[arm_cols]) == list(kinematics.relative_jacobian_joints(model, reference))
    tool = "right" if reference == "left" else "left"
    assert names[:3] == tuple(f"{reference}_base_{s}" for s in BASE_SUFFIXES)
    assert names[3 + N : 6 + N] == tuple(f"{tool}_base_{s}" for s in BASE_SUFFIXES)
    dofs = kinematics.relative_mobile_dofs(model, reference)
    assert [model.jnt_dofadr[model.joint(n).id] for n in names] == list(dofs)


@pytest.mark.parametrize("reference", ["left", "right"])
def test_base_jacobian_is_the_base_twist_at_the_reference_end_effector(model, reference):
    rng = np.random.default_rng(15)
    data = random_config(model, rng, mobile_bases=True)
    p_2 = data.site_xpos[arm_index(model, reference).ee_site]
    for arm in ("left", "right"):
        jac_b = kinematics.base_jacobian(model, data, arm, reference)
        assert jac_b.shape == (6, 3)
        axis_point = data.xanchor[model.joint(f"{arm}_base_yaw").id]
        expected = np.zeros((6, 3))
        expected[0, 0] = expected[1, 1] = expected[5, 2] = 1.0
        expected[:3, 2] = np.cross([0.0, 0.0, 1.0], p_2 - axis_point)
        np.testing.assert_allclose(jac_b, expected, atol=1e-12)


def test_printed_signs_need_the_tool_base_twist_at_the_reference_end_effector(model):
    """With J_bB taken at the tool's own end-effector, eq. (4)'s +Ψ on J_bB is wrong (why the point
    in base_jacobian's definition matters)."""
    rng = np.random.default_rng(16)
    data = random_config(model, rng, mobile_bases=True)
    jac = kinematics.relative_jacobian_mobile(model, data, "left")
    tool = arm_index(model, "right")
    jac_at_tool = np.zeros((6, model.nv))
    mujoco.mj_jac(model, data, jac_at_tool[:3], jac_at_tool[3:], data.site_xpos[tool.ee_site], tool.base_body)
    jac_bb_at_p3 = jac_at_tool[:, mobile_base_dofs(model, "right")]
    p_23, _ = kinematics.relative_pose(model, data, "left")
    psi = kinematics.wrench_transformation_matrix(p_23)
    omega_20 = kinematics.rotation_block(data.site_xmat[arm_index(model, "left").ee_site].reshape(3, 3).T)
    tool_base = slice(3 + N, 6 + N)
    assert np.abs(psi @ omega_20 @ jac_bb_at_p3 - jac[:, tool_base]).max() > 1e-2
    np.testing.assert_allclose(omega_20 @ jac_bb_at_p3, jac[:, tool_base], atol=1e-12)


def test_arms_and_table_agree_with_the_fixed_model(model):
    """robot_mobile.xml copies robot.xml's arms and scene_mobile_table.xml the table: at zero base
    joints and any arm configuration every shared body, joint, geom, site, actuator and sensor is
    the same as in the fixed-base table scene."""
    fixed = load_model("table")
    rng = np.random.default_rng(17)
    d_fix, d_mob = mujoco.MjData(fixed), mujoco.MjData(model)
    for side in ("left", "right"):
        q = rng.uniform(
            fixed.jnt_range[arm_index(fixed, side).qpos_adr, 0] * 0.9,
            fixed.jnt_range[arm_index(fixed, side).qpos_adr, 1] * 0.9,
        )
        d_fix.qpos[arm_index(fixed, side).qpos_adr] = q
        d_mob.qpos[arm_index(model, side).qpos_adr] = q
    mujoco.mj_kinematics(fixed, d_fix)
    mujoco.mj_kinematics(model, d_mob)
    for b in range(fixed.nbody):  # the world body too: floor and table legs
        name = fixed.body(b).name
        mb = model.body(name).id
        np.testing.assert_allclose(d_mob.xpos[mb], d_fix.xpos[b], atol=1e-12, err_msg=name)
        np.testing.assert_allclose(d_mob.xmat[mb], d_fix.xmat[b], atol=1e-12, err_msg=name)
        if name != "torso":  # the torso's mass moved onto the platforms
            assert model.body_mass[mb] == fixed.body_mass[b], name
            np.testing.assert_array_equal(model.body_inertia[mb], fixed.body_inertia[b])
            if fixed.body_mass[b] > 0:
                np.testing.assert_allclose(d_mob.xipos[mb], d_fix.xipos[b], atol=1e-12, err_msg=name)
            fixed_geoms = [g for g in range(fixed.ngeom) if fixed.geom_bodyid[g] == b]
            mob_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == mb]
            assert len(fixed_geoms) == len(mob_geoms), name
            for gf, gm in zip(fixed_geoms, mob_geoms, strict=True):
                for attr in (
                    "geom_type",
                    "geom_size",
                    "geom_pos",
                    "geom_quat",
                    "geom_contype",
                    "geom_conaffinity",
                    "geom_friction",
                    "geom_solref",
                    "geom_solimp",
                ):
                    np.testing.assert_array_equal(getattr(model, attr)[gm], getattr(fixed, attr)[gf])
    for j in range(fixed.njnt):
        name = fixed.joint(j).name
        mj = model.joint(name).id
        for attr in ("jnt_type", "jnt_axis", "jnt_range", "jnt_limited"):
            np.testing.assert_array_equal(getattr(model, attr)[mj], getattr(fixed, attr)[j])
        for attr in ("dof_damping", "dof_armature", "dof_frictionloss"):
            np.testing.assert_array_equal(
                getattr(model, attr)[model.jnt_dofadr[mj]], getattr(fixed, attr)[fixed.jnt_dofadr[j]]
            )
    for a in range(fixed.nu):
        act = model.actuator(fixed.actuator(a).name)
        np.testing.assert_array_equal(act.ctrlrange, fixed.actuator(a).ctrlrange)
        assert model.joint(act.trnid[0]).name == fixed.joint(fixed.actuator(a).trnid[0]).name
    for s in range(fixed.nsensor):
        assert model.sensor(fixed.sensor(s).name).type == fixed.sensor(s).type
    for site in range(fixed.nsite):
        np.testing.assert_array_equal(model.site(fixed.site(site).name).pos, fixed.site(site).pos)
    np.testing.assert_array_equal(
        model.numeric("lwr_velocity_limits_deg").data, fixed.numeric("lwr_velocity_limits_deg").data
    )
    for opt in ("timestep", "integrator", "cone", "impratio"):
        assert getattr(model.opt, opt) == getattr(fixed.opt, opt)


def test_mobile_platforms(model):
    for arm in ("left", "right"):
        kinds = [model.joint(f"{arm}_base_{s}").type for s in BASE_SUFFIXES]
        assert list(kinds) == [
            mujoco.mjtJoint.mjJNT_SLIDE,
            mujoco.mjtJoint.mjJNT_SLIDE,
            mujoco.mjtJoint.mjJNT_HINGE,
        ]
        for s, axis, limit in zip(BASE_SUFFIXES, np.eye(3), (200, 200, 50), strict=True):
            jnt = model.joint(f"{arm}_base_{s}")
            np.testing.assert_array_equal(jnt.axis, axis)
            assert model.dof_damping[jnt.dofadr[0]] > 0
            act = model.actuator(f"{arm}_base_{s}_motor")
            assert act.trnid[0] == jnt.id
            np.testing.assert_array_equal(act.ctrlrange, [-limit, limit])
        assert model.body(f"{arm}_platform").mass[0] == pytest.approx(20.0)
        assert model.joint(f"{arm}_base_x").bodyid[0] == model.body(f"{arm}_base").parentid[0]
        # platform geoms are visual only
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == model.body(f"{arm}_platform").id:
                assert not model.geom_contype[g] and not model.geom_conaffinity[g]


def test_base_motors_drive_their_own_base():
    """Physics: a base motor moves its own joint, and nothing of the other base."""
    m = load_model("mobile_table")
    m.opt.gravity[:] = 0.0  # the arms would otherwise fall and shake the bases
    for arm, other, suffix, ctrl in (("left", "right", "x", 100.0), ("right", "left", "yaw", 20.0)):
        data = mujoco.MjData(m)
        data.actuator(f"{arm}_base_{suffix}_motor").ctrl = ctrl
        for _ in range(300):
            mujoco.mj_step(m, data)
        assert data.joint(f"{arm}_base_{suffix}").qpos[0] > 0.05
        np.testing.assert_array_equal(data.qpos[_base_qpos(m, other)], 0.0)


def test_bad_input_is_a_clear_error(model):
    data = mujoco.MjData(model)
    with pytest.raises(DualArmError, match=r"unknown arm 'middle'.*\['left', 'right'\]"):
        kinematics.relative_jacobian_mobile(model, data, reference="middle")
    with pytest.raises(DualArmError, match=r"unknown arm 'middle'.*\['left', 'right'\]"):
        kinematics.base_jacobian(model, data, "middle")
    with pytest.raises(DualArmError, match=r"unknown arm 'centre'.*\['left', 'right'\]"):
        kinematics.base_jacobian(model, data, "left", reference="centre")
    with pytest.raises(DualArmError, match=r"unknown arm 'middle'"):
        kinematics.relative_mobile_dofs(model, "middle")
    fixed = load_model("table")
    fixed_data = mujoco.MjData(fixed)
    no_base = r"no mobile base joints \['left_base_x', 'left_base_y', 'left_base_yaw'\].*'mobile_table'"
    with pytest.raises(DualArmError, match=no_base):
        kinematics.relative_jacobian_mobile(fixed, fixed_data)
    with pytest.raises(DualArmError, match=no_base):
        kinematics.base_jacobian(fixed, fixed_data, "left")
    with pytest.raises(DualArmError, match=no_base):
        kinematics.relative_jacobian_mobile_joints(fixed)
    with pytest.raises(DualArmError, match=r"no mobile base joints \['right_base_x'"):
        kinematics.relative_mobile_dofs(fixed, "right")
    with pytest.raises(DualArmError, match="another model"):
        kinematics.relative_jacobian_mobile(load_model("mobile_table"), data)
    with pytest.raises(DualArmError, match="another model"):
        kinematics.base_jacobian(fixed, data, "left")
