"""Behaviour on the path a user runs, against expectations computed independently of the env.

Every test here builds the env with ``gym.make`` and reads only what a user can read: the
observation, ``info``, and MuJoCo's own ``model`` / ``data``. The applied torque is MuJoCo's
``qfrc_actuator`` less the bias forces of the state the step started from
(:func:`helpers.applied_user_torque`); the truth it is held to is a closed form from the paper's
law, the ``kinematics`` library, MuJoCo's mass matrix or MuJoCo's contact forces. Each test was
seen to fail under a deliberate breakage of each backend (``docs/testing.md``).
"""

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import TASK_REFERENCE, data_at, measured_step, torques_at_one_moving_state

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import kinematics
from dualarm_gym.controller import GAIN_PRESETS

BACKENDS = ("native", "numpy")
REF = TASK_REFERENCE["table"]

# The paper's law as the README states it, written out here rather than read from the presets:
# F_R = K e on the motion axes (200 N/m, 100 Nm/rad), 0.2 (F_des - F) on the force axis y_R.
PAPER_KP = np.array([200.0, 200.0, 200.0, 100.0, 100.0, 100.0])
PAPER_KF = 0.2
FORCE_AXIS = 1  # y_R
# action entry -> relative axis it scales (entries 0..4: x, z, rx, ry, rz; entry 5: force)
ACTION_AXIS = (0, 2, 3, 4, 5, 1)

# The paper preset with the null-space law switched off: the applied torque is then J_Rᵀ F_R alone.
NO_NULL = dataclasses.replace(GAIN_PRESETS["paper"], null_kp=(0.0,) * 6, null_kd=(0.0,) * 6)


def _env(backend, gains=NO_NULL, jacobian="JR", **kwargs):
    """The table task at 1 kHz control (one physics step per env step), noise off."""
    kwargs.setdefault("force_noise", 0.0)
    return gym.make(
        "DualArmTable-v0", control_hz=1000, gains=gains, jacobian=jacobian, backend=backend, **kwargs
    )


_step = measured_step


def _wrench_from_torque(model, data, tau, jr=True):
    """``F_R`` with ``J_Rᵀ F_R = τ`` (least squares through the library's Jacobian); the torque
    must lie in the range of ``J_Rᵀ`` (no null-space part)."""
    jac = kinematics.relative_jacobian(model, data, REF, jr)
    tau_cols = tau[kinematics.relative_dofs(model, REF)]
    wrench = np.linalg.lstsq(jac.T, tau_cols, rcond=None)[0]
    np.testing.assert_allclose(jac.T @ wrench, tau_cols, rtol=0, atol=1e-9 * (1 + np.abs(tau_cols).max()))
    return wrench


def _paper_law(obs):
    """The paper's ``F_R`` from an observation: pose error obs[0:6], measured force obs[13] (y_R),
    desired force obs[18]."""
    obs = obs.astype(float)
    wrench = PAPER_KP * obs[0:6]
    wrench[FORCE_AXIS] = PAPER_KF * (obs[18] - obs[12 + FORCE_AXIS])
    return wrench


def _close(actual, expected, rel=1e-5):
    """Equal to float32 rounding of the observation the expectation is computed from."""
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * (1e-3 + np.abs(expected).max()))


@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_null_space_torque_causes_no_relative_acceleration(backend, jacobian):
    """Δτ between the env with and without the null-space law, at one state, satisfies
    ``J_R M⁻¹ Δτ = 0`` (M from ``mj_fullM``) and is not zero."""
    with_null = _env(backend, gains="paper", jacobian=jacobian)
    without = _env(backend, gains=NO_NULL, jacobian=jacobian)
    # At the start pose the null-space error is zero: give both the same joint velocities, so the
    # null-space damping acts (the same perturbation in both envs: one state).
    qvel = np.random.default_rng(0).normal(size=14) * 0.3
    taus, before = torques_at_one_moving_state((with_null, without), qvel, seed=2)
    delta = taus[0] - taus[1]
    model = without.unwrapped.model  # the model `before` was made with
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, before, mass)
    minv_delta = np.linalg.solve(mass, delta)
    jac = kinematics.relative_jacobian(model, before, REF, jacobian == "JR")
    rel_accel = jac @ minv_delta[kinematics.relative_dofs(model, REF)]
    assert np.linalg.norm(delta) > 1.0  # the null-space law acts
    assert np.linalg.norm(rel_accel) <= 1e-8 * np.linalg.norm(jac, 2) * np.linalg.norm(minv_delta)


