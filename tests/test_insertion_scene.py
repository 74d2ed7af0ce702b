"""The peg-in-hole scene (envs_assets/scene_insertion.xml) in raw MuJoCo: its names, geometry and
collision filter, the start poses (envs_assets/insertion_start_poses.json, written by
scripts/insertion_start_poses.py), and the contact physics at the 1 ms step: a peg pushed into the
blind hole stops at its bottom, a peg 0.8 or 1.4 mm off the hole's axis is guided in by the
mouth's 45° chamfer, a misaligned peg stays on the block's top face, the weld holds the peg stiffly.
The chamfer is built from boxes (MuJoCo has no boolean geometry): the geometry tests check that the
boxes leave no gap and no material above the chamfer planes, also with a probe sphere.

The pushes hold the arms still (their joints reset to the start and their velocities zeroed every
step), keep the block on its weld and push the free peg (weld off) with ``xfrc_applied``.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from dualarm_gym.model import arm_index
from dualarm_gym.robots import solve_start_pose
from dualarm_gym.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "envs_assets" / "scene_insertion.xml"
POSES = ROOT / "envs_assets" / "insertion_start_poses.json"

PEG_RADIUS = 0.010  # [m]
PEG_LENGTH = 0.060
CLEARANCE = 0.0005  # per side
DEPTH = 0.025
START_GAP = 0.005  # peg_tip outside the mouth at the start
MM = 1e-3
HALF = PEG_RADIUS + CLEARANCE  # the opening's half-width below the chamfer
CHAMFER = 1.5 * MM  # 45°: along the top face and down the wall
OUTER = HALF + 10.0 * MM  # the block's half-width (walls 10 mm thick)
# wall i: its outward normal in the block frame (x, z); its mouth edge runs along the other axis
WALL_SIDES = {1: (1.0, 0.0), 2: (-1.0, 0.0), 3: (0.0, 1.0), 4: (0.0, -1.0)}
WALLS = tuple(f"hole_wall_{i}_{part}" for i in WALL_SIDES for part in ("low", "top"))
WALL_GEOMS = tuple(
    g for i in WALL_SIDES for g in (f"hole_wall_{i}_low", f"hole_wall_{i}_top", f"hole_chamfer_{i}")
)
BLOCK_GEOMS = (*WALL_GEOMS, "hole_bottom")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE))


@pytest.fixture(scope="module")
def poses() -> dict:
    return json.loads(POSES.read_text())


def _mat(quat) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def place_held(model, data, welds=("hold_block", "hold_peg")) -> None:
    """Put each weld's body2 (a free body) at body1's pose * the weld's relpose, switch the weld
    on, then mj_forward."""
    mujoco.mj_kinematics(model, data)
    for name in welds:
        eq = model.equality(name).id
        b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
        pos = data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 3:6]
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, data.xquat[b1], model.eq_data[eq, 6:10])
        adr = model.jnt_qposadr[model.body_jntadr[b2]]
        data.qpos[adr : adr + 3] = pos
        data.qpos[adr + 3 : adr + 7] = quat / np.linalg.norm(quat)
        data.eq_active[eq] = 1
    mujoco.mj_forward(model, data)


def start_data(model, poses, welds=("hold_block", "hold_peg")) -> tuple[mujoco.MjData, np.ndarray]:
    """MjData at the start pose with ``welds`` on (their bodies placed); and the arms' qpos."""
    data = mujoco.MjData(model)
    arm_q = np.concatenate([arm_index(model, s).qpos_adr for s in ("left", "right")])
    data.qpos[arm_q] = np.concatenate([poses["left"], poses["right"]])
    place_held(model, data, welds)
    return data, arm_q


def _site(model, data, name) -> tuple[np.ndarray, np.ndarray]:
    sid = model.site(name).id
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()


def _compatible(model, g1: int, g2: int) -> bool:
    """Whether MuJoCo's contype/conaffinity filter lets geoms g1, g2 collide."""
    return bool(
        (model.geom_contype[g1] & model.geom_conaffinity[g2])
        or (model.geom_contype[g2] & model.geom_conaffinity[g1])
    )


def _contact_pairs(model, data) -> set[tuple[str, str]]:
    return {
        tuple(sorted((model.geom(c.geom1).name, model.geom(c.geom2).name))) for c in data.contact[: data.ncon]
    }


