"""The experiments' start configurations and trajectories."""

import math

import mujoco
import numpy as np
import pytest

from dualarm_gym import load_model
from dualarm_gym import tasks as T
from dualarm_gym.cli.info import summary
from dualarm_gym.model import arm_index


@pytest.mark.parametrize("name", sorted(n for n, t in T.TASKS.items() if not t.holds))  # the surface tasks
def test_start_configuration_is_reachable_and_at_the_surface(name):
    spec = T.get_task(name)
    model = load_model(spec.scene)
    data = mujoco.MjData(model)
    state = spec.initialize_episode(model, data)
    for side, q in ((spec.reference, spec.q_reference), (spec.tool, spec.q_tool)):
        idx = arm_index(model, side)
        lo, hi = model.jnt_range[[model.joint(n).id for n in idx.joint_names]].T
        assert np.all(np.array(q) > lo) and np.all(np.array(q) < hi)
    # the stylus starts approaching: at most 2 mm from its surface, not inside it
    tip = model.geom(f"{spec.tool}_tip").id
    dist = min(mujoco.mj_geomDistance(model, data, tip, g, 0.05, None) for g in state.surface_geoms)
    assert 0.0 <= dist < 0.002
    # the relative frame's y axis is the surface's outward normal
    normal = data.site_xmat[arm_index(model, spec.reference).ee_site].reshape(3, 3)[:, 1]
    expected = [0, 0, 1] if "table" in name else [0, -1, 0]
    np.testing.assert_allclose(normal, expected, atol=1e-3)
    if spec.grasp is not None:  # the gripper holds the handle: the weld is satisfied
        mujoco.mj_forward(model, data)
        eq_rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert eq_rows.any() and np.abs(data.efc_pos[eq_rows]).max() < 1e-9


def test_eq_15_trajectory():
    spec = T.get_task("table")
    assert spec.amplitude == 0.5 and spec.omega == pytest.approx(0.15 * math.pi)
    assert spec.phase_lag == pytest.approx(math.radians(10))
    ts = np.linspace(0, 2 * math.pi / spec.omega, 2001)
    z = np.array([spec.z_offset(t)[0] for t in ts])
    assert z.max() - z.min() == pytest.approx(2 * 2 * 0.5 * math.sin(math.radians(5)), rel=1e-4)
    h = 1e-6
    for t in (0.3, 2.0, 7.1):
        dz = (spec.z_offset(t + h)[0] - spec.z_offset(t - h)[0]) / (2 * h)
        assert spec.z_offset(t)[1] == pytest.approx(dz, rel=1e-6)


def test_force_ramps_in():
    spec = T.get_task("cabinet")
    model = load_model(spec.scene)
    data = mujoco.MjData(model)
    state = spec.initialize_episode(model, data)
    assert spec.target(state, 0.0).force == 0.0
    assert spec.target(state, 0.5).force == pytest.approx(-15.0)
    assert spec.target(state, 3.0).force == -30.0


def test_info_summary_prints_the_mounting():
    text = summary("table")
    assert "1R4" in text and "-7.3575  4.2479  4.905" in text


def test_info_summary_of_another_arm_pair_prints_its_own_limits():
    """``dualarm-info --robot ur5e``: six joints per arm, the UR5e's torque limits (150 N m at
    the shoulder and elbow, 28 N m at the wrist, its datasheet's), the same mounting."""
    text = summary("cabinet", "ur5e")
    assert text.startswith("robot 'ur5e', scene 'cabinet': nq=14")
    assert text.count("torque limits [Nm] [150. 150. 150.  28.  28.  28.]") == 2
    assert "-7.3575  4.2479  4.905" in text
