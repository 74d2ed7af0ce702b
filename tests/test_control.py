"""Physics of the controller: null space, F/T reading vs MuJoCo's contacts, zero-order hold."""

import mujoco
import numpy as np
import pytest

from dualarm_gym import DualArmError, load_model
from dualarm_gym import controller as C
from dualarm_gym import tasks as T
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.kinematics import relative_state
from dualarm_gym.model import ArmIndices, arm_index
from dualarm_gym.robot import RobotConfig, RobotSide


def _free_config(model, rng):
    """A random configuration with the stylus clear of every surface (no contacts)."""
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    while True:
        data.qpos[:14] = rng.uniform(lo[:14], hi[:14]) * 0.8
        data.qvel[:14] = rng.normal(size=14) * 0.3
        mujoco.mj_forward(model, data)
        if data.ncon == 0:
            return data


@pytest.mark.parametrize("mode", list(C.JacobianMode))
@pytest.mark.parametrize("reference", ["left", "right"])
def test_dynamically_consistent_null_space_leaves_relative_task_undisturbed(mode, reference):
    model = load_model("table")
    rng = np.random.default_rng(3)
    for _ in range(5):
        data = _free_config(model, rng)
        ws = ArmIndices(model, reference)
        jac = relative_state(model, data, ws, mode.wrench_transform).jac
        proj = C.null_space_projector(model, data, ws, mode, "dynamic")
        tau0 = rng.normal(size=14) * 10

        def rel_accel(tau, data=data, ws=ws, jac=jac):
            data.ctrl[:] = 0
            data.ctrl[ws.actuators] = tau
            mujoco.mj_forward(model, data)
            return jac @ data.qacc[ws.dofs]

        base = rel_accel(np.zeros(14))
        disturbed = rel_accel(tau0) - base
        projected = rel_accel(proj @ tau0) - base
        assert np.linalg.norm(disturbed) > 1.0
        assert np.linalg.norm(projected) < 1e-8 * np.linalg.norm(disturbed) + 1e-9
        static = C.null_space_projector(model, data, ws, mode, "static")
        # eq. (14) as printed does change the relative acceleration (why we use the other one)
        assert np.linalg.norm(rel_accel(static @ tau0) - base) > 1e-3 * np.linalg.norm(disturbed)


@pytest.mark.parametrize("mode", list(C.JacobianMode))
def test_mobile_null_space_and_jacobian(mode):
    """J_RT (eq. 4) in the controller equals the library's, and its null space is undisturbing."""
    model = load_model("mobile_table")
    rng = np.random.default_rng(6)
    data = mujoco.MjData(model)
    for _ in range(3):
        data.qpos[:] = 0.0
        for side in ("left", "right"):
            idx = arm_index(model, side)
            data.qpos[idx.qpos_adr] = rng.uniform(-1.5, 1.5, 7)
            for s in ("x", "y", "yaw"):
                data.qpos[model.joint(f"{side}_base_{s}").qposadr[0]] = rng.uniform(-0.3, 0.3)
        data.qvel[:] = rng.normal(size=model.nv) * 0.2
        mujoco.mj_forward(model, data)
        ws = ArmIndices(model, "left")
        assert ws.mobile and ws.n == 20
        jac = relative_state(model, data, ws, mode.wrench_transform).jac
        proj = C.null_space_projector(model, data, ws, mode)
        tau0 = rng.normal(size=20) * 10
        accel = []
        for tau in (np.zeros(20), tau0, proj @ tau0):
            data.ctrl[:] = 0
            data.ctrl[ws.actuators] = tau
            mujoco.mj_forward(model, data)
            accel.append(jac @ data.qacc[ws.dofs])
        assert np.linalg.norm(accel[2] - accel[0]) < 1e-8 * np.linalg.norm(accel[1] - accel[0])


@pytest.mark.parametrize("robot_model", ["lwr", "panda", "iiwa", "ur5e", "iiwa_ur5e"])
@pytest.mark.parametrize("task", ["table", "cabinet"])
def test_ft_reading_agrees_with_mujoco_contact_forces(task, robot_model):
    """In steady contact, the gravity-compensated F/T normal force matches MuJoCo's contacts (5 %),
    on the LWR pair and on each other pair (docs/robots.md)."""
    env = DualArmEnv(
        task=task, gains="tuned", control_hz=1000, force_noise=0.0, episode_seconds=4, robot_model=robot_model
    )
    env.reset(seed=0)
    checked = 0
    for i in range(4000):
        _, _, _, trunc, info = env.step(np.zeros(6, np.float32))
        if i > 2000 and i % 50 == 0:
            assert info["in_contact"]
            truth = info["contact_normal_force"]
            assert abs(info["normal_force"] - truth) <= 0.05 * abs(truth)
            checked += 1
        if trunc:
            break
    assert checked > 10


