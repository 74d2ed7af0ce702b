"""The shipped arm models (dualarm_gym.robots): robosuite's figures, our mount, names and tools."""

import functools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from dualarm_gym import kinematics, load_model
from dualarm_gym.errors import ConfigError
from dualarm_gym.model import arm_index
from dualarm_gym.robots import ARM_MODELS, ROBOTS_DIR, arm_spec, dual_arm_model, dual_arm_spec

SIDES = ("left", "right")
N_JOINTS = {"panda": 7, "iiwa": 7, "ur5e": 6}
# robosuite 1.5.2 unpacked from its wheel (optional): the tests that read it skip without it
SOURCE = Path("/tmp/rs/robosuite/models/assets/robots")

# Read once from robosuite 1.5.2's robosuite/models/assets/robots/<arm>/robot.xml (the wheel's
# files; radians, N m, kg, kg m^2), joints and links in chain order. "flange" is the pose of the
# source's "right_hand" body in the last link. Not in robot.xml: robosuite's Python model
# (robosuite/models/robots/robot_model.py) gives every joint armature 5/i for joint i, and
# frictionloss 0.1 where robot.xml sets none (panda, iiwa); arm.xml writes both out.
SOURCE_FIGURES = {
    "panda": dict(
        range=[
            (-2.8973, 2.8973),
            (-1.7628, 1.7628),
            (-2.8973, 2.8973),
            (-3.0718, -0.0698),
            (-2.8973, 2.8973),
            (-0.0175, 3.7525),
            (-2.8973, 2.8973),
        ],
        damping=[0.1, 0.1, 0.1, 0.1, 0.1, 0.01, 0.01],
        frictionloss=[0.1] * 7,  # robot_model.py's default
        axis=[(0, 0, 1)] * 7,
        ctrlrange=[(-80, 80)] * 5 + [(-12, 12)] * 2,
        link_pos=[
            (0, 0, 0.333),
            (0, 0, 0),
            (0, -0.316, 0),
            (0.0825, 0, 0),
            (-0.0825, 0.384, 0),
            (0, 0, 0),
            (0.088, 0, 0),
        ],
        link_quat=[
            (1, 0, 0, 0),
            (0.707107, -0.707107, 0, 0),
            (0.707107, 0.707107, 0, 0),
            (0.707107, 0.707107, 0, 0),
            (0.707107, -0.707107, 0, 0),
            (0.707107, 0.707107, 0, 0),
            (0.707107, 0.707107, 0, 0),
        ],
        mass=[3.0, 3.0, 2.0, 2.0, 2.0, 1.5, 0.5],
        inertia=[(0.3,) * 3, (0.3,) * 3, (0.2,) * 3, (0.2,) * 3, (0.2,) * 3, (0.1,) * 3, (0.05,) * 3],
        ipos=[
            (0, 0, -0.07),
            (0, -0.1, 0),
            (0.04, 0, -0.05),
            (-0.04, 0.05, 0),
            (0, 0, -0.15),
            (0.06, 0, 0),
            (0, 0, 0.08),
        ],
        iquat=[(1, 0, 0, 0)] * 7,
        flange=((0, 0, 0.1065), (0.924, 0, 0, -0.383)),
        flange_mass=0.5,  # right_hand's own inertial
    ),
    "iiwa": dict(
        range=[
            (-2.96706, 2.96706),
            (-2.0944, 2.0944),
            (-2.96706, 2.96706),
            (-2.0944, 2.0944),
            (-2.96706, 2.96706),
            (-2.0944, 2.0944),
            (-3.05433, 3.05433),
        ],
        damping=[0.1] * 7,
        frictionloss=[0.1] * 7,  # robot_model.py's default
        axis=[(0, 0, 1)] * 7,
        ctrlrange=[(-176, 176)] * 2 + [(-110, 110)] * 3 + [(-40, 40)] * 2,
        link_pos=[
            (0, 0, 0.15),
            (0, 0, 0.19),
            (0, 0.21, 0),
            (0, 0, 0.19),
            (0, 0.21, 0),
            (0, 0.0607, 0.19),
            (0, 0.081, 0.0607),
        ],
        link_quat=[
            (1, 0, 0, 0),
            (0, 0, 0.707107, 0.707107),
            (0, 0, 0.707107, 0.707107),
            (0.707107, 0.707107, 0, 0),
            (0, 0, 0.707107, 0.707107),
            (0.707107, 0.707107, 0, 0),
            (0, 0, 0.707107, 0.707107),
        ],
        mass=[3.4525, 3.4821, 4.05623, 3.4822, 2.1633, 2.3466, 3.129],
        inertia=[
            (0.0218946, 0.02183, 0.00663837),
            (0.02179, 0.0217049, 0.00684512),
            (0.0321488, 0.03204, 0.00799117),
            (0.02178, 0.0216947, 0.00684029),
            (0.0131987, 0.01287, 0.0036293),
            (0.006509, 0.00631585, 0.00447015),
            (0.0152362, 0.0140538, 0.002872),
        ],
        ipos=[
            (0, -0.03, 0.12),
            (0.0003, 0.059, 0.042),
            (0, 0.03, 0.13),
            (0, 0.067, 0.034),
            (0.0001, 0.021, 0.076),
            (0, 0.0006, 0.0004),
            (0, 0, 0.02),
        ],
        iquat=[
            (0.428904, 0.562175, -0.562175, 0.428904),
            (0.701371, 0.0898824, 0.0898824, 0.701371),
            (0.56292, 0.427927, -0.427927, 0.56292),
            (0.991887, -0.127124, 0, 0),
            (0.365352, 0.605407, -0.605407, 0.365352),
            (0.996112, 0.088097, 0, 0),
            (0.923068, 0, 0, 0.384636),
        ],
        flange=((0, 0, 0.044), (0, 0, 0, 1)),
        flange_mass=0.0,
    ),
    "ur5e": dict(
        range=[
            (-6.28319, 6.28319),
            (-6.28319, 6.28319),
            (-3.14159, 3.14159),
            (-6.28319, 6.28319),
            (-6.28319, 6.28319),
            (-6.28319, 6.28319),
        ],
        damping=[0.001] * 6,
        frictionloss=[0.01] * 6,
        axis=[(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0)],
        ctrlrange=[(-150, 150)] * 3 + [(-28, 28)] * 3,
        link_pos=[
            (0, 0, 0.163),
            (0, 0.138, 0),
            (0, -0.131, 0.425),
            (0, 0, 0.392),
            (0, 0.127, 0),
            (0, 0, 0.1),
        ],
        link_quat=[
            (1, 0, 0, 0),
            (0.707107, 0, 0.707107, 0),
            (1, 0, 0, 0),
            (0.707107, 0, 0.707107, 0),
            (1, 0, 0, 0),
            (1, 0, 0, 0),
        ],
        mass=[3.7, 8.393, 2.275, 1.219, 1.219, 0.1889],
        inertia=[
            (0.0102675, 0.0102675, 0.00666),
            (0.133886, 0.133886, 0.0151074),
            (0.0311796, 0.0311796, 0.004095),
            (0.0025599, 0.0025599, 0.0021942),
            (0.0025599, 0.0025599, 0.0021942),
            (0.000132134, 9.90863e-05, 9.90863e-05),
        ],
        ipos=[(0, 0, 0), (0, 0, 0.2125), (0, 0, 0.196), (0, 0.127, 0), (0, 0, 0.1), (0, 0.0771683, 0)],
        iquat=[(1, 0, 0, 0)] * 5 + [(0.707107, 0, 0, 0.707107)],
        flange=((0, 0.098, 0), (0.707, -0.707, 0, 0)),
        flange_mass=0.0,
    ),
}
# the source collision mesh each vendored hull was made from (robosuite/models/assets/robots/...)
SOURCE_MESHES = {
    "panda": {f"link{i}": f"panda/meshes/link{i}.stl" for i in range(8)},
    "iiwa": {f"link{i}": f"iiwa/meshes/link_{i}.stl" for i in range(8)},
    "ur5e": {
        n: f"ur5e/meshes/{n}.stl"
        for n in ("base", "shoulder", "upperarm", "forearm", "wrist1", "wrist2", "wrist3")
    },
}
VENDORED_MESHES = sorted(ROBOTS_DIR.glob("*/meshes/*.stl"))