@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_static_null_space_is_eq_14_as_printed(backend, jacobian):
    """With ``null_space="static"`` the null-space torque Δτ is ``(I - J_Rᵀ J_R⁺ᵀ) τ₀``: it lies
    in the kernel of ``J_R`` (no relative force, ``J_R⁺ᵀ Δτ = 0``) and, unlike the default, it does
    accelerate the relative task (``J_R M⁻¹ Δτ ≠ 0``)."""
    qvel = np.random.default_rng(0).normal(size=14) * 0.3
    envs = [_env(backend, gains=g, jacobian=jacobian, null_space="static") for g in ("paper", NO_NULL)]
    taus, before = torques_at_one_moving_state(envs, qvel, seed=2)
    model = envs[-1].unwrapped.model  # the model `before` was made with
    dofs = kinematics.relative_dofs(model, REF)
    delta = (taus[0] - taus[1])[dofs]
    jac = kinematics.relative_jacobian(model, before, REF, jacobian == "JR")
    assert np.linalg.norm(delta) > 1.0
    assert np.linalg.norm(np.linalg.pinv(jac).T @ delta) <= 1e-9 * np.linalg.norm(delta)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, before, mass)
    full = np.zeros(model.nv)
    full[dofs] = delta
    rel_accel = jac @ np.linalg.solve(mass, full)[dofs]
    assert np.linalg.norm(rel_accel) > 1e-3 * np.linalg.norm(jac, 2) * np.linalg.norm(
        np.linalg.solve(mass, full)
    )


def test_null_space_choice_is_checked():
    with pytest.raises(dualarm_gym.DualArmError, match=r"unknown null_space 'pinv'.*\['dynamic', 'static'\]"):
        gym.make("DualArmTable-v0", null_space="pinv")


@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_action_applies_the_paper_law(backend, jacobian):
    """Under the zero action the applied torque is ``J_Rᵀ F_R`` with the paper's ``F_R`` computed
    from the observation, at every state of a 0.6 s episode."""
    env = _env(backend, jacobian=jacobian)
    obs, _ = env.reset(seed=1)
    checked = 0
    for k in range(600):
        new_obs, tau, before = _step(env)
        if k % 20 == 0 or k == 599:
            wrench = _wrench_from_torque(env.unwrapped.model, before, tau, jacobian == "JR")
            _close(wrench, _paper_law(obs))
            checked += 1
        obs = new_obs
    assert checked == 31
    assert abs(obs[18]) > 1.0 and abs(obs[13]) > 0.5  # the force axis was exercised


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_action_entry_scales_exactly_its_axis(backend):
    """Entry i of the action multiplies ``F_R`` on its own axis by ``2**(2 a)`` (4 at +1, 1/4 at
    -1) and leaves the other five axes as the zero action has them, at the same state."""
    settle = 300

    def wrench_after(action):
        env = _env(backend)
        env.reset(seed=4)
        for _ in range(settle):
            obs, *_ = env.step(np.zeros(6, np.float32))
        _, tau, before = _step(env, action)
        return _wrench_from_torque(env.unwrapped.model, before, tau), obs

    base, obs = wrench_after(np.zeros(6))
    _close(base, _paper_law(obs))
    assert np.all(np.abs(base) > 1e-3)  # every axis carries a command to scale
    for entry, axis in enumerate(ACTION_AXIS):
        for a in (1.0, -1.0):
            action = np.zeros(6)
            action[entry] = a
            wrench, _ = wrench_after(action)
            expected = base.copy()
            expected[axis] *= 2.0 ** (2 * a)
            np.testing.assert_allclose(
                wrench, expected, rtol=1e-9, atol=1e-12, err_msg=f"entry {entry}, a={a}"
            )