def _peg_dofs(model) -> tuple[np.ndarray, np.ndarray]:
    """The qpos and qvel addresses of the peg's position (world x, y, z): its free joint's, or
    the guided peg's three slide joints'."""
    peg = model.body("peg").id
    jnt = model.body_jntadr[peg]
    if model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE:
        return model.jnt_qposadr[jnt] + np.arange(3), model.jnt_dofadr[jnt] + np.arange(3)
    joints = jnt + np.arange(model.body_jntnum[peg])
    assert len(joints) == 3 and np.all(model.jnt_type[joints] == mujoco.mjtJoint.mjJNT_SLIDE)
    return model.jnt_qposadr[joints], model.jnt_dofadr[joints]


def guided_peg_model(model, poses) -> mujoco.MjModel:
    """The scene with the peg's free joint replaced by three slide joints along the world axes:
    it keeps the start pose's attitude (its axis on the hole's) and slides freely, as a peg held
    by a stiff guide would, and cannot tip over an edge as the free peg does."""
    data, _ = start_data(model, poses)
    peg = model.body("peg").id
    spec = mujoco.MjSpec.from_file(str(SCENE))
    body = spec.body("peg")
    body.pos, body.quat = data.xpos[peg].copy(), data.xquat[peg].copy()
    spec.delete(body.joints[0])
    rot = data.xmat[peg].reshape(3, 3)
    for k, name in enumerate("xyz"):  # rot[k]: world axis k in the peg's frame
        body.add_joint(name=f"peg_slide_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=rot[k])
    return spec.compile()


def push_peg(model, poses, offset=(0.0, 0.0), force_max=100.0, speed=0.2, duration=0.6):
    """Push the free peg along -hole axis: a spring-damper (5000 N/m, critically damped for the
    peg's mass) along the axis to a point that starts at peg_tip and moves into the hole at
    ``speed`` [m/s] (it also holds the peg back against gravity), the force clipped at
    ``force_max`` [N]; the peg starts at the start pose (its weld's placement, the weld off)
    shifted by ``offset`` (x, z of the hole frame) [m]. ``model``: the scene, or
    :func:`guided_peg_model`'s. Returns per step: peg_tip's height above the bottom and above the
    mouth along the axis [m], the push [N], and the set of contact pairs seen."""
    pos_q, vel_d = _peg_dofs(model)
    free = model.jnt_type[model.body_jntadr[model.body("peg").id]] == mujoco.mjtJoint.mjJNT_FREE
    data, arm_q = start_data(model, poses, ("hold_block", "hold_peg") if free else ("hold_block",))
    data.eq_active[model.equality("hold_peg").id] = 0
    hold = data.qpos[arm_q].copy()
    peg = model.body("peg").id
    _, r_mouth = _site(model, data, "hole_mouth")
    data.qpos[pos_q] += r_mouth[:, 0] * offset[0] + r_mouth[:, 2] * offset[1]
    mujoco.mj_forward(model, data)
    mass = model.body_subtreemass[peg]
    k, c = 5000.0, 2.0 * np.sqrt(5000.0 * mass)
    s0 = None
    bottom, mouth, force, pairs = [], [], [], set()
    for i in range(int(round(duration / model.opt.timestep))):
        data.qpos[arm_q] = hold  # the arms held still
        data.qvel[arm_q] = 0.0
        mujoco.mj_kinematics(model, data)
        p_mouth, r_mouth = _site(model, data, "hole_mouth")
        axis = r_mouth[:, 1]
        tip, _ = _site(model, data, "peg_tip")
        s = tip @ axis
        s0 = s if s0 is None else s0
        target = s0 - speed * i * model.opt.timestep
        f = float(np.clip(k * (target - s) + c * (-speed - data.qvel[vel_d] @ axis), -force_max, force_max))
        data.xfrc_applied[peg, :3] = f * axis
        mujoco.mj_step(model, data)
        assert np.all(np.isfinite(data.qpos)), f"the simulation diverged at step {i}"
        tip, _ = _site(model, data, "peg_tip")
        p_bottom, r_bottom = _site(model, data, "hole_bottom")
        p_mouth, r_mouth = _site(model, data, "hole_mouth")
        bottom.append((tip - p_bottom) @ r_bottom[:, 1])
        mouth.append((tip - p_mouth) @ r_mouth[:, 1])
        force.append(-f)
        pairs |= _contact_pairs(model, data)
    return np.array(bottom), np.array(mouth), np.array(force), pairs


# -- 1. names, geometry, collision filter ------------------------------------------------------
def _box(model, name) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box geom's centre, rotation and half-sizes in its body's frame."""
    g = model.geom(name)
    return g.pos.copy(), _mat(g.quat), g.size.copy()


def _vertices(model, name) -> np.ndarray:
    pos, rot, size = _box(model, name)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return pos + (signs * size) @ rot.T


def _inside(model, points, names, tol=1e-12) -> np.ndarray:
    """Per point (block frame, shape (n, 3)): whether it lies in any of the boxes ``names``."""
    points = np.atleast_2d(points)
    out = np.zeros(len(points), dtype=bool)
    for name in names:
        pos, rot, size = _box(model, name)
        out |= np.all(np.abs((points - pos) @ rot) <= size + tol, axis=1)
    return out


def _opening_half(y) -> np.ndarray:
    """The opening's half-width at height y (block frame): 12 mm at the mouth plane narrowing at
    45° to 10.5 mm at y = -1.5 mm, 10.5 mm below."""
    return HALF + np.clip(CHAMFER + np.asarray(y), 0.0, CHAMFER)


def _material(points) -> np.ndarray:
    """Per point (block frame): whether the chamfered block holds it."""
    x, y, z = np.atleast_2d(points).T
    in_block = (np.maximum(abs(x), abs(z)) <= OUTER) & (y <= 0.0) & (y >= -DEPTH - 0.01)
    return in_block & ((y <= -DEPTH) | (np.maximum(abs(x), abs(z)) >= _opening_half(y)))


def _block_frame(model) -> tuple[mujoco.MjData, np.ndarray, np.ndarray]:
    """MjData at the model's default pose (kinematics done), the block's position and rotation."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    b = model.body("block").id
    return data, data.xpos[b].copy(), data.xmat[b].reshape(3, 3).copy()


def test_the_scene_has_its_named_geoms_sites_and_welds(model):
    for name in ("peg", *BLOCK_GEOMS):
        assert model.geom(name).id >= 0
    assert model.geom("peg").bodyid[0] == model.body("peg").id
    for name in BLOCK_GEOMS:
        assert model.geom(name).bodyid[0] == model.body("block").id
    assert [model.site(n).bodyid[0] for n in ("peg_tip", "hole_mouth", "hole_bottom")] == [
        model.body(n).id for n in ("peg", "block", "block")
    ]
    for weld, body1, body2 in (("hold_block", "left_tool", "block"), ("hold_peg", "right_tool", "peg")):
        eq = model.equality(weld)
        assert eq.type[0] == mujoco.mjtEq.mjEQ_WELD
        assert (model.body(eq.obj1id[0]).name, model.body(eq.obj2id[0]).name) == (body1, body2)
        assert eq.active0[0] == 0  # a task's reset switches it on
        np.testing.assert_allclose(eq.solref, [0.002, 1.0])
    for body in ("peg", "block"):
        jnt = model.body(body).jntadr[0]
        assert model.body(body).jntnum[0] == 1 and model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
    assert model.body("peg").mass[0] == pytest.approx(0.05)
    assert model.body("block").mass[0] == pytest.approx(0.2)
    np.testing.assert_allclose(model.body("block").inertia, [4.84e-5, 5.6e-5, 4.84e-5])
    assert model.opt.timestep == 0.001


def test_every_block_geom_is_named_hole_and_the_header_lists_them(model):
    block = model.body("block").id
    names = tuple(model.geom(g).name for g in range(model.ngeom) if model.geom_bodyid[g] == block)
    assert all(n.startswith("hole_") for n in names), names
    assert sorted(names) == sorted(BLOCK_GEOMS)
    # the header comment lists them, in the model's order, on one line a task can copy
    comment = SCENE.read_text().split("-->")[0]
    lines = [line.strip() for line in comment.splitlines() if line.strip().startswith('("hole_')]
    assert len(lines) == 1, lines
    assert ast.literal_eval(lines[0]) == names


def test_the_peg_and_the_hole_have_their_nominal_sizes(model):
    peg = model.geom("peg")
    assert peg.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(peg.size[:2], [PEG_RADIUS, PEG_LENGTH / 2])
    # peg_tip: the centre of the end face on the peg's axis (the peg body's z)
    np.testing.assert_allclose(model.site("peg_tip").pos, peg.pos + [0, 0, PEG_LENGTH / 2], atol=1e-12)
    np.testing.assert_allclose(_mat(peg.quat), np.eye(3), atol=1e-12)
    # the block's geoms are boxes; the walls' parts and the bottom axis-aligned in the block's
    # frame (y the hole axis), each chamfer box turned 45° about its edge
    for name in BLOCK_GEOMS:
        assert model.geom(name).type[0] == mujoco.mjtGeom.mjGEOM_BOX
    for name in (*WALLS, "hole_bottom"):
        np.testing.assert_allclose(_mat(model.geom(name).quat), np.eye(3), atol=1e-12)
    mouth, bottom = model.site("hole_mouth"), model.site("hole_bottom")
    np.testing.assert_allclose(mouth.pos, 0.0, atol=1e-12)  # the mouth plane's centre
    np.testing.assert_allclose(_mat(mouth.quat), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(mouth.pos - bottom.pos, [0, DEPTH, 0], atol=1e-12)
    walls = WALL_GEOMS
    # a square opening of side 2 (r + clearance) below the chamfer, 2 (r + clearance + chamfer)
    # at the mouth plane: just inside it, at every depth, no wall; just outside it, a wall all round
    for y in [*np.linspace(-DEPTH + 1e-5, -CHAMFER, 7), *np.linspace(-CHAMFER, -1e-5, 7)]:
        half = float(_opening_half(y))
        for u in np.linspace(-half, half, 9):
            for x, z in ((u, half), (u, -half), (half, u), (-half, u)):
                assert not _inside(model, [0.999 * x, y, 0.999 * z], walls)[0], (x, y, z)
                assert _inside(model, [1.001 * x, y, 1.001 * z], walls)[0], (x, y, z)
    # the walls' top faces are at the mouth (y = 0), the top face ring from the chamfer outward
    edge = HALF + CHAMFER
    for x, z in ((edge + 1e-4, 0), (0, edge + 1e-4), (-edge - 1e-4, 0), (0, -edge - 1e-4), (OUTER - 1e-4, 0)):
        assert _inside(model, [x, -1e-5, z], walls)[0] and not _inside(model, [x, 1e-5, z], walls)[0]
    # a blind hole: the bottom's top face at hole_bottom, under the whole opening
    g = model.geom("hole_bottom")
    assert g.pos[1] + g.size[1] == pytest.approx(bottom.pos[1], abs=1e-12)
    assert np.all(g.size[[0, 2]] >= HALF)
    assert _inside(model, bottom.pos - [0, 1e-5, 0], ["hole_bottom"])[0]


def test_each_chamfer_box_has_the_chamfer_plane_as_a_face_and_stays_inside_its_wall(model):
    """Wall i's chamfer box: one face lies on the plane n.(x, z) = 12 mm + y (n the wall's outward
    normal) and reaches from the top face (y = 0) at 12 mm to the wall's inner face (10.5 mm) at
    y = -1.5 mm; every box of the block lies in one convex piece of material (a wall with its
    chamfer's half-space, or the bottom), so none reaches above y = 0 or into the opening."""
    for i, (nx, nz) in WALL_SIDES.items():
        pos, rot, size = _box(model, f"hole_chamfer_{i}")
        normal = np.array([-nx, 1.0, -nz]) / np.sqrt(2.0)  # the chamfer plane's, toward the opening
        # the box's face on that normal: which local axis, which sign
        k = int(np.argmax(np.abs(rot.T @ normal)))
        assert abs(rot[:, k] @ normal) == pytest.approx(1.0, abs=1e-12), f"chamfer {i} is not at 45°"
        face = _vertices(model, f"hole_chamfer_{i}")
        face = face[np.isclose((face - pos) @ rot[:, k] * np.sign(rot[:, k] @ normal), size[k], atol=1e-12)]
        assert len(face) == 4
        across = face @ np.array([nx, 0.0, nz])
        np.testing.assert_allclose(across - face[:, 1], HALF + CHAMFER, atol=1e-9)  # on the plane
        np.testing.assert_allclose(sorted(set(np.round(face[:, 1], 9))), [-CHAMFER, 0.0], atol=1e-9)
        np.testing.assert_allclose(sorted(set(np.round(across, 9))), [HALF, HALF + CHAMFER], atol=1e-9)
        # along the edge it reaches the corners' diagonals (12 mm either side)
        along = face @ np.array([abs(nz), 0.0, abs(nx)])
        assert along.min() <= -(HALF + CHAMFER) + 1e-9 and along.max() >= HALF + CHAMFER - 1e-9

    def pieces():
        for nx, nz in WALL_SIDES.values():  # wall: n.(x, z) >= max(10.5 mm, 12 mm + y), y <= 0
            yield (
                lambda v, nx=nx, nz=nz: (
                    (v[:, 0] * nx + v[:, 2] * nz >= np.maximum(HALF, HALF + CHAMFER + v[:, 1]) - 1e-9)
                    & (v[:, 1] >= -DEPTH - 1e-9)
                )
            )
        yield lambda v: v[:, 1] <= -DEPTH + 1e-9  # the bottom

    for name in BLOCK_GEOMS:
        v = _vertices(model, name)
        assert np.all(v[:, 1] <= 1e-9), f"{name} reaches above the top face"
        assert np.all(np.maximum(abs(v[:, 0]), abs(v[:, 2])) <= OUTER + 1e-9), name
        assert np.all(v[:, 1] >= -DEPTH - 0.01 - 1e-9), name
        assert any(np.all(inside(v)) for inside in pieces()), f"{name} is not inside one wall or the bottom"


def test_the_boxes_make_exactly_the_chamfered_block(model):
    """On a grid through the mouth region (top 3 mm, corners included), a point is in some block
    box exactly where the chamfered block holds material: no gap, no extra material."""
    u = np.arange(-OUTER - 0.5 * MM + 0.0371 * MM, OUTER + 0.5 * MM, 0.3 * MM)
    y = np.arange(-3.0 * MM + 0.0173 * MM, 0.5 * MM, 0.1 * MM)
    grid = np.stack(np.meshgrid(u, y, u, indexing="ij"), axis=-1).reshape(-1, 3)
    have, want = _inside(model, grid, BLOCK_GEOMS, tol=0.0), _material(grid)
    wrong = grid[have != want]
    assert len(wrong) == 0, f"{len(wrong)} of {len(grid)} points differ, e.g. {wrong[:5] / MM} mm"


def test_a_probe_sphere_finds_no_material_above_the_chamfer_and_no_gap_below_it(model):
    """mj_geomDistance from a sphere of 0.02 mm radius to every block geom: centred 0.05 mm above a
    chamfer plane (over its whole width, out to the corners' diagonals), 0.05 mm inside the
    opening below the chamfer or 0.05 mm above the top face, it touches nothing; 0.05 mm below
    the chamfer plane, inside a wall or below the top face, it penetrates a box."""
    spec = mujoco.MjSpec.from_file(str(SCENE))
    probe = spec.worldbody.add_body(name="probe", mocap=True)
    radius, gap = 0.02 * MM, 0.05 * MM
    probe.add_geom(
        name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], contype=0, conaffinity=0
    )
    m = spec.compile()
    data, p_block, r_block = _block_frame(m)
    pid, blocks = m.geom("probe").id, [m.geom(n).id for n in BLOCK_GEOMS]

    def nearest(point) -> float:
        data.geom_xpos[pid] = p_block + r_block @ point
        return min(mujoco.mj_geomDistance(m, data, pid, g, 0.01, None) for g in blocks)

    free, solid = [], []
    for nx, nz in WALL_SIDES.values():
        n, t = np.array([nx, 0.0, nz]), np.array([abs(nz), 0.0, abs(nx)])
        normal = np.array([-nx, 1.0, -nz]) / np.sqrt(2.0)  # toward the opening
        for s in np.linspace(0.02, 0.98, 7) * CHAMFER:  # depth below the mouth along the wall
            on_plane = n * (HALF + CHAMFER - s) + np.array([0.0, -s, 0.0])
            half = HALF + CHAMFER - s  # the opening's half-width there: the corners' diagonal
            for a in np.linspace(-half + 0.1 * MM, half - 0.1 * MM, 15):
                free.append(on_plane + t * a + gap * normal)
                solid.append(on_plane + t * a - gap * normal)
            for a in (-half - 0.05 * MM, half + 0.05 * MM):  # the neighbouring wall's chamfer
                solid.append(on_plane + t * a - gap * normal)
        for y in np.linspace(-DEPTH + 0.5 * MM, -CHAMFER - 0.1 * MM, 5):
            for a in np.linspace(-HALF + 0.1 * MM, HALF - 0.1 * MM, 7):
                free.append(n * (HALF - gap) + t * a + [0.0, y, 0.0])
                solid.append(n * (HALF + gap) + t * a + [0.0, y, 0.0])
        for r in np.linspace(HALF + CHAMFER + 0.1 * MM, OUTER - 0.1 * MM, 5):
            for a in np.linspace(-OUTER + 0.1 * MM, OUTER - 0.1 * MM, 9):
                free.append(n * r + t * a + [0.0, gap, 0.0])
                solid.append(n * r + t * a - [0.0, gap, 0.0])
    free_d = np.array([nearest(p) for p in free])
    solid_d = np.array([nearest(p) for p in solid])
    assert free_d.min() > 0.0, free[int(np.argmin(free_d))] / MM
    np.testing.assert_allclose(free_d, gap - radius, atol=1e-7)  # the nearest face is the one meant
    assert solid_d.max() < 0.0, solid[int(np.argmax(solid_d))] / MM


def test_the_peg_collides_with_the_block_alone_and_the_tips_with_neither(model, poses):
    peg, block = model.body("peg").id, model.body("block").id
    tips = {model.geom(f"{side}_tip").id for side in ("left", "right")}
    assert model.npair == 0  # no explicit pairs bypass the filter
    for g in range(model.ngeom):
        for h in range(model.ngeom):
            if model.geom_bodyid[g] == model.geom_bodyid[h] or not _compatible(model, g, h):
                continue
            bodies = {model.geom_bodyid[g], model.geom_bodyid[h]}
            if peg in bodies or block in bodies:
                assert bodies == {peg, block}, (model.geom(g).name, model.geom(h).name)
            assert not ({g, h} & tips and bodies & {peg, block})
    assert any(_compatible(model, model.geom("peg").id, model.geom(n).id) for n in BLOCK_GEOMS)
    assert all(_compatible(model, model.geom("peg").id, model.geom(n).id) for n in BLOCK_GEOMS)
    data, _ = start_data(model, poses)
    assert data.ncon == 0  # at the start the peg is 5 mm from the block and nothing else collides


# -- 2. the start pose -------------------------------------------------------------------------
def test_at_the_start_the_peg_faces_the_hole_5_mm_out_on_its_axis(model, poses):
    assert poses["how"] == "scripts/insertion_start_poses.py"
    data, _ = start_data(model, poses)
    tip, _ = _site(model, data, "peg_tip")
    mouth, r_mouth = _site(model, data, "hole_mouth")
    axis = r_mouth[:, 1]
    peg_axis = data.xmat[model.body("peg").id].reshape(3, 3)[:, 2]
    assert np.linalg.norm(peg_axis + axis) < 1e-6  # anti-parallel
    assert (tip - mouth) @ axis == pytest.approx(START_GAP, abs=1e-6)
    assert np.linalg.norm((tip - mouth) - ((tip - mouth) @ axis) * axis) < 1e-6
    # the hole axis is the reference end-effector's y (S2's), the peg's the tool's stylus axis
    r_left = data.site_xmat[arm_index(model, "left").ee_site].reshape(3, 3)
    r_right = data.site_xmat[arm_index(model, "right").ee_site].reshape(3, 3)
    np.testing.assert_allclose(axis, r_left[:, 1], atol=1e-12)
    np.testing.assert_allclose(peg_axis, r_right[:, 2], atol=1e-12)


def test_the_start_poses_are_the_scripts_and_keep_off_limits_and_singularities(model, poses):
    data, _ = start_data(model, poses)
    assert list(poses["left"]) == list(TASKS["table"].q_reference)
    for side in ("left", "right"):
        idx = arm_index(model, side)
        q = np.array(poses[side])
        lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
        assert np.degrees(np.minimum(q - lo, hi - q)).min() >= 15.0
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, idx.ee_site)
        assert np.linalg.svd(np.vstack([jp, jr])[:, idx.dof_adr], compute_uv=False)[-1] > 0.1
    # the script's search: solve_start_pose from the table's q_tool to this right_ee pose
    ee = arm_index(model, "right").ee_site
    q = solve_start_pose(
        model,
        "right",
        data.site_xpos[ee].copy(),
        data.site_xmat[ee].reshape(3, 3).copy(),
        np.array(TASKS["table"].q_tool),
        iterations=2000,
    )
    np.testing.assert_allclose(q, poses["right"], atol=1e-6)


