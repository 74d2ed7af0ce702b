"""Start joint angles of the insertion task (DualArmInsertion-v0) for the other shipped arm pairs.

Each arm of dualarm_gym.robots.ARM_MODELS, on each side, gets the LWR pair's insertion start pose
of its end-effector site ``<side>_ee``: the same world position and orientation as the LWR pair's
at the task's q_reference (left, the reference) and q_tool (right), in the insertion scene
(envs_assets/scene_insertion.xml). The pairs carry the LWR pair's tool on their flanges, and the
scene's welds hold the block and the peg at ``<side>_tool`` * relpose, so the same end-effector
poses put the peg on the hole's axis 5 mm outside the mouth, as on the LWR pair.

Per arm and side, robots.solve_start_pose runs on the pair in the insertion scene
(robots.dual_arm_spec(arm, "insertion")) from deterministic starts: the arm's shipped poses of that
side (SHIPPED_STARTS: the table's and the cabinet's), then N_STARTS seeded uniform draws inside the
joint ranges. Of the solutions whose smallest singular value of the 6xn ``<side>_ee`` Jacobian
(rows m and rad) is above MIN_SIGMA and whose links keep MIN_CLEARANCE from the torso and from the
held block and peg (the arms' links do not collide in the simulation, so nothing else keeps a
forearm out of the block it holds), it keeps the one with the largest smallest joint-limit margin
[deg] (ties: the larger singular value). It is deterministic: the same output every run.

Then it checks every pair, the mixed iiwa_ur5e (the iiwa's left, the UR5e's right) included: with
both welds' bodies placed (dualarm_gym.model.place_held), the peg's axis is anti-parallel to the
hole's, and peg_tip is on the hole's axis START_GAP outside the mouth, within 1e-6 m; and the two
arms keep MIN_CLEARANCE from each other. It exits 1 where a check fails.

    .venv/bin/python scripts/insertion_robot_poses.py                  # prints the poses
    .venv/bin/python scripts/insertion_robot_poses.py --write out.json  # also writes them

The JSON written is {"<arm>": {"insertion": {"left": [...], "right": [...]}}}, to merge into
envs_assets/robots/start_poses.json's "poses".
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from dualarm_gym import robots
from dualarm_gym.errors import ConfigError
from dualarm_gym.model import ARMS, arm_index, load_model, place_held
from dualarm_gym.tasks import TASKS

TASK = "insertion"
N_STARTS = 256  # seeded uniform starts per arm and side, after the shipped poses
SEED = 20260  # the first side's; each (arm, side) adds its place in the loop
# the shipped tasks whose poses are the first starts (named: the insertion's own, once merged into
# envs_assets/robots/start_poses.json, must not change the search)
SHIPPED_STARTS = ("table", "cabinet")
ITERATIONS = 1000  # solve_start_pose's most steps per start
MIN_SIGMA = 0.05  # the smallest singular value of the 6xn site Jacobian a start pose keeps above
# how far an arm's links (not its tool) keep from the torso, from the held block and peg, and from
# the other arm [m] (by mj_geomDistance on the collision hulls; the LWR pair's start: 70 mm and more)
MIN_CLEARANCE = 0.02
HELD_BODIES = ("block", "peg")
START_GAP = 0.005  # peg_tip this far outside the mouth along the hole's axis [m]
GEOMETRY_TOLERANCE = 1e-6  # [m], and of the axes' unit vectors
DECIMALS = 10
PAIRS = {**{arm: (arm, arm) for arm in robots.ARM_MODELS}, **robots.MIXED_PAIRS}


def lwr_start() -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, np.ndarray]]:
    """At the LWR pair's insertion start: per side, the world (position, rotation) of
    ``<side>_ee``; and per held body, its free joint's qpos (placed by its weld)."""
    task = TASKS[TASK]
    model = load_model(task.scene)
    data = mujoco.MjData(model)
    data.qpos[arm_index(model, task.reference).qpos_adr] = task.q_reference
    data.qpos[arm_index(model, task.tool).qpos_adr] = task.q_tool
    mujoco.mj_forward(model, data)
    place_held(model, data, task.holds)
    targets = {}
    for side in ARMS:
        site = arm_index(model, side).ee_site
        targets[side] = data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()
    return targets, {body: data.qpos[_free_qpos(model, body)].copy() for body in HELD_BODIES}


def _free_qpos(model: mujoco.MjModel, body: str) -> np.ndarray:
    adr = model.jnt_qposadr[model.body_jntadr[model.body(body).id]]
    return adr + np.arange(7)


def pair_model(left: str, right: str | None = None) -> mujoco.MjModel:
    """The pair in the insertion scene, as robots builds a shipped pair's model for a scene."""
    return robots.dual_arm_spec(left, TASKS[TASK].scene, right=right).compile()