@functools.cache
def _model(arm: str) -> mujoco.MjModel:
    return dual_arm_model(arm)


@functools.cache
def _table() -> mujoco.MjModel:
    return load_model("table")


def _id(model, objtype, name: str) -> int:
    idx = mujoco.mj_name2id(model, objtype, name)
    assert idx >= 0, f"{objtype.name} {name!r} is missing"
    return idx


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def _forwarded(model, qpos=None) -> mujoco.MjData:
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def _random_qpos(model, rng) -> np.ndarray:
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))


# --- names, structure --------------------------------------------------------------------------


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_dual_arm_compiles_with_our_names(arm):
    model = _model(arm)
    n = N_JOINTS[arm]
    obj = mujoco.mjtObj
    assert model.njnt == model.nq == model.nv == model.nu == 2 * n
    for side in SIDES:
        base = _id(model, obj.mjOBJ_BODY, f"{side}_base")
        for i in range(1, n + 1):
            jnt = _id(model, obj.mjOBJ_JOINT, f"{side}_j{i}")
            act = _id(model, obj.mjOBJ_ACTUATOR, f"{side}_a{i}")
            assert model.actuator_trntype[act] == mujoco.mjtTrn.mjTRN_JOINT
            assert model.actuator_trnid[act, 0] == jnt and model.actuator_gear[act, 0] == 1
            assert model.actuator_ctrllimited[act] and model.jnt_limited[jnt]
            body = model.jnt_bodyid[jnt]
            assert model.body(body).name == f"{side}_link{i}"
            # each joint's body hangs below the side's base, j(i) below j(i - 1)
            parent = model.body_parentid[body]
            assert parent == (
                base if i == 1 else model.jnt_bodyid[_id(model, obj.mjOBJ_JOINT, f"{side}_j{i - 1}")]
            )
        assert mujoco.mj_name2id(model, obj.mjOBJ_JOINT, f"{side}_j{n + 1}") == -1
        flange_site = _id(model, obj.mjOBJ_SITE, f"{side}_flange")
        tool = _id(model, obj.mjOBJ_BODY, f"{side}_tool")
        flange_body = model.site_bodyid[flange_site]
        assert model.body(flange_body).name == f"{side}_flange"
        assert (
            model.body_parentid[flange_body] == model.jnt_bodyid[_id(model, obj.mjOBJ_JOINT, f"{side}_j{n}")]
        )
        assert model.body_parentid[tool] == flange_body
        ft = _id(model, obj.mjOBJ_SITE, f"{side}_ft")
        ee = _id(model, obj.mjOBJ_SITE, f"{side}_ee")
        assert model.site_bodyid[ft] == model.site_bodyid[ee] == tool
        for kind, sensor_type in (
            ("force", mujoco.mjtSensor.mjSENS_FORCE),
            ("torque", mujoco.mjtSensor.mjSENS_TORQUE),
        ):
            sensor = _id(model, obj.mjOBJ_SENSOR, f"{side}_ft_{kind}")
            assert model.sensor_type[sensor] == sensor_type
            assert model.sensor_objtype[sensor] == obj.mjOBJ_SITE and model.sensor_objid[sensor] == ft
    assert model.body("torso").parentid[0] == 0
    assert model.ncam == 0  # robosuite's cameras are left out


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_arm_index_finds_both_arms(arm):
    model = _model(arm)
    n = 6 if arm == "ur5e" else 7
    for side in SIDES:
        idx = arm_index(model, side)
        assert idx.joint_names == tuple(f"{side}_j{i}" for i in range(1, n + 1))
        assert [model.joint(j).name for j in model.dof_jntid[idx.dof_adr]] == list(idx.joint_names)
        assert [model.actuator(a).name for a in idx.actuator_ids] == [f"{side}_a{i}" for i in range(1, n + 1)]
        assert model.geom(idx.tip_geom).name == f"{side}_tip"
        assert model.body(idx.base_body).name == f"{side}_base"
        assert model.site(idx.ee_site).name == f"{side}_ee" and model.site(idx.ft_site).name == f"{side}_ft"
        assert model.body(idx.tool_body).name == f"{side}_tool"
        assert idx.torque_adr == idx.force_adr + 3