# -- 3, 4. contact physics ---------------------------------------------------------------------
def test_a_peg_pushed_into_the_blind_hole_stops_at_its_bottom(model, poses):
    bottom, mouth, force, pairs = push_peg(model, poses, force_max=100.0, speed=0.2, duration=0.6)
    assert force.max() == pytest.approx(100.0)  # it was pressed at 100 N
    assert (force >= 99.9).sum() >= 200  # for at least 0.2 s
    assert pairs and all(("peg" in p) and (set(p) - {"peg"}) <= set(BLOCK_GEOMS) for p in pairs), pairs
    assert ("hole_bottom", "peg") in pairs
    assert -bottom.min() < 1.0 * MM  # never more than 1 mm past the bottom
    assert abs(bottom[-1]) < 1.0 * MM  # it reached the bottom (the peg fits)
    assert mouth[-1] == pytest.approx(-DEPTH, abs=1.0 * MM)


@pytest.mark.parametrize(
    "direction", [(1.0, 0.0), (0.0, -1.0), (-np.sqrt(0.5), np.sqrt(0.5))], ids=["x", "-z", "diagonal"]
)
def test_a_misaligned_peg_stays_on_the_top_face(model, poses, direction):
    # the peg's axis 3 mm beyond the mouth's edge below the chamfer (1.5 mm beyond its outer
    # edge): its face overlaps the walls' top face around its axis
    offset = (PEG_RADIUS + CLEARANCE + 3.0 * MM) * np.array(direction)
    bottom, mouth, force, pairs = push_peg(model, poses, offset=offset, force_max=50.0, duration=0.5)
    assert force.max() == pytest.approx(50.0) and (force >= 49.9).sum() >= 100
    assert pairs and all("peg" in p for p in pairs), pairs
    assert mouth.min() > -1.0 * MM  # it never entered
    assert abs(mouth[-1]) < 1.0 * MM  # it rests on the top face


