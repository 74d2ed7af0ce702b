"""The FRI robot side: each effect against a closed form, on the path a user runs.

Every env-path test runs on both backends; the compiled step is also held to the numpy
reference over whole FRI episodes (tests/test_native.py).
"""

import copy
import dataclasses
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import recorded
from helpers import TASK_REFERENCE, data_at, measured_step, torques_at_one_moving_state

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import kinematics
from dualarm_gym.controller import GAIN_PRESETS
from dualarm_gym.model import ArmIndices
from dualarm_gym.robot import LWR_FRICTION, ROBOT_PRESETS, RobotConfig, RobotSide

BACKENDS = ("native", "numpy")
REF = TASK_REFERENCE["table"]
PAPER_KP = np.array([200.0, 200.0, 200.0, 100.0, 100.0, 100.0])  # the paper's law, written out
PAPER_KF = 0.2
NO_NULL = dataclasses.replace(GAIN_PRESETS["paper"], null_kp=(0.0,) * 6, null_kd=(0.0,) * 6)


def _env(backend, robot, gains=NO_NULL, **kwargs):
    kwargs.setdefault("force_noise", 0.0)
    kwargs.setdefault("control_hz", 1000)
    return gym.make("DualArmTable-v0", gains=gains, backend=backend, robot=robot, **kwargs)


_step = measured_step


def _paper_torque(model, data, obs):
    """``J_Rᵀ F_R`` of the paper's law from an observation, at ``data``'s state (nv,)."""
    obs = obs.astype(float)
    wrench = PAPER_KP * obs[0:6]
    wrench[1] = PAPER_KF * (obs[18] - obs[13])
    tau = np.zeros(model.nv)
    tau[kinematics.relative_dofs(model, REF)] = (
        kinematics.relative_jacobian(model, data, REF, True).T @ wrench
    )
    return tau


def test_presets_and_settings():
    assert RobotConfig.parse("ideal") == RobotConfig() and RobotConfig().ideal
    fri = RobotConfig.parse("fri")
    assert not fri.ideal and fri.delay_cycles == 1 and fri.cartesian_damping == 0.7
    assert RobotConfig.parse({"delay_cycles": 1}) == RobotConfig(delay_cycles=1)
    valid = r"\['fri', 'fri_tare', 'ideal'\]"
    with pytest.raises(dualarm_gym.DualArmError, match=r"unknown robot 'kuka'.*" + valid):
        gym.make("DualArmTable-v0", robot="kuka")
    with pytest.raises(dualarm_gym.DualArmError, match=r"unknown robot settings \['latency'\]"):
        gym.make("DualArmTable-v0", robot={"latency": 1})
    with pytest.raises(dualarm_gym.DualArmError, match="robot.delay_cycles must be at most 4"):
        RobotConfig(delay_cycles=5)
    assert ROBOT_PRESETS["fri"].cartesian_stiffness == (2000.0, 200.0)


@pytest.mark.recorded
@pytest.mark.parametrize("backend", BACKENDS)
def test_ideal_robot_reproduces_the_episodes_recorded_before_the_fri_robot_side(backend):
    """``robot="ideal"`` (the default) gives the episodes of the code before the FRI robot side
    (tests/data/ideal_episodes.npz, recorded at commit b2e3718 on an Intel Xeon by
    tests/data/record_ideal_episodes.py), to the cross-CPU drift measured by
    scripts/cross_cpu_drift.py (tests/recorded.py) through the compiled step, and to rounding on
    the numpy reference (rewritten plainly since). Bit-for-bit repetition on one machine is
    ``test_env.py``'s determinism test."""
    golden = np.load(recorded.IDEAL_EPISODES)
    atol, rtol = (
        (recorded.IDEAL_ATOL, recorded.IDEAL_RTOL)
        if backend == "native"
        else (recorded.IDEAL_NUMPY_ATOL, recorded.IDEAL_NUMPY_RTOL)
    )
    for task in recorded.IDEAL_ENV_IDS:
        got = recorded.ideal_episode(task, backend)
        np.testing.assert_allclose(got, golden[task], rtol=rtol, atol=atol, err_msg=task)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_command_takes_effect_exactly_one_cycle_later(backend):
    """With ``delay_cycles=1`` the torque applied in step k+1 is the paper's law at the state and
    observation of step k (and the robot only holds the arm in step 0); without the delay it is
    the law of step k+1's own state."""
    for delay in (0, 1):
        env = _env(backend, {"delay_cycles": delay})
        obs, _ = env.reset(seed=3)
        u = env.unwrapped
        u.data.qvel[:] = np.random.default_rng(1).normal(size=14) * 0.2  # a moving state
        mujoco.mj_forward(u.model, u.data)
        obs = u._native.obs.copy() if u.native is not None else u._observation_numpy()
        previous = None
        for k in range(40):
            new_obs, tau, before = _step(env)
            law_now = _paper_torque(u.model, before, obs)
            expected = law_now if delay == 0 else (np.zeros(u.model.nv) if k == 0 else previous)
            np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-4 * (1 + np.abs(expected).max()))
            if delay == 1 and k > 0:
                assert np.abs(tau - law_now).max() > 1e-3  # the lag is visible
            previous, obs = law_now, new_obs