def test_unknown_arm_is_refused_with_the_choices():
    for make in (dual_arm_spec, dual_arm_model, arm_spec):
        with pytest.raises(ConfigError, match=r"'lwr4'.*\['iiwa', 'panda', 'ur5e'\]"):
            make("lwr4")


def test_models_compile_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for arm in ARM_MODELS:
        assert dual_arm_model(arm).nmesh == 2 * len(SOURCE_MESHES[arm])


# --- the source's figures ---------------------------------------------------------------------


@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize("arm", ARM_MODELS)
def test_joints_actuators_and_links_carry_the_source_figures(arm, side):
    model = _model(arm)
    fig = SOURCE_FIGURES[arm]
    for i in range(N_JOINTS[arm]):
        jnt = model.joint(f"{side}_j{i + 1}")
        dof = jnt.dofadr[0]
        np.testing.assert_allclose(jnt.range, fig["range"][i], atol=1e-12)
        np.testing.assert_allclose(jnt.axis, fig["axis"][i], atol=1e-12)
        assert model.dof_damping[dof] == pytest.approx(fig["damping"][i], abs=1e-12)
        assert model.dof_frictionloss[dof] == pytest.approx(fig["frictionloss"][i], abs=1e-12)
        assert model.dof_armature[dof] == pytest.approx(5.0 / (i + 1), rel=1e-9)
        np.testing.assert_allclose(
            model.actuator(f"{side}_a{i + 1}").ctrlrange, fig["ctrlrange"][i], atol=1e-12
        )
        body = jnt.bodyid[0]
        np.testing.assert_allclose(model.body_pos[body], fig["link_pos"][i], atol=1e-12)
        np.testing.assert_allclose(model.body_quat[body], _unit(fig["link_quat"][i]), atol=1e-9)
        assert model.body_mass[body] == pytest.approx(fig["mass"][i], rel=1e-12)
        np.testing.assert_allclose(model.body_inertia[body], fig["inertia"][i], rtol=1e-9)
        np.testing.assert_allclose(model.body_ipos[body], fig["ipos"][i], atol=1e-12)
        np.testing.assert_allclose(model.body_iquat[body], _unit(fig["iquat"][i]), atol=1e-9)
    flange = model.body(f"{side}_flange")
    np.testing.assert_allclose(flange.pos, fig["flange"][0], atol=1e-12)
    np.testing.assert_allclose(flange.quat, _unit(fig["flange"][1]), atol=1e-9)
    assert flange.mass[0] == pytest.approx(fig["flange_mass"])


