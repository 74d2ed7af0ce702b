"""DualArmInsertion-v0 on the other shipped arm pairs (``gym.make(..., robot_model=...)``): their
start poses (``robots.START_POSES[arm]["insertion"]``, found by scripts/insertion_robot_poses.py;
the mixed pair takes the iiwa's left and the UR5e's right) put each end-effector where the LWR
pair's starts, so the held peg faces the hole 5 mm outside its mouth on its axis, every joint
inside its range and away from its limits and from singularities, the arms' links clear of the
torso and the held parts; and with the tuned preset and the zero action on the nominal block the
peg is inserted, the episode ending in success within 5 s of simulated time.
"""

import functools

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import robots
from dualarm_gym.model import arm_index

ENV_ID = "DualArmInsertion-v0"
ROBOT_MODELS = ("panda", "iiwa", "ur5e", "iiwa_ur5e")
SIDES = ("left", "right")
START_GAP = 0.005  # peg_tip outside the mouth along the hole's axis [m]
GEOMETRY_TOLERANCE = 1e-6  # [m], and of the axes' unit vectors
# scripts/insertion_robot_poses.py's criteria, and the LWR pair's margin (tests/test_insertion_scene.py)
MIN_MARGIN_DEG = 15.0
MIN_SIGMA = 0.05
MIN_CLEARANCE = 0.02  # [m]
INSERT_WITHIN = 5.0  # [s] of simulated time
HALF_OPENING = 0.0105  # the hole's half-width below the chamfer [m]


def _make(robot_model, **kwargs):
    return gym.make(ENV_ID, robot_model=robot_model, gains="tuned", **kwargs)


def _site(env, name):
    m, d = env.unwrapped.model, env.unwrapped.data
    sid = m.site(name).id
    return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()


def _local(env, site, frame):
    (p, _), (p_frame, r_frame) = _site(env, site), _site(env, frame)
    return r_frame.T @ (p - p_frame)


def _ee_poses(env):
    model = env.unwrapped.model
    return {side: _site(env, model.site(arm_index(model, side).ee_site).name) for side in SIDES}


@functools.cache
def _lwr_ee_poses():
    env = _make("lwr")
    env.reset(seed=0)
    poses = _ee_poses(env)
    env.close()
    return poses


def _geoms(model, bodies):
    ids = {model.body(name).id for name in bodies}
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in ids]


def _nearest(model, data, a, b) -> float:
    return min(mujoco.mj_geomDistance(model, data, g, h, 1.0, None) for g in a for h in b)


def test_every_shipped_pair_has_insertion_start_poses():
    for arm in robots.ARM_MODELS:
        assert "insertion" in robots.START_POSES[arm], (
            f"{arm}: no insertion start poses in envs_assets/robots/start_poses.json "
            "(scripts/insertion_robot_poses.py --write finds them)"
        )
    for name in ROBOT_MODELS:
        assert "insertion" in robots.get_robot(name).start_poses
    # the mixed pair combines its arms' own poses
    mixed = robots.get_robot("iiwa_ur5e").start_poses["insertion"]
    assert tuple(mixed["left"]) == tuple(robots.START_POSES["iiwa"]["insertion"]["left"])
    assert tuple(mixed["right"]) == tuple(robots.START_POSES["ur5e"]["insertion"]["right"])


@pytest.mark.parametrize("robot_model", ROBOT_MODELS)
def test_the_start_puts_the_peg_5_mm_outside_the_mouth_on_the_hole_s_axis(robot_model):
    env = _make(robot_model)
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    # each end-effector where the LWR pair's starts
    for side, (p, r) in _ee_poses(env).items():
        np.testing.assert_allclose(p, _lwr_ee_poses()[side][0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(r, _lwr_ee_poses()[side][1], rtol=0, atol=1e-8)
    # the peg (its weld's placement) on the hole's axis, 5 mm outside the mouth, facing it
    tip, _ = _site(env, "peg_tip")
    mouth, r_mouth = _site(env, "hole_mouth")
    axis = r_mouth[:, 1]  # out of the hole
    peg_axis = data.xmat[model.body("peg").id].reshape(3, 3)[:, 2]
    along = (tip - mouth) @ axis
    assert np.linalg.norm(peg_axis + axis) < GEOMETRY_TOLERANCE  # anti-parallel
    assert along == pytest.approx(START_GAP, abs=GEOMETRY_TOLERANCE)
    assert np.linalg.norm((tip - mouth) - along * axis) < GEOMETRY_TOLERANCE
    assert data.ncon == 0  # nothing touches at the start
    # every joint inside its range, away from its limits, away from singularities
    for side in SIDES:
        idx = arm_index(model, side)
        q = data.qpos[idx.qpos_adr]
        lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
        assert np.all(q > lo) and np.all(q < hi)
        assert np.degrees(np.minimum(q - lo, hi - q)).min() >= MIN_MARGIN_DEG
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, idx.ee_site)
        assert np.linalg.svd(np.vstack([jp, jr])[:, idx.dof_adr], compute_uv=False)[-1] > MIN_SIGMA
        # the links (which do not collide in the simulation) clear of the torso and the held parts
        links = [f"{side}_link{i}" for i in range(2, idx.n_joints + 1)] + [f"{side}_flange"]
        assert _nearest(model, data, _geoms(model, links), _geoms(model, ["torso"])) >= MIN_CLEARANCE
        links.append(f"{side}_link1")
        held = _geoms(model, ["block", "peg"])
        assert _nearest(model, data, _geoms(model, links), held) >= MIN_CLEARANCE
    env.close()


@pytest.mark.parametrize("robot_model", ROBOT_MODELS)
def test_the_aligned_peg_is_inserted_within_5_s(robot_model):
    """The tuned preset, the zero action, the nominal block (no conditions): the episode ends
    ``terminated`` with ``is_success`` within 5 s, the peg's end face within 2 mm of the hole's
    bottom, inside the opening, never through the bottom."""
    env = _make(robot_model, episode_seconds=INSERT_WITHIN)
    env.reset(seed=0)
    lowest, steps, terminated, truncated = np.inf, 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        steps += 1
        local = _local(env, "peg_tip", "hole_bottom")
        lowest = min(lowest, local[1])
    elapsed = steps * env.unwrapped.dt
    assert terminated and info["is_success"], (
        f"{robot_model}: not inserted in {elapsed:.3f} s; peg_tip {1e3 * local[1]:.2f} mm above the "
        "bottom (success: 2 mm)"
    )
    assert elapsed <= INSERT_WITHIN
    assert local[1] <= 0.002 and np.all(np.abs(local[[0, 2]]) <= HALF_OPENING)
    assert lowest > -0.0005, "the peg never passes through the bottom"
    env.close()