@pytest.fixture(scope="module")
def guided_model(model, poses) -> mujoco.MjModel:
    return guided_peg_model(model, poses)


def _offset_wall(offset) -> int | None:
    """The wall whose chamfer a peg shifted by ``offset`` (x, z) lands on first."""
    x, z = offset
    if x == z == 0.0:
        return None
    return (1 if x > 0 else 2) if abs(x) >= abs(z) else (3 if z > 0 else 4)


def _assert_inserted(model, poses, offset) -> None:
    """Pushed at up to 30 N (0.2 m/s), the peg enters, reaches within 1 mm of hole_bottom and
    is pressed there at 30 N; a peg off the axis touched the chamfer on its side."""
    bottom, mouth, force, pairs = push_peg(
        model, poses, offset=offset, force_max=30.0, speed=0.2, duration=0.3
    )
    assert pairs and all(("peg" in p) and (set(p) - {"peg"}) <= set(BLOCK_GEOMS) for p in pairs), pairs
    wall = _offset_wall(offset)
    if wall is not None:
        assert (f"hole_chamfer_{wall}", "peg") in pairs, pairs
    near = np.abs(bottom) < 1.0 * MM
    assert near.any(), (
        f"it stopped {bottom[-1] / MM:.3f} mm above the bottom, {mouth[-1] / MM:.3f} mm below the mouth"
    )
    arrived = int(np.argmax(near))
    assert np.all(near[arrived:])  # and stayed there
    assert -bottom.min() < 1.0 * MM  # never more than 1 mm past the bottom
    assert ("hole_bottom", "peg") in pairs
    assert force[-1] == pytest.approx(30.0) and (force[arrived:] >= 29.9).sum() >= 100  # pressed at 30 N
    # the chamfer lets it in at the drive's speed: no hold-up at the mouth
    assert (arrived + 1) * model.opt.timestep < 0.16, arrived