@pytest.mark.skipif(not SOURCE.is_dir(), reason="robosuite 1.5.2's assets are not unpacked at /tmp/rs")
@pytest.mark.parametrize("arm", ARM_MODELS)
def test_flange_and_mass_matrix_equal_the_source_model(arm):
    """Against robosuite's own robot.xml, compiled: the flange (right_hand) pose in the arm's
    base at random configurations, and the joint-space inertia less the armature, which
    robot.xml leaves to robosuite's Python."""
    src = mujoco.MjModel.from_xml_path(str(SOURCE / arm / "robot.xml"))
    ours = mujoco.MjModel.from_xml_path(str(ROBOTS_DIR / arm / "arm.xml"))
    hand, flange = src.body("right_hand").id, ours.body("flange").id
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = _random_qpos(src, rng)
        ds, do = _forwarded(src, q), _forwarded(ours, q)
        np.testing.assert_allclose(do.xpos[flange], ds.xpos[hand], atol=1e-12)
        np.testing.assert_allclose(do.xmat[flange], ds.xmat[hand], atol=1e-12)
        ms, mo = np.zeros((src.nv, src.nv)), np.zeros((ours.nv, ours.nv))
        mujoco.mj_fullM(src, ds, ms)
        mujoco.mj_fullM(ours, do, mo)
        np.testing.assert_allclose(
            mo - np.diag(ours.dof_armature), ms - np.diag(src.dof_armature), atol=1e-12
        )


