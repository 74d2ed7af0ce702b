"""Shared test helpers: the finite-difference ground truth for relative twists."""

import mujoco
import numpy as np

from dualarm_gym import kinematics

H = 1e-6


def fd_relative_twist(model, data, reference, dofs, qdot, h=H):
    """Central difference of ``relative_pose`` along ``qdot`` (on ``dofs``): ``[²v₃; ²ω₃]`` in S2."""
    poses = []
    for sign in (+1.0, -1.0):
        d2 = mujoco.MjData(model)
        d2.qpos[:] = data.qpos
        vel = np.zeros(model.nv)
        vel[dofs] = qdot
        mujoco.mj_integratePos(model, d2.qpos, vel, sign * h)
        mujoco.mj_kinematics(model, d2)
        poses.append(kinematics.relative_pose(model, d2, reference))
    (p_plus, r_plus), (p_minus, r_minus) = poses
    _, r_0 = kinematics.relative_pose(model, data, reference)
    w_hat = (r_plus - r_minus) / (2 * h) @ r_0.T
    return np.concatenate([(p_plus - p_minus) / (2 * h), [w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]]])


def rot_z(deg):
    """Rotation by ``deg`` degrees about z."""
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def rot_y(deg):
    """Rotation by ``deg`` degrees about y."""
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def random_config(model, rng, mobile_bases=False):
    """Data at a seeded random configuration: limited joints uniform inside their limits; with
    ``mobile_bases``, each base's x, y in ±1 m and yaw in ±π. Kinematics are computed."""
    data = mujoco.MjData(model)
    limited = model.jnt_limited.astype(bool)
    data.qpos[limited] = rng.uniform(model.jnt_range[limited, 0], model.jnt_range[limited, 1])
    if mobile_bases:
        for arm in ("left", "right"):
            adr = [model.jnt_qposadr[model.joint(f"{arm}_base_{s}").id] for s in ("x", "y", "yaw")]
            data.qpos[adr] = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data


# -- the applied torque, from MuJoCo's own quantities ----------------------------------------

# The reference arm of each task (the README's task descriptions): the one internal fact the
# behaviour tests need, kept here so a restructured env is re-pointed in one place.
TASK_REFERENCE = {"table": "left", "cabinet": "right"}


def applied_user_torque(model, data, bias_before):
    """(nv,) the user torque the env applied in its last physics step, in dof space.

    The robot side commands ``ctrl = τ_user + qfrc_bias`` for each motor; ``bias_before`` is the
    ``qfrc_bias`` of the state that step started from (saved before ``env.step``). The applied
    generalised force is MuJoCo's ``qfrc_actuator`` of that step (computed in ``mj_step2``; the
    env's trailing ``mj_step1`` leaves it alone); it is checked against ``ctrl`` mapped through the
    model's actuator transmission, so a clamped motor is an error rather than a silent mismatch.
    """
    mapped = np.zeros(model.nv)
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise AssertionError(f"actuator {a} is not a joint motor; this helper needs one")
        mapped[model.jnt_dofadr[model.actuator_trnid[a, 0]]] += model.actuator_gear[a, 0] * data.ctrl[a]
    np.testing.assert_allclose(data.qfrc_actuator, mapped, rtol=0, atol=1e-9 * (1 + np.abs(mapped).max()))
    return data.qfrc_actuator - bias_before


def data_at(model, qpos, qvel):
    """A fresh MjData at ``(qpos, qvel)`` with position and velocity stages computed."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    mujoco.mj_forward(model, data)
    return data


def measured_step(env, action=None):
    """One env step, measured: ``(obs, tau, data_before)``: the step's observation, the applied
    user torque (nv,) and a fresh MjData at the state the step started from."""
    u = env.unwrapped
    qpos, qvel, bias = u.data.qpos.copy(), u.data.qvel.copy(), u.data.qfrc_bias.copy()
    before = data_at(u.model, qpos, qvel)
    np.testing.assert_allclose(before.qfrc_bias, bias, rtol=0, atol=1e-9)  # the state is the state
    zero = np.zeros(env.action_space.shape, np.float32)
    obs, *_ = env.step(zero if action is None else np.asarray(action, np.float32))
    return obs, applied_user_torque(u.model, u.data, bias), before


def torques_at_one_moving_state(envs, qvel, seed):
    """Each env reset with ``seed``, given the joint velocities ``qvel`` (the same moving state
    for all), stepped once: ``([applied user torque (nv,) of each], MjData of that state)``."""
    taus = []
    for env in envs:
        env.reset(seed=seed)
        u = env.unwrapped
        u.data.qvel[:] = qvel
        mujoco.mj_forward(u.model, u.data)
        _, tau, before = measured_step(env)
        taus.append(tau)
    return taus, before


# The smallest J_R/J'_R sweep that still has both Jacobians and two seeds (evaluate.evaluate kwargs).
TINY_SWEEP = dict(
    tasks=("table",),
    jacobians=("JR", "JR_prime"),
    rates=(250,),
    gains=("paper",),
    seeds=(0, 1),
    duration=1.5,
    progress=False,
)