def test_tool_wrench_at_rest_in_free_space_is_zero():
    """Hanging still (robot side compensating), the F/T reading minus the tool weight is ~0."""
    model = load_model("table")
    data = mujoco.MjData(model)
    T.get_task("table").initialize_episode(model, data)
    data.qpos[model.joint("right_j2").qposadr[0]] += 0.3  # lift the stylus off the table
    mujoco.mj_forward(model, data)
    ws = ArmIndices(model, "left")
    robot = RobotSide(model, ws, RobotConfig())  # the ideal robot side, holding a zero user torque
    for _ in range(300):
        mujoco.mj_step1(model, data)
        robot.apply(data, 0)
        mujoco.mj_step2(model, data)
    assert data.ncon == 0
    wrench = C.tool_wrench(model, data, ws)
    raw = data.sensordata[ws.tool.force_adr : ws.tool.force_adr + 3]
    assert np.linalg.norm(raw) == pytest.approx(np.linalg.norm(ws.weight), rel=1e-3)
    assert np.linalg.norm(ws.weight) == pytest.approx(model.body_subtreemass[ws.tool.tool_body] * 9.81)
    np.testing.assert_allclose(wrench, 0.0, atol=1e-3)


def test_torque_is_held_between_control_updates(monkeypatch):
    """On the numpy path, whose robot side can be watched; the compiled step equals it
    (test_zero_action_is_exactly_the_analytic_controller, tests/test_native.py)."""
    env = DualArmEnv(task="table", control_hz=125, backend="numpy")
    calls = []
    original = env.robot.apply
    ws = env.cols

    def recording(data, substep):
        original(data, substep)
        tau = env.robot.active
        calls.append(
            (tau.copy(), data.ctrl[ws.actuators] - data.qfrc_bias[ws.dofs], data.qfrc_bias[ws.dofs].copy())
        )

    monkeypatch.setattr(env.robot, "apply", recording)
    env.reset(seed=0)
    calls.clear()
    for _ in range(3):
        env.step(np.zeros(6, np.float32))
    assert len(calls) == 3 * 8
    for step in range(3):
        block = calls[step * 8 : (step + 1) * 8]
        for tau, user_part, _ in block:
            np.testing.assert_array_equal(tau, block[0][0])  # held (zero-order hold)
            np.testing.assert_allclose(user_part, tau, atol=1e-9)  # ctrl = τ_user + bias
        assert not np.allclose(block[0][2], block[-1][2])  # the bias is recomputed every physics step
    assert not np.array_equal(calls[0][0], calls[8][0])  # a new update each control period


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_zero_action_is_exactly_the_analytic_controller(backend):
    """The env under the zero action is the controller loop written out: bit for bit on the numpy
    path, to rounding (another order of summation) through the compiled step."""
    env = DualArmEnv(
        task="table",
        control_hz=125,
        gains="paper",
        force_noise=0.0,
        friction_range=(0.3, 0.3),
        backend=backend,
    )
    env.reset(seed=5)
    for _ in range(100):
        env.step(np.zeros(6, np.float32))
    qpos_env = env.data.qpos.copy()

    spec = T.get_task("table")
    model = load_model("table")
    model.geom_friction[[model.geom("right_tip").id, model.geom("table_top").id], 0] = 0.3
    data = mujoco.MjData(model)
    state = spec.initialize_episode(model, data)
    ws = ArmIndices(model, "left")
    robot = RobotSide(model, ws, RobotConfig())
    robot.apply(data, 0)
    mujoco.mj_forward(model, data)
    dt = 0.008
    controller = C.RelativeController(model, ws, C.make_gains("paper"), C.JacobianMode.JR, dt)
    for k in range(100):
        target = spec.target(state, k * dt)
        for j in range(8):
            if j > 0 or k == 0:
                mujoco.mj_step1(model, data)
            if j == 0:
                robot.command(data, controller.torque(data, target, C.tool_wrench(model, data, ws)))
            robot.apply(data, j)
            mujoco.mj_step2(model, data)
        mujoco.mj_step1(model, data)
    if backend == "numpy":
        np.testing.assert_array_equal(qpos_env, data.qpos)
    else:
        np.testing.assert_allclose(qpos_env, data.qpos, rtol=0, atol=1e-10)


def test_control_rate_must_divide_physics_rate():
    model = load_model("table")
    assert [C.substeps_per_control(model, hz) for hz in C.CONTROL_RATES_HZ] == [8, 4, 2, 1]
    with pytest.raises(DualArmError, match=r"control_hz=300.*1000 Hz.*allowed"):
        C.substeps_per_control(model, 300)
    with pytest.raises(DualArmError, match="positive"):
        C.substeps_per_control(model, -125)


def test_gains_presets_and_validation():
    assert C.make_gains("paper").kp[:3] == (200.0, 200.0, 200.0)
    assert C.make_gains("paper").kp[3:] == (100.0, 100.0, 100.0)
    assert C.make_gains("paper").kf == 0.2
    with pytest.raises(
        DualArmError, match=r"unknown gains preset 'fast'.*\['adaptive', 'indirect', 'paper', 'tuned'\]"
    ):
        C.make_gains("fast")
    with pytest.raises(DualArmError, match="kp"):
        C.Gains(kp=(1.0,) * 5, kd=(0.0,) * 6, kf=0.1)
    with pytest.raises(DualArmError, match="kf"):
        C.Gains(kp=(1.0,) * 6, kd=(0.0,) * 6, kf=float("nan"))
    with pytest.raises(DualArmError, match=r"unknown jacobian 'J'.*\['JR', 'JR_prime'\]"):
        C.JacobianMode.parse("J")
