"""``dualarm-info``: load the robot and print its kinematic summary."""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from dualarm_gym import kinematics, native, robots
from dualarm_gym.errors import DualArmError
from dualarm_gym.model import ARMS, arm_index
from dualarm_gym.tasks import SCENES


def summary(scene: str = "table", robot_model: str = robots.LWR) -> str:
    """A text summary of the compiled model: mounting (eqs. 7-10), arms, limits, masses; of the
    LWR pair, or of another ``robot_model`` (docs/robots.md) in that scene."""
    model = robots.scene_model(robot_model, scene)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lines = [
        f"robot {robot_model!r}, scene {scene!r}: nq={model.nq} nv={model.nv} nu={model.nu} "
        f"timestep={model.opt.timestep} s"
    ]
    _, r_1 = kinematics.base_pose(model, data, "left")
    p_1, _ = kinematics.base_pose(model, data, "left")
    p_4, r_4 = kinematics.base_pose(model, data, "right")
    np.set_printoptions(precision=4, suppress=True)
    lines.append(f"1R4 (eq. 7):\n{r_1.T @ r_4}")
    lines.append(f"1p4 (eq. 8) [m]: {r_1.T @ (p_4 - p_1)}")
    g_world = -model.opt.gravity
    for side in ARMS:
        idx = arm_index(model, side)
        r_b = data.xmat[idx.base_body].reshape(3, 3)
        lo, hi = np.rad2deg(model.jnt_range[[model.joint(n).id for n in idx.joint_names]].T)
        masses = [model.body_mass[model.joint(n).bodyid[0]] for n in idx.joint_names]
        torque = model.actuator_ctrlrange[idx.actuator_ids, 1]
        p_ee, _ = kinematics.ee_pose_in_base(model, data, side)
        lines.append(
            f"{side} arm: gravity compensation vector in base (eqs. 9-10) {r_b.T @ g_world} m/s^2\n"
            f"  joint limits [deg] {hi}\n  torque limits [Nm] {torque}\n"
            f"  link masses [kg] {np.array(masses)} (total {sum(masses):.2f})\n"
            f"  end-effector in base at q=0 [m] {p_ee}"
        )
    ok, where = native.available()
    lines.append(f"compiled step: available, {where}" if ok else f"compiled step: unavailable ({where})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="dualarm-info", description="Load the robot and print its kinematic summary."
    )
    parser.add_argument("--scene", default="table", choices=sorted(set(SCENES.values())))
    parser.add_argument(
        "--robot", default=robots.LWR, choices=robots.robot_models(), help="the dual-arm (docs/robots.md)"
    )
    args = parser.parse_args(argv)
    try:
        text = summary(args.scene, args.robot)
    except DualArmError as e:  # a pair that cannot stand in that scene, say
        parser.error(f"--robot {args.robot} --scene {args.scene}: {e}")
    print(text)


if __name__ == "__main__":
    main()
