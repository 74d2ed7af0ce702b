"""Start joint angles of the peg-in-hole scene (envs_assets/scene_insertion.xml) for the LWR pair.

The left (reference) arm keeps the table task's start (tasks.TASKS["table"].q_reference). The block
sits at left_tool * relpose(hold_block). The right arm's peg (right_tool * relpose(hold_peg)) must
have its axis (the peg body's z) anti-parallel to the hole axis (hole_mouth's y) and peg_tip on
that axis, START_GAP outside the mouth. The peg's roll about its own axis is free (a round peg):
this script tries rolls every ROLL_STEP degrees, solving robots.solve_start_pose for right_ee
from the table task's q_tool each time, and keeps the solution with the largest smallest
joint-limit margin (ties: the larger smallest singular value of the 6x7 site Jacobian). It is
deterministic.

    .venv/bin/python scripts/insertion_start_poses.py           # prints the two tuples
    .venv/bin/python scripts/insertion_start_poses.py --write   # also writes the JSON
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from dualarm_gym.errors import ConfigError
from dualarm_gym.model import arm_index, load_model
from dualarm_gym.robots import solve_start_pose
from dualarm_gym.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "envs_assets" / "scene_insertion.xml"
OUT = ROOT / "envs_assets" / "insertion_start_poses.json"
START_GAP = 0.005  # peg_tip this far outside the mouth along the hole axis [m]
ROLL_STEP = 5  # [deg]
DECIMALS = 10


def _mat(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def _weld_relpose(model: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(position, rotation) of the weld's body2 in its body1's frame (eq_data's relpose)."""
    eq = model.equality(name).id
    return model.eq_data[eq, 3:6].copy(), _mat(model.eq_data[eq, 6:10])


def _site_in_body(model: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray]:
    site = model.site(name)
    return site.pos.copy(), _mat(site.quat)


def right_ee_target(model: mujoco.MjModel, q_left: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
    """The world pose of right_ee that puts the peg START_GAP before the hole, rolled by ``roll``
    [rad] about the peg's axis."""
    data = mujoco.MjData(model)
    left = arm_index(model, "left")
    data.qpos[left.qpos_adr] = q_left
    mujoco.mj_kinematics(model, data)
    p_tool, r_tool = data.xpos[left.tool_body], data.xmat[left.tool_body].reshape(3, 3)
    p_rel, r_rel = _weld_relpose(model, "hold_block")
    p_block, r_block = p_tool + r_tool @ p_rel, r_tool @ r_rel
    p_site, r_site = _site_in_body(model, "hole_mouth")
    mouth, r_mouth = p_block + r_block @ p_site, r_block @ r_site
    axis = r_mouth[:, 1]  # out of the hole
    tip = mouth + START_GAP * axis
    # the peg's frame: z = -axis; x, y: the hole frame's z, x turned by roll about the peg's axis
    z = -axis
    x0, y0 = r_mouth[:, 2], np.cross(z, r_mouth[:, 2])
    r_peg = np.column_stack(
        [np.cos(roll) * x0 + np.sin(roll) * y0, -np.sin(roll) * x0 + np.cos(roll) * y0, z]
    )
    p_tip, _ = _site_in_body(model, "peg_tip")
    p_peg = tip - r_peg @ p_tip
    # tool = peg * relpose(hold_peg)^-1; right_ee = tool * (right_ee's pose in right_tool)
    p_rel, r_rel = _weld_relpose(model, "hold_peg")
    r_rtool = r_peg @ r_rel.T
    p_rtool = p_peg - r_rtool @ p_rel
    right = arm_index(model, "right")
    ee = model.site(right.ee_site)
    if model.site_bodyid[right.ee_site] != right.tool_body:
        raise ConfigError("right_ee is expected on right_tool")
    return p_rtool + r_rtool @ ee.pos, r_rtool @ _mat(ee.quat)


def margins_deg(model: mujoco.MjModel, side: str, q: np.ndarray) -> np.ndarray:
    """Each joint's distance to its nearer limit [deg]."""
    idx = arm_index(model, side)
    lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
    return np.degrees(np.minimum(q - lo, hi - q))


def smallest_singular_value(
    model: mujoco.MjModel, side: str, q_left: np.ndarray, q_right: np.ndarray
) -> float:
    """The smallest singular value of ``side``'s 6x7 end-effector site Jacobian (rows: m, rad)."""
    data = mujoco.MjData(model)
    data.qpos[arm_index(model, "left").qpos_adr] = q_left
    data.qpos[arm_index(model, "right").qpos_adr] = q_right
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    idx = arm_index(model, side)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, idx.ee_site)
    jac = np.vstack([jp, jr])[:, idx.dof_adr]
    return float(np.linalg.svd(jac, compute_uv=False)[-1])


def search(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, float]:
    """(q_left, q_right, roll [deg]) of the best start."""
    q_left = np.array(TASKS["table"].q_reference, dtype=float)
    q_tool = np.array(TASKS["table"].q_tool, dtype=float)
    best = None
    for roll_deg in range(0, 360, ROLL_STEP):
        position, rotation = right_ee_target(model, q_left, np.radians(roll_deg))
        try:
            q = solve_start_pose(model, "right", position, rotation, q_tool, iterations=2000)
        except ConfigError:
            continue  # this roll is not reached from the table start
        key = (
            round(float(margins_deg(model, "right", q).min()), 6),
            smallest_singular_value(model, "right", q_left, q),
        )
        if best is None or key > best[0]:
            best = (key, q, roll_deg)
    if best is None:
        raise ConfigError("no roll of the peg is reached from the table task's q_tool")
    return q_left, best[1], float(best[2])


def main(argv: list[str]) -> int:
    model = load_model(str(SCENE))
    q_left, q_right, roll = search(model)
    q_left, q_right = np.round(q_left, DECIMALS), np.round(q_right, DECIMALS)
    print("left  =", "(" + ", ".join(f"{v:.{DECIMALS}f}" for v in q_left) + ")")
    print("right =", "(" + ", ".join(f"{v:.{DECIMALS}f}" for v in q_right) + ")")
    print(f"peg roll about its axis: {roll:.0f} deg")
    for side, q in (("left", q_left), ("right", q_right)):
        m = margins_deg(model, side, q)
        s = smallest_singular_value(model, side, q_left, q_right)
        print(
            f"{side}: joint-limit margins [deg] {np.round(m, 1).tolist()} (min {m.min():.1f}), "
            f"smallest singular value {s:.4f}"
        )
    if "--write" in argv:
        doc = {"left": q_left.tolist(), "right": q_right.tolist(), "how": "scripts/insertion_start_poses.py"}
        OUT.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