CAPTURE = [(0.0, 0.0), (0.8 * MM, 0.0), (0.0, 0.8 * MM), (1.4 * MM, 0.0), (0.0, 1.4 * MM)]


@pytest.mark.parametrize("offset", CAPTURE, ids=["on-axis", "x0.8", "z0.8", "x1.4", "z1.4"])
def test_the_chamfer_guides_a_free_peg_off_the_axis_into_the_hole(model, poses, offset):
    """The free peg, 0.8 or 1.4 mm off the hole's axis (beyond the 0.5 mm clearance, within
    the chamfer's 2.0 mm reach), lands on the chamfer, slides off it into the hole and reaches
    the bottom."""
    _assert_inserted(model, poses, offset)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["+", "-"])
@pytest.mark.parametrize("axis", [0, 1], ids=["x", "z"])
def test_the_chamfer_reaches_2_mm_off_the_axis_and_no_further(guided_model, poses, axis, sign):
    """The guided peg (its attitude held, as a held peg's; a free peg whose rim alone bears on the
    top face tips over the edge into the hole, so it would not tell): 1.8 mm off the axis, its
    rim 0.2 mm inside the chamfer's outer edge (12 mm), it is guided in; 2.2 mm off, its rim
    0.2 mm beyond that edge on the flat top face, it stays on the top face at 30 N."""
    inside = np.zeros(2)
    inside[axis] = sign * 1.8 * MM
    _assert_inserted(guided_model, poses, tuple(inside))
    outside = np.zeros(2)
    outside[axis] = sign * 2.2 * MM
    bottom, mouth, force, pairs = push_peg(
        guided_model, poses, offset=tuple(outside), force_max=30.0, duration=0.2
    )
    assert force[-1] == pytest.approx(30.0) and (force >= 29.9).sum() >= 100  # pressed at 30 N
    wall = _offset_wall(outside)
    assert (f"hole_wall_{wall}_top", "peg") in pairs, pairs
    assert mouth.min() > -0.25 * MM, mouth.min()  # it never entered
    assert abs(mouth[-1]) < 0.25 * MM  # it rests on the top face