def _episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        rows.append(np.append(obs, np.float32(reward)))
        if terminated or truncated:
            break
    return np.concatenate(rows)


@pytest.mark.parametrize("first", ["partial", "full"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_second_episode_equals_a_fresh_env(backend, first):
    """With the integrating ``tuned`` gains and sensor noise, episode 2 of an env (after a partial
    or a full episode 1) is, step for step, the episode of a fresh env with the same seed."""
    kwargs = dict(task="table", gains="tuned", control_hz=125, episode_seconds=0.4, backend=backend)
    actions = np.random.default_rng(9).uniform(-1, 1, (50, 6)).astype(np.float32)
    used = gym.make("DualArmTable-v0", **kwargs)
    _episode(used, 11, actions[:20] if first == "partial" else actions[::-1])
    again = _episode(used, 5, actions)
    fresh = _episode(gym.make("DualArmTable-v0", **kwargs), 5, actions)
    assert len(fresh) == 51 * 50 + 50  # a whole episode: reset observation + 50 (obs, reward)
    np.testing.assert_array_equal(again, fresh)


@pytest.mark.parametrize("backend", BACKENDS)
def test_jr_prime_switch_changes_the_torque_by_psi_alone(backend):
    """At one state, ``τ(J_R) - τ(J'_R) = ((Ψ - I) J'_R on the reference columns)ᵀ F_R``: the
    switch removes exactly the wrench transformation matrix and nothing else."""
    out = {}
    for jacobian in ("JR", "JR_prime"):
        env = _env(backend, jacobian=jacobian)
        obs, _ = env.reset(seed=0)
        out[jacobian] = (obs,) + _step(env)[1:] + (env.unwrapped.model,)
    (obs_jr, tau_jr, before, model), (obs_p, tau_p, before_p, _) = out["JR"], out["JR_prime"]
    np.testing.assert_array_equal(before.qpos, before_p.qpos)  # one state
    np.testing.assert_array_equal(obs_jr[12:19], obs_p[12:19])
    jac_p = kinematics.relative_jacobian(model, before, REF, False)
    p_rel, _ = kinematics.relative_pose(model, before, REF)
    psi = kinematics.wrench_transformation_matrix(p_rel)
    jac_diff = np.zeros_like(jac_p)
    jac_diff[:, :7] = (psi - np.eye(6)) @ jac_p[:, :7]  # columns: the reference arm's j1..j7 first
    np.testing.assert_allclose(
        kinematics.relative_jacobian(model, before, REF, True) - jac_p, jac_diff, atol=1e-12
    )
    wrench = _paper_law(obs_jr)
    assert np.linalg.norm(wrench[:3]) > 1.0
    delta = (tau_jr - tau_p)[kinematics.relative_dofs(model, REF)]
    assert np.linalg.norm(delta) > 0.1
    _close(delta, jac_diff.T @ wrench)


def _contact_wrench_about(model, data, site, tool_geom, surface_geom):
    """Force [N] and moment [Nm] about ``site`` that ``tool_geom`` exerts on ``surface_geom``, from
    MuJoCo's contacts (``mj_contactForce``: the force on geom2 from geom1 in the contact frame)."""
    force, moment, buf = np.zeros(3), np.zeros(3), np.zeros(6)
    for i in range(data.ncon):
        con = data.contact[i]
        if {con.geom1, con.geom2} != {tool_geom, surface_geom}:
            continue
        sign = 1.0 if con.geom1 == tool_geom else -1.0
        mujoco.mj_contactForce(model, data, i, buf)
        frame = con.frame.reshape(3, 3)
        f = sign * frame.T @ buf[:3]
        force += f
        moment += np.cross(con.pos - data.site_xpos[site], f) + sign * frame.T @ buf[3:]
    return force, moment


@pytest.mark.parametrize("backend", BACKENDS)
def test_tool_moment_is_the_moment_of_mujoco_contact_forces(backend):
    """In steady sliding contact, obs[12:18] (the tool's wrench about the tool end-effector, in
    S2) equals the wrench of MuJoCo's contact forces about the tool end-effector site, rotated into
    the reference end-effector frame, within 3 %."""
    env = gym.make("DualArmTable-v0", force_noise=0.0, episode_seconds=4, backend=backend)
    model = env.unwrapped.model
    tool_ee, ref_ee = model.site("right_ee").id, model.site("left_ee").id
    tip, top = model.geom("right_tip").id, model.geom("table_top").id
    env.reset(seed=0)
    checked = 0
    for k in range(500):
        obs, *_ = env.step(np.zeros(6, np.float32))
        if k >= 250 and k % 25 == 0:  # after 2 s
            data = mujoco.MjData(model)
            mujoco.mj_copyData(data, model, env.unwrapped.data)
            mujoco.mj_forward(model, data)  # contact forces current at this state
            force, moment = _contact_wrench_about(model, data, tool_ee, tip, top)
            r_2 = data.site_xmat[ref_ee].reshape(3, 3)
            force, moment = r_2.T @ force, r_2.T @ moment
            assert force[FORCE_AXIS] < -15.0  # pressing
            assert np.linalg.norm(moment) > 0.05  # a real lever: friction at the tip's rim
            assert np.linalg.norm(obs[12:15] - force) <= 0.03 * np.linalg.norm(force)
            assert np.linalg.norm(obs[15:18] - moment) <= 0.03 * np.linalg.norm(moment)
            checked += 1
    assert checked == 10


# The tuned preset as the README states it, written out here: inertia shaping
# F_R = Λ_R (K_p e + K_d ė) on the motion axes (400 s⁻², 40 s⁻¹); on y_R the force law
# F_des + 0.5 e_F + 8 ∫e_F and 30 s⁻¹ damping (Λ_R times -30 v_y).
TUNED_KP, TUNED_KD = 400.0, 40.0
TUNED_KF, TUNED_KI = 0.5, 8.0


def _lambda_inv(model, data, jacobian="JR"):
    """``Λ_R⁻¹ = J_R M⁻¹ J_Rᵀ`` from the library's Jacobian and MuJoCo's mass matrix."""
    jac = kinematics.relative_jacobian(model, data, REF, jacobian == "JR")
    dofs = kinematics.relative_dofs(model, REF)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    return jac @ np.linalg.inv(mass)[np.ix_(dofs, dofs)] @ jac.T


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_action_scales_stiffness_and_damping_at_a_constant_damping_ratio(backend):
    """With inertia shaping, action entry 0 at +1 turns ``K_p e + K_d ė`` on x into
    ``4 K_p e + 2 K_d ė`` (the stiffness by 2**(2a), the damping by its square root): from the
    applied torques of two envs at one moving state, ``Λ_R⁻¹ ΔF_R`` is that change alone."""
    gains = dataclasses.replace(GAIN_PRESETS["tuned"], null_kp=(0.0,) * 6, null_kd=(0.0,) * 6)
    qvel = np.random.default_rng(3).normal(size=14) * 0.3
    wrenches = []
    for entry0 in (0.0, 1.0):
        env = _env(backend, gains=gains)
        obs, _ = env.reset(seed=2)
        u = env.unwrapped
        u.data.qvel[:] = qvel
        mujoco.mj_forward(u.model, u.data)
        model, state = u.model, data_at(u.model, u.data.qpos, u.data.qvel)
        twist = (
            kinematics.relative_jacobian(model, state, REF, True) @ qvel[kinematics.relative_dofs(model, REF)]
        )
        _, tau, before = _step(env, [entry0, 0, 0, 0, 0, 0])
        wrenches.append(_wrench_from_torque(model, before, tau))
    delta_accel = _lambda_inv(model, before) @ (wrenches[1] - wrenches[0])  # Λ⁻¹ ΔF_R
    e_x, v_x = float(obs[0]), float(twist[0])  # the x error and its rate (-v_x: no x feedforward)
    expected = np.zeros(6)
    expected[0] = (4 - 1) * TUNED_KP * e_x + (2 - 1) * TUNED_KD * (-v_x)
    assert abs(TUNED_KD * v_x) > 10 * abs(TUNED_KP * e_x)  # the damping term dominates: it is tested
    np.testing.assert_allclose(delta_accel, expected, rtol=0, atol=1e-6 * abs(expected[0]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_tuned_force_law_is_feedforward_plus_pi(backend):
    """With the motion and damping gains of the tuned preset zeroed, the applied torque is
    ``J_Rᵀ F_R`` with ``F_R = (F_des + 0.5 e_F + 8 ∫e_F dt) y_R``, the integral kept in the test."""
    gains = dataclasses.replace(
        GAIN_PRESETS["tuned"],
        kp=(0.0,) * 6,
        kd=(0.0,) * 6,
        kd_force=0.0,
        null_kp=(0.0,) * 6,
        null_kd=(0.0,) * 6,
    )
    env = _env(backend, gains=gains)
    obs, _ = env.reset(seed=1)
    integral, dt = 0.0, 0.001
    for k in range(300):
        e_force = float(obs[18]) - float(obs[12 + FORCE_AXIS])
        integral += TUNED_KI * e_force * dt
        new_obs, tau, before = _step(env)
        if k % 30 == 0:
            expected = np.zeros(6)
            expected[FORCE_AXIS] = float(obs[18]) + TUNED_KF * e_force + integral
            _close(_wrench_from_torque(env.unwrapped.model, before, tau), expected, rel=1e-4)
        obs = new_obs
    assert abs(float(obs[18])) > 5.0 and integral != 0.0  # the ramp and the integral were exercised


@pytest.mark.parametrize("backend", BACKENDS)
def test_reward_is_the_documented_closed_form(backend):
    """Each reward term from ``info`` and the action: force ``-w min(((F_des - F)/20 N)², 4)``,
    motion ``-w min((‖(e_x, e_z)‖ / 0.02 m)², 4)``, action ``-w ‖a‖²``, with named weights."""
    weights = {"force": 1.5, "motion": 4.0, "action": 0.25}
    env = gym.make("DualArmTable-v0", reward_weights=weights, backend=backend, episode_seconds=2.0)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        action = rng.uniform(-1.2, 1.2, 6).astype(np.float32)
        _, reward, _, _, info = env.step(action)
        clipped = np.clip(action.astype(float), -1, 1)
        ef = (info["desired_force"] - info["normal_force"]) / 20.0
        em = np.hypot(info["rel_pos_error"][0], info["rel_pos_error"][2]) / 0.02
        expected = {
            "reward_force": -1.5 * min(ef**2, 4.0),
            "reward_motion": -4.0 * min(em**2, 4.0),
            "reward_action": -0.25 * float(clipped @ clipped),
        }
        for key, value in expected.items():
            assert info[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        assert reward == pytest.approx(sum(expected.values()), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sensor_noise_has_the_documented_spread(backend):
    """The reset observation's wrench minus the noise-free wrench at the same state, over many
    seeds: standard deviation ``force_noise`` on the forces, 0.05 m times it on the moments."""
    noisy = gym.make("DualArmTable-v0", force_noise=0.5, backend=backend)
    clean = gym.make("DualArmTable-v0", force_noise=0.0, backend=backend)
    diffs = []
    for seed in range(300):
        a, _ = noisy.reset(seed=seed)
        b, _ = clean.reset(seed=seed)
        np.testing.assert_array_equal(a[:12], b[:12])  # one state
        diffs.append(a[12:18].astype(float) - b[12:18])
    std = np.std(diffs, axis=0)
    np.testing.assert_allclose(std[:3], 0.5, rtol=0.15)
    np.testing.assert_allclose(std[3:], 0.025, rtol=0.15)
    assert np.abs(np.mean(diffs, axis=0)[:3]).max() < 0.1  # unbiased


@pytest.mark.parametrize("backend", BACKENDS)
def test_mobile_bases_are_held_at_their_start_pose(backend):
    """Through ``J_RT`` the bases are columns of the relative task; the null space holds them at
    their start pose: over 4 s of eq. (15) motion they stay within 2 cm / 0.02 rad, while without
    the base hold (base gains zero) they wander several times further."""
    base_joints = [f"{s}_base_{a}" for s in ("left", "right") for a in ("x", "y", "yaw")]

    def excursion(gains):
        env = gym.make(
            "DualArmMobileTable-v0", gains=gains, backend=backend, force_noise=0.0, episode_seconds=4.0
        )
        env.reset(seed=0)
        model, data = env.unwrapped.model, env.unwrapped.data
        adr = [model.joint(j).qposadr[0] for j in base_joints]
        start = data.qpos[adr].copy()
        worst = np.zeros(len(adr))
        truncated = False
        while not truncated:
            *_, truncated, info = env.step(np.zeros(6, np.float32))
            assert not info["diverged"]
            worst = np.maximum(worst, np.abs(data.qpos[adr] - start))
        return worst

    held = excursion("paper")
    free = excursion(dataclasses.replace(GAIN_PRESETS["paper"], base_kp=(0.0,) * 3, base_kd=(0.0,) * 3))
    assert held.max() < 0.02, held
    assert free.max() > 4 * held.max(), (free, held)


# -- the other action spaces (action_mode), on the same applied torque --------------------------

# entry names of the VICES-style action, in order, written out here rather than read from layout
IMPEDANCE_ENTRIES = (
    *(f"stiffness_{a}" for a in ("x", "z", "rx", "ry", "rz")),
    *(f"damping_{a}" for a in ("x", "z", "rx", "ry", "rz")),
    "force_p",
    "force_i",
    "force_damping",
    *(f"target_{a}" for a in ("x", "z", "rx", "ry", "rz")),
    "force_target",
)
MOTION = (0, 2, 3, 4, 5)  # relative axes x, z, rx, ry, rz
TARGET_M, TARGET_RAD, FORCE_FRACTION, TABLE_FORCE = 0.02, 0.05, 0.25, 20.0  # the documented scales


def _wrench_after_settling(backend, action, gains=NO_NULL, mode="gains", settle=300, qvel=None):
    """``(F_R, obs, twist - target rate, state)`` of one step with ``action`` after ``settle``
    zero-action steps (the same state for every action); ``qvel``, if given, replaces the joint
    velocities before that step."""
    env = _env(backend, gains=gains, action_mode=mode)
    env.reset(seed=4)
    n = env.action_space.shape[0]
    obs = None
    for _ in range(settle):
        obs, *_ = env.step(np.zeros(n, np.float32))
    u = env.unwrapped
    if qvel is not None:
        u.data.qvel[:] = qvel
        mujoco.mj_forward(u.model, u.data)
        obs = u._native.obs.copy() if u._native is not None else u._observation_numpy()
    state = data_at(u.model, u.data.qpos, u.data.qvel)
    twist = (
        kinematics.relative_jacobian(u.model, state, REF, True)
        @ u.data.qvel[kinematics.relative_dofs(u.model, REF)]
    )
    # the rate error: the task's trajectory velocity (z only) less the twist
    twist[:3] -= u.task.target(u.task_state, u.time).v_rel
    _, tau, before = _step(env, np.asarray(action, np.float32))
    return _wrench_from_torque(u.model, before, tau), obs, twist, before


@pytest.mark.parametrize("mode", ["impedance", "delta_pose"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_every_action_mode_is_the_analytic_law_at_zero(backend, mode):
    """The zero action of each action space applies exactly the torque of the gains residual's
    zero action (the analytic controller), with the tuned preset and its null space on."""
    env = gym.make("DualArmTable-v0", action_mode=mode)
    assert env.action_space.shape == ({"impedance": (19,), "delta_pose": (6,)}[mode])
    kinds = []
    for m in ("gains", mode):
        e = gym.make("DualArmTable-v0", gains="tuned", backend=backend, action_mode=m, force_noise=0.0)
        taus, _ = torques_at_one_moving_state([e], np.random.default_rng(1).normal(size=14) * 0.2, 3)
        kinds.append(taus[0])
    np.testing.assert_array_equal(kinds[0], kinds[1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_delta_pose_shifts_the_target_and_the_set_point_by_the_documented_scales(backend):
    """Under the paper's law, ``target_<axis> = a`` shifts that axis's error by 0.02 m or 0.05 rad
    times ``a`` and ``force_target = a`` the desired force by ``0.25 · 20 N · a``: ``F_R`` from the
    observation with those shifts, and nothing else changed."""
    for entry, axis in enumerate((*MOTION, FORCE_AXIS)):
        for a in (1.0, -0.5):
            action = np.zeros(6)
            action[entry] = a
            wrench, obs, _, _ = _wrench_after_settling(backend, action, mode="delta_pose")
            shifted = obs.astype(float).copy()
            if axis == FORCE_AXIS:
                shifted[18] += FORCE_FRACTION * TABLE_FORCE * a
            else:
                shifted[axis] += (TARGET_M if axis < 3 else TARGET_RAD) * a
            _close(wrench, _paper_law(shifted), rel=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_impedance_action_entries_each_change_their_own_term(backend):
    """Each of the 19 entries of the VICES-style action at +1, on the tuned law (null space off)
    at one moving state: ``Λ_R⁻¹ ΔF_R`` (inertia shaping) is the change of that entry's own term
    alone: stiffness ×4 (damping ×2 with it), damping ×4, the force axis's damping ×4, kf ×4,
    a shifted target or set-point, kf_i ×4 (the integral's first increment)."""
    gains = dataclasses.replace(GAIN_PRESETS["tuned"], null_kp=(0.0,) * 6, null_kd=(0.0,) * 6)
    qvel = np.random.default_rng(3).normal(size=14) * 0.3
    base, obs, twist, state = _wrench_after_settling(backend, np.zeros(19), gains, "impedance", 50, qvel)
    lam_inv = _lambda_inv(state.model, state)
    obs = obs.astype(float)
    err = obs[0:6]
    e_force = obs[18] - obs[12 + FORCE_AXIS]
    for entry, name in enumerate(IMPEDANCE_ENTRIES):
        action = np.zeros(19)
        action[entry] = 1.0
        wrench, _, _, _ = _wrench_after_settling(backend, action, gains, "impedance", 50, qvel)
        delta = np.zeros(6)  # expected change of the commanded acceleration (motion axes) or force
        kind, _, axis_name = name.partition("_")
        axis = {"x": 0, "z": 2, "rx": 3, "ry": 4, "rz": 5}.get(axis_name)
        if kind == "stiffness":
            delta[axis] = 3 * TUNED_KP * err[axis] + (2 - 1) * TUNED_KD * (-twist[axis])
        elif kind == "damping":
            delta[axis] = 3 * TUNED_KD * (-twist[axis])
        elif kind == "target":
            delta[axis] = TUNED_KP * (TARGET_M if axis < 3 else TARGET_RAD)
        force_delta = {
            "force_p": 3 * TUNED_KF * e_force,
            "force_i": 3 * TUNED_KI * e_force * 0.001,  # the integral's first increment, ×4
            "force_target": FORCE_FRACTION * TABLE_FORCE * (1 + TUNED_KF + TUNED_KI * 0.001),
        }.get(name, 0.0)
        if name == "force_damping":
            delta[FORCE_AXIS] = 3 * 30.0 * (-twist[FORCE_AXIS])  # kd_force 30 of the tuned preset
        # F_R = Λ_R a + f y_R: the acceleration part through Λ_R, the force command added directly
        got = wrench - base
        got[FORCE_AXIS] -= force_delta
        scale = 1e-6 * (1.0 + np.abs(delta).max())
        np.testing.assert_allclose(lam_inv @ got, delta, rtol=0, atol=scale, err_msg=name)
        assert np.abs(delta).max() > 1e-3 or abs(force_delta) > 1e-3, name  # the entry did something
