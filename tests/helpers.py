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