def test_jitter_switches_the_command_within_the_cycle():
    """A command queued with jitter j replaces the previous one at physics step j of its cycle."""
    model = dualarm_gym.load_model("table")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cols = ArmIndices(model, "left")
    robot = RobotSide(model, cols, RobotConfig(delay_cycles=1))
    robot.reset(None, data)
    first, second = np.full(14, 1.0), np.full(14, 2.0)
    robot.command(data, first, 0)
    robot.command(data, second, 3)  # `first` takes effect from substep 3 of this cycle
    applied = []
    for k in range(8):
        robot.apply(data, k)
        applied.append(data.ctrl[cols.actuators] - data.qfrc_bias[cols.dofs])
    np.testing.assert_allclose(applied[:3], 0.0, atol=1e-12)  # still the command before `first`
    np.testing.assert_allclose(applied[3:], 1.0, atol=1e-12)


def test_ft_filter_step_response_matches_its_cutoff():
    """The sensor's first-order filter: a unit step reaches 1 - (1 - α)^n after n physics steps,
    α = 1 - exp(-2π f_c Δt), i.e. 1 - e⁻¹ (63.2 %) after the time constant 1 / (2π f_c)."""
    model = dualarm_gym.load_model("table")
    data = mujoco.MjData(model)
    cols = ArmIndices(model, "left")
    cutoff = 25.0
    robot = RobotSide(model, cols, RobotConfig(ft_cutoff_hz=cutoff))
    robot.start_sensor(data)  # all zeros
    adr = cols.tool.force_adr
    data.sensordata[adr] = 1.0
    response = []
    for _ in range(100):
        robot.sense(data)
        response.append(robot.ft_reading(data)[0])
    n = np.arange(1, 101)
    alpha = 1 - math.exp(-2 * math.pi * cutoff * model.opt.timestep)
    np.testing.assert_allclose(response, 1 - (1 - alpha) ** n, rtol=1e-12)
    tau_steps = 1 / (2 * math.pi * cutoff) / model.opt.timestep  # 6.4 steps
    assert np.interp(tau_steps, n, response) == pytest.approx(1 - math.exp(-1), abs=0.01)
    assert robot.ft_reading(data)[1] == 0.0  # per channel


@pytest.mark.parametrize("backend", BACKENDS)
def test_ft_bias_is_a_random_walk_of_the_documented_rate(backend):
    """With the force law off (the reading does not steer the arm), the reading of an env with
    bias drift minus a drift-free twin's, after k readings, has standard deviation
    ``ft_drift sqrt(k Δt)`` on the forces and 0.05 m times it on the moments."""
    gains = dataclasses.replace(NO_NULL, kf=0.0)
    drift, steps = 2.0, 30
    diffs = []
    for seed in range(150):
        pair = []
        for robot in ({"ft_drift": drift}, "ideal"):
            env = _env(backend, robot, gains=gains, control_hz=125)
            env.reset(seed=seed)
            for _ in range(steps):
                obs, *_ = env.step(np.zeros(6, np.float32))
            pair.append(obs[12:18].astype(float))
        diffs.append(pair[0] - pair[1])
    expected = drift * math.sqrt((steps + 1) * 0.008)  # the reset reading is a step too
    std = np.std(diffs, axis=0)
    np.testing.assert_allclose(std[:3], expected, rtol=0.2)
    np.testing.assert_allclose(std[3:], 0.05 * expected, rtol=0.2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_cartesian_damping_produces_minus_d_xdot(backend):
    """At one moving state, the torque the Cartesian damping adds on each arm is ``Jᵀ F`` with
    ``F = -D ẋ``, ``D = diag(2 ξ sqrt(k_i Λ_ii))``, ``Λ = (J M_arm⁻¹ Jᵀ)⁻¹``, ``J`` at the
    arm's tool-centre point in its own frame, from MuJoCo's mass matrix and site Jacobian."""
    qvel = np.random.default_rng(2).normal(size=14) * 0.3
    envs = [_env(backend, robot) for robot in ({"cartesian_damping": 0.7}, "ideal")]
    taus, before = torques_at_one_moving_state(envs, qvel, seed=0)
    model = envs[-1].unwrapped.model  # the model `before` was made with
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, before, mass)
    delta = taus[0] - taus[1]
    k = np.array([2000.0] * 3 + [200.0] * 3)
    for arm in ("left", "right"):
        idx = dualarm_gym.model.arm_index(model, arm)
        dofs = idx.dof_adr
        jac = np.zeros((6, model.nv))
        mujoco.mj_jacSite(model, before, jac[:3], jac[3:], idx.ee_site)
        r = before.site_xmat[idx.ee_site].reshape(3, 3)
        jac = np.vstack([r.T @ jac[:3, dofs], r.T @ jac[3:, dofs]])
        lam = np.linalg.inv(jac @ np.linalg.inv(mass[np.ix_(dofs, dofs)]) @ jac.T)
        force = (
            -2 * 0.7 * np.sqrt(k * np.diag(lam)) * (jac @ qvel[dofs - dofs[0] + (0 if arm == "left" else 7)])
        )
        np.testing.assert_allclose(delta[dofs], jac.T @ force, rtol=1e-6, atol=1e-9)
        assert np.abs(force).max() > 1.0  # it acts