# --- our mount, tool and options --------------------------------------------------------------


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_bases_sit_at_the_lwr_pair_mount(arm):
    """torso, left_base and right_base: the same world poses as in load_model("table")."""
    model, table = _model(arm), _table()
    data, tdata = _forwarded(model), _forwarded(table)
    for body in ("torso", "left_base", "right_base"):
        np.testing.assert_allclose(data.body(body).xpos, tdata.body(body).xpos, atol=1e-12)
        np.testing.assert_allclose(data.body(body).xmat, tdata.body(body).xmat, atol=1e-12)
    # and the mount is not symmetric by accident: the two bases differ
    assert np.abs(data.body("left_base").xmat - data.body("right_base").xmat).max() > 0.5


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_tool_is_the_lwr_pairs_tool(arm):
    """The tool below each flange (geoms, sites, inertial) equals robot.xml's, in the flange frame."""
    model, table = _model(arm), _table()
    for side in SIDES:
        tool, ttool = model.body(f"{side}_tool"), table.body(f"{side}_tool")
        np.testing.assert_allclose(tool.pos, ttool.pos, atol=1e-12)
        np.testing.assert_allclose(tool.quat, ttool.quat, atol=1e-12)
        for field in ("mass", "inertia", "ipos", "iquat"):
            np.testing.assert_allclose(getattr(tool, field), getattr(ttool, field), atol=1e-12)
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == tool.id]
        tgeoms = [g for g in range(table.ngeom) if table.geom_bodyid[g] == ttool.id]
        assert len(geoms) == len(tgeoms) == 6
        for g, tg in zip(geoms, tgeoms, strict=True):
            for field in (
                "type",
                "size",
                "pos",
                "quat",
                "rgba",
                "contype",
                "conaffinity",
                "condim",
                "friction",
                "solref",
                "solimp",
                "group",
            ):
                np.testing.assert_allclose(
                    getattr(model, f"geom_{field}")[g],
                    getattr(table, f"geom_{field}")[tg],
                    atol=1e-12,
                    err_msg=f"{arm} {side} geom {g} {field}",
                )
        for site in ("ft", "ee"):
            s, ts = model.site(f"{side}_{site}"), table.site(f"{side}_{site}")
            np.testing.assert_allclose(s.pos, ts.pos, atol=1e-12)
            np.testing.assert_allclose(s.quat, ts.quat, atol=1e-12)
        assert model.geom(f"{side}_tip").bodyid[0] == tool.id
        # the flange site is the flange body's origin
        np.testing.assert_allclose(model.site(f"{side}_flange").pos, 0.0)


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_only_the_stylus_tips_collide(arm):
    model = _model(arm)
    colliding = {
        model.geom(g).name for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    assert colliding == {"left_tip", "right_tip"}


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_options_are_robot_xmls(arm):
    opt, topt = _model(arm).opt, _table().opt
    assert opt.timestep == topt.timestep == 0.001
    assert opt.integrator == topt.integrator and opt.cone == topt.cone and opt.impratio == topt.impratio
    np.testing.assert_array_equal(opt.gravity, [0, 0, -9.81])


@pytest.mark.parametrize("arm", ARM_MODELS)
def test_gravity_compensation_holds_and_gravity_pulls(arm):
    """Motor torques of the bias force hold a pose for 0.2 s; no torque lets the arms sag."""
    model = _model(arm)
    q0 = 0.5 * (model.jnt_range[:, 0] + model.jnt_range[:, 1])
    for compensate in (True, False):
        data = _forwarded(model, q0)
        for _ in range(200):
            mujoco.mj_forward(model, data)
            data.ctrl[:] = data.qfrc_bias[model.actuator_trnid[:, 0]] if compensate else 0.0
            assert np.all(np.abs(data.ctrl) <= model.actuator_ctrlrange[:, 1])
            mujoco.mj_step(model, data)
        drift = np.abs(data.qpos - q0).max()
        if compensate:
            assert drift < 1e-6
        else:
            assert drift > 1e-3


# --- the relative Jacobian on the new arms --------------------------------------------------------


@pytest.mark.parametrize("reference", SIDES)
@pytest.mark.parametrize("arm", [*ARM_MODELS, "iiwa_ur5e"])
def test_relative_jacobian_matches_finite_differences(arm, reference):
    """J_R (kinematics.relative_jacobian) against central differences of relative_pose, per column,
    on each pair and the mixed 7 + 6 one."""
    model = _model(arm) if arm in ARM_MODELS else dual_arm_spec("iiwa", right="ur5e").compile()
    dofs = kinematics.relative_dofs(model, reference)
    rng = np.random.default_rng(11)
    h = 1e-6
    for _ in range(5):
        q = _random_qpos(model, rng)
        jac = kinematics.relative_jacobian(model, _forwarded(model, q), reference)
        n = len(dofs)
        assert jac.shape == (6, n) and n == {"ur5e": 12, "iiwa_ur5e": 13}.get(arm, 14)
        fd = np.zeros((6, n))
        for col, dof in enumerate(dofs):
            poses = []
            for sign in (1, -1):
                data = mujoco.MjData(model)
                data.qpos[:] = q
                data.qpos[model.jnt_qposadr[model.dof_jntid[dof]]] += sign * h
                mujoco.mj_kinematics(model, data)
                poses.append(kinematics.relative_pose(model, data, reference))
            (p_plus, r_plus), (p_minus, r_minus) = poses
            fd[:3, col] = (p_plus - p_minus) / (2 * h)
            # d(2R3)/dt = S(w) 2R3 with w in S2: R+ R-^T = exp(S(2 h w))
            dr = r_plus @ r_minus.T
            fd[3:, col] = (
                0.5 * np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]]) / (2 * h)
            )
        np.testing.assert_allclose(jac, fd, atol=1e-6, rtol=0)
        n_ref = arm_index(model, reference).n_joints
        assert np.abs(jac[:, :n_ref]).max() > 0.1 and np.abs(jac[:, n_ref:]).max() > 0.1


