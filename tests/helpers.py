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