@pytest.mark.parametrize(
    "push, bound",
    [((0.0, 0.0, -30.0), CLEARANCE), ((0.0, 0.0, 30.0), CLEARANCE), ((30.0, 0.0, 0.0), 1.5 * MM)],
    ids=["axial-in", "axial-out", "lateral"],
)
def test_the_weld_holds_the_peg_stiffly_under_30_n(model, poses, push, bound):
    """30 N at peg_tip (in right_tool's frame: along the peg's axis, as an insertion's reaction,
    or across it), the arm held still: peg_tip stays within ``bound`` of tool * relpose."""
    data, arm_q = start_data(model, poses, ("hold_peg",))
    hold = data.qpos[arm_q].copy()
    peg, tool, tip = model.body("peg").id, model.body("right_tool").id, model.site("peg_tip").id
    eq = model.equality("hold_peg").id
    tip_in_tool = model.eq_data[eq, 3:6] + _mat(model.eq_data[eq, 6:10]) @ model.site("peg_tip").pos
    worst = 0.0
    for _ in range(300):
        data.qpos[arm_q] = hold
        data.qvel[arm_q] = 0.0
        mujoco.mj_kinematics(model, data)
        force = data.xmat[tool].reshape(3, 3) @ np.array(push)
        data.xfrc_applied[peg, :3] = force  # at the peg's centre of mass: move it to peg_tip
        data.xfrc_applied[peg, 3:] = np.cross(data.site_xpos[tip] - data.xipos[peg], force)
        mujoco.mj_step(model, data)
        mujoco.mj_kinematics(model, data)
        want = data.xpos[tool] + data.xmat[tool].reshape(3, 3) @ tip_in_tool
        worst = max(worst, float(np.linalg.norm(data.site_xpos[tip] - want)))
    assert worst < bound