# --- the vendored meshes ------------------------------------------------------------------------


def _mesh_volume(stl: bytes, inertia) -> tuple[float, int]:
    """Volume (the mass at density 1) of a mesh with ``inertia`` (exact: its own triangles;
    convex: its convex hull), and its vertex count."""
    spec = mujoco.MjSpec()
    spec.assets = {"m.stl": stl}  # not by path: MuJoCo caches meshes by file name
    mesh = spec.add_mesh(name="m", file="m.stl")
    mesh.inertia = inertia
    body = spec.worldbody.add_body(name="b")
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", density=1.0)
    model = spec.compile()
    return float(model.body_mass[1]), int(model.mesh_vertnum[0])


def test_vendored_meshes_are_the_ones_the_arms_use():
    used = set()
    for arm in ARM_MODELS:
        spec = arm_spec(arm)
        files = {Path(m.file) for m in spec.meshes}
        assert {f.stem for f in files} == set(SOURCE_MESHES[arm])
        used |= files
    assert used == set(VENDORED_MESHES)


@pytest.mark.parametrize("path", VENDORED_MESHES, ids=lambda p: f"{p.parts[-3]}/{p.name}")
def test_vendored_mesh_is_a_small_convex_hull(path):
    stl = path.read_bytes()
    exact, nvert = _mesh_volume(stl, mujoco.mjtMeshInertia.mjMESH_INERTIA_EXACT)
    hull, _ = _mesh_volume(stl, mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX)
    assert 4 <= nvert < 2000
    assert exact == pytest.approx(hull, rel=1e-6)  # the triangles enclose their own convex hull
    arm = path.parts[-3]
    source = SOURCE / SOURCE_MESHES[arm][path.stem]
    if source.is_file():  # and that hull is the source collision mesh's
        src_hull, src_nvert = _mesh_volume(source.read_bytes(), mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX)
        assert exact == pytest.approx(src_hull, rel=1e-6)
        assert nvert <= src_nvert


def test_source_meshes_are_not_all_convex():
    """The check above can fail: panda's link1 collision mesh is not convex."""
    source = SOURCE / SOURCE_MESHES["panda"]["link1"]
    if not source.is_file():
        pytest.skip("robosuite 1.5.2's assets are not unpacked at /tmp/rs")
    stl = source.read_bytes()
    exact, _ = _mesh_volume(stl, mujoco.mjtMeshInertia.mjMESH_INERTIA_EXACT)
    hull, _ = _mesh_volume(stl, mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX)
    assert exact < 0.9 * hull


def test_robot_assets_stay_small():
    files = [p for p in ROBOTS_DIR.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) < 2_000_000
    assert {p.suffix for p in files} <= {".xml", ".stl", ".md", ".json", ""}
    assert (ROBOTS_DIR / "LICENSE-robosuite").is_file() and (ROBOTS_DIR / "README.md").is_file()