def _free_model():
    """The table model with the LWR's friction and no gravity, from the start pose."""
    env = gym.make("DualArmTable-v0", robot={"friction_scale": 1.0})
    model = copy.deepcopy(env.unwrapped.model)
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    env.unwrapped.task.initialize_episode(model, data)
    return model, data


@pytest.mark.parametrize("joint", [1, 6])
def test_joint_friction_holds_below_breakaway_and_slips_above(joint):
    """A constant torque on one joint (no gravity), 0.5 s: at 90 % of its breakaway torque the
    joint holds (MuJoCo's friction constraint is soft, so it creeps by under 2 mrad); at 150 % it
    slips, more than ten times as far."""
    model, data = _free_model()
    cols = ArmIndices(model, "left")
    robot = RobotSide(model, cols, RobotConfig(friction_scale=1.0))
    dof = cols.ref.dof_adr[joint]
    act = cols.ref.actuator_ids[joint]
    breakaway = LWR_FRICTION["breakaway"][joint]
    assert model.dof_frictionloss[dof] == pytest.approx(breakaway)
    moved = {}
    for share in (0.9, 1.5):
        d = copy.deepcopy(data)
        for _ in range(500):
            mujoco.mj_step1(model, d)
            robot.apply(d, 0)  # zero user torque: compensation (zero here) plus friction's term
            d.ctrl[act] += share * breakaway
            mujoco.mj_step2(model, d)
        qadr = model.jnt_qposadr[model.dof_jntid[dof]]
        moved[share] = abs(d.qpos[qadr] - data.qpos[qadr])
    assert moved[0.9] < 2e-3 and moved[1.5] > 10 * moved[0.9], moved


def test_stribeck_term_turns_breakaway_into_coulomb_friction_in_motion():
    model, data = _free_model()
    cols = ArmIndices(model, "left")
    robot = RobotSide(model, cols, RobotConfig(friction_scale=1.0))
    for v, expected in ((0.0, 0.0), (1e-4, 0.0), (1.0, None)):
        data.qvel[:] = 0.0
        data.qvel[cols.ref.dof_adr[0]] = v
        term = robot._stribeck(data)[0]
        drop = LWR_FRICTION["breakaway"][0] - LWR_FRICTION["coulomb"][0]
        if expected is None:
            assert term == pytest.approx(drop)  # the net friction in motion is the Coulomb level
        else:
            assert abs(term) < 1e-4 * drop


@pytest.mark.parametrize("backend", BACKENDS)
def test_gravity_compensation_uses_the_robots_own_model(backend):
    """With a model error the robot compensates with its own model: at the start state the
    applied torque of the first step, less the user torque, is ``rne(model with the drawn mass
    and COM errors) - rne(true model)`` for the errors the reset reports."""
    robot = {"model_error": 0.05, "com_error": 0.01}
    env = _env(backend, robot, gains=dataclasses.replace(NO_NULL, kp=(0.0,) * 6, kf=0.0))
    _, info = env.reset(seed=4)
    u = env.unwrapped
    mass_error, com_error = info["robot_mass_error"], info["robot_com_error"]
    assert np.abs(mass_error).max() <= 0.05 and np.abs(com_error).max() <= 0.01 and np.any(mass_error)
    _, tau, before = _step(env)  # the user torque is zero: all gains are zero
    model = u.model
    truth = copy.deepcopy(model)
    bodies = u.robot.model_bodies
    wrong = copy.deepcopy(model)
    wrong.body_mass[bodies] = truth.body_mass[bodies] * (1 + mass_error)
    wrong.body_ipos[bodies] = truth.body_ipos[bodies] + com_error
    expected = np.zeros(model.nv)
    for m, sign in ((wrong, 1.0), (truth, -1.0)):
        d = data_at(m, before.qpos, before.qvel)
        bias = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, bias)
        expected += sign * bias
    dofs = kinematics.relative_dofs(model, REF)
    np.testing.assert_allclose(tau[dofs], expected[dofs], rtol=1e-6, atol=1e-9)
    assert np.abs(expected[dofs]).max() > 0.1  # a real error of the gravity compensation