def joint_ranges(model: mujoco.MjModel, side: str) -> tuple[np.ndarray, np.ndarray]:
    idx = arm_index(model, side)
    lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
    return lo.copy(), hi.copy()


def margins_deg(model: mujoco.MjModel, side: str, q: np.ndarray) -> np.ndarray:
    """Each joint's distance to its nearer limit [deg]."""
    lo, hi = joint_ranges(model, side)
    return np.degrees(np.minimum(q - lo, hi - q))


def margin_shares(model: mujoco.MjModel, side: str, q: np.ndarray) -> np.ndarray:
    """Each joint's distance to its nearer limit as a share of its range."""
    lo, hi = joint_ranges(model, side)
    return np.minimum(q - lo, hi - q) / (hi - lo)


def smallest_singular_value(model: mujoco.MjModel, side: str, q: np.ndarray) -> float:
    """The smallest singular value of ``side``'s 6xn ``<side>_ee`` Jacobian (rows: m, rad)."""
    idx = arm_index(model, side)
    data = mujoco.MjData(model)
    data.qpos[idx.qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, idx.ee_site)
    return float(np.linalg.svd(np.vstack([jp, jr])[:, idx.dof_adr], compute_uv=False)[-1])


def _geoms(model: mujoco.MjModel, bodies: set[int]) -> list[int]:
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies]


def _arm_bodies(model: mujoco.MjModel, side: str, first_link: int = 1, tool: bool = False) -> set[int]:
    """The body ids of ``side``'s links from ``first_link`` on, its flange, and its tool if ``tool``."""
    n = arm_index(model, side).n_joints
    names = [f"{side}_link{i}" for i in range(first_link, n + 1)] + [f"{side}_flange"]
    names += [f"{side}_tool"] if tool else []
    return {model.body(name).id for name in names}


def nearest(model: mujoco.MjModel, data: mujoco.MjData, a: list[int], b: list[int]) -> tuple[float, str]:
    """The smallest distance between a geom of ``a`` and one of ``b`` (kinematics current) [m]
    and which bodies those are."""
    best, which = np.inf, ""
    for g in a:
        for h in b:
            d = mujoco.mj_geomDistance(model, data, g, h, 1.0, None)
            if d < best:
                best = d
                which = f"{model.body(model.geom_bodyid[g]).name}-{model.body(model.geom_bodyid[h]).name}"
    return float(best), which


def clearance(
    model: mujoco.MjModel, side: str, q: np.ndarray, held: dict[str, np.ndarray]
) -> tuple[float, str]:
    """How far ``side``'s links keep from the torso (its links 2 on: link 1 sits on the mount) and
    from the held bodies at their start (``held``; its links and flange, not the tool that holds
    or touches them) [m], and which bodies are nearest."""
    data = mujoco.MjData(model)
    data.qpos[arm_index(model, side).qpos_adr] = q
    for body, qpos in held.items():
        data.qpos[_free_qpos(model, body)] = qpos
    mujoco.mj_kinematics(model, data)
    torso = _geoms(model, {model.body("torso").id})
    parts = _geoms(model, {model.body(body).id for body in held})
    return min(
        nearest(model, data, _geoms(model, _arm_bodies(model, side, first_link=2)), torso),
        nearest(model, data, _geoms(model, _arm_bodies(model, side)), parts),
    )


def starts(model: mujoco.MjModel, arm: str, side: str, seed: int) -> list[np.ndarray]:
    """The arm's shipped poses of ``side`` for SHIPPED_STARTS, then N_STARTS seeded draws inside
    the joint ranges (5 % in from each limit)."""
    shipped = [np.array(robots.START_POSES[arm][task][side], dtype=float) for task in SHIPPED_STARTS]
    lo, hi = joint_ranges(model, side)
    rng = np.random.default_rng(seed)
    drawn = [rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)) for _ in range(N_STARTS)]
    return shipped + drawn


def search(
    model: mujoco.MjModel,
    arm: str,
    side: str,
    target: tuple[np.ndarray, np.ndarray],
    held: dict[str, np.ndarray],
    seed: int,
) -> tuple[np.ndarray, dict[str, int]]:
    """The kept start pose of ``arm``'s ``side``, and how many starts reached the pose, and of
    those how many were near a singularity or too near the torso or a held part."""
    best, counts = None, {"starts": 0, "reached": 0, "singular": 0, "too near": 0}
    for q0 in starts(model, arm, side, seed):
        counts["starts"] += 1
        try:
            q = solve_start_pose(model, side, target, q0)
        except ConfigError:
            continue  # not reached from this start
        counts["reached"] += 1
        sigma = smallest_singular_value(model, side, q)
        if sigma <= MIN_SIGMA:
            counts["singular"] += 1
            continue
        if clearance(model, side, q, held)[0] < MIN_CLEARANCE:
            counts["too near"] += 1
            continue
        key = (round(float(margins_deg(model, side, q).min()), 6), round(sigma, 9))
        if best is None or key > best[0]:
            best = (key, q)
    if best is None:
        raise ConfigError(f"{arm} {side}: no start reaches the pose away from singularities and clear")
    return np.round(best[1], DECIMALS), counts


def solve_start_pose(
    model: mujoco.MjModel, side: str, target: tuple[np.ndarray, np.ndarray], q0: np.ndarray
) -> np.ndarray:
    """robots.solve_start_pose to ``target``, the solution's angles inside the joint ranges."""
    q = robots.solve_start_pose(model, side, *target, q0, iterations=ITERATIONS)
    lo, hi = joint_ranges(model, side)
    if np.any(q <= lo) or np.any(q >= hi):
        raise ConfigError("on a joint limit")
    return q


def peg_at_the_mouth(model: mujoco.MjModel, q: dict[str, np.ndarray]) -> dict[str, float]:
    """With the arms at ``q`` and both welds' bodies placed: how far the peg is from its start
    (5 mm outside the mouth on the hole's axis, the peg's axis anti-parallel to the hole's) [m];
    and the arms' distance (links, flanges and tools) and its bodies."""
    data = mujoco.MjData(model)
    for side in ARMS:
        data.qpos[arm_index(model, side).qpos_adr] = q[side]
    mujoco.mj_forward(model, data)
    place_held(model, data, TASKS[TASK].holds)
    tip = data.site_xpos[model.site("peg_tip").id]
    mouth = data.site_xpos[model.site("hole_mouth").id]
    axis = data.site_xmat[model.site("hole_mouth").id].reshape(3, 3)[:, 1]
    peg_axis = data.xmat[model.body("peg").id].reshape(3, 3)[:, 2]
    along = float((tip - mouth) @ axis)
    arms = [_geoms(model, _arm_bodies(model, side, tool=True)) for side in ARMS]
    return {
        "gap_error": abs(along - START_GAP),
        "off_axis": float(np.linalg.norm((tip - mouth) - along * axis)),
        "axis_error": float(np.linalg.norm(peg_axis + axis)),
        "arms": nearest(model, data, *arms),
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", metavar="PATH", type=Path, help="write the poses as JSON to PATH")
    args = parser.parse_args(argv)
    targets, held = lwr_start()
    poses: dict[str, dict[str, np.ndarray]] = {}
    for i, arm in enumerate(robots.ARM_MODELS):
        model = pair_model(arm)
        poses[arm] = {}
        for j, side in enumerate(ARMS):
            q, counts = search(model, arm, side, targets[side], held, SEED + 2 * i + j)
            poses[arm][side] = q
            m, share = margins_deg(model, side, q), margin_shares(model, side, q)
            idx = arm_index(model, side)
            data = mujoco.MjData(model)
            data.qpos[idx.qpos_adr] = q
            mujoco.mj_kinematics(model, data)
            p_err = float(np.linalg.norm(data.site_xpos[idx.ee_site] - targets[side][0]))
            r_err = float(np.abs(data.site_xmat[idx.ee_site].reshape(3, 3) - targets[side][1]).max())
            near, which = clearance(model, side, q, held)
            print(f"{arm} {side} = (" + ", ".join(f"{v:.{DECIMALS}f}" for v in q) + ")")
            print(
                f"  {counts['reached']} of {counts['starts']} starts reached the pose "
                f"({counts['singular']} near a singularity, {counts['too near']} too near the torso "
                f"or a held part); min joint-limit margin {m.min():.2f} deg (j{int(np.argmin(m)) + 1}), "
                f"{100 * share.min():.1f} % of its range (j{int(np.argmin(share)) + 1}); smallest "
                f"singular value {smallest_singular_value(model, side, q):.4f}; clearance "
                f"{1e3 * near:.1f} mm ({which}); ee error {p_err:.1e} m, rotation {r_err:.1e}"
            )
    failed = False
    print(f"the pairs at the start (peg_tip {1e3 * START_GAP:.0f} mm outside the mouth on the hole's axis):")
    for name, (left, right) in PAIRS.items():
        check = peg_at_the_mouth(
            pair_model(left, right), {"left": poses[left]["left"], "right": poses[right]["right"]}
        )
        arms, which = check.pop("arms")
        ok = max(check.values()) < GEOMETRY_TOLERANCE and arms >= MIN_CLEARANCE
        failed |= not ok
        print(
            f"  {name}: gap error {check['gap_error']:.1e} m, off the axis {check['off_axis']:.1e} m, "
            f"axes {check['axis_error']:.1e}; the arms {1e3 * arms:.1f} mm apart ({which}): "
            f"{'ok' if ok else 'FAILED'}"
        )
    if args.write is not None:
        doc = {arm: {TASK: {side: q.tolist() for side, q in sides.items()}} for arm, sides in poses.items()}
        args.write.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.write}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
