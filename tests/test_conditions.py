"""Randomised conditions (``conditions=``, ``split=``): seeded, split, reported, and each one
changing the physics the way docs/conditions.md says, on both backends.

The truths are MuJoCo's own: the constraint's stiffness and damping (``efc_KBIP``), contact
normals, positions and distances, the F/T sensor's ``sensordata``, and relative poses computed
here with the ``kinematics`` library from a model built in the test. The compiled step is held to
the numpy reference under every condition at once in tests/test_native.py.
"""

import copy
import dataclasses
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import kinematics
from dualarm_gym.conditions import CONDITION_PRESETS, CONDITIONS, Conditions
from dualarm_gym.controller import tool_wrench
from dualarm_gym.errors import ConfigError
from dualarm_gym.robot import LWR_FRICTION, ROBOT_PRESETS
from dualarm_gym.tasks import TASKS

BACKENDS = ("native", "numpy")
ZERO = np.zeros(6, np.float32)
ALL = CONDITION_PRESETS["all"]


def _env(backend, conditions=None, task="table", **kwargs):
    kwargs.setdefault("force_noise", 0.0)
    env_id = {"table": "DualArmTable-v0", "cabinet": "DualArmCabinet-v0"}[task]
    return gym.make(env_id, backend=backend, conditions=conditions, **kwargs)


def _run(env, seed, steps, action=ZERO):
    obs, info = env.reset(seed=seed)
    rows = [obs]
    for _ in range(steps):
        rows.append(env.step(action)[0])
    return np.array(rows), info


def _fixed(**values):
    """Conditions drawn at exactly these values (degenerate ranges)."""
    return {name: (v, v) for name, v in values.items()}


def _surface_contacts(env):
    """MuJoCo's contacts of the stylus tip with the task's surfaces (current after a step)."""
    u = env.unwrapped
    state = u.task_state
    return [
        u.data.contact[i]
        for i in range(u.data.ncon)
        if {u.data.contact[i].geom1, u.data.contact[i].geom2} & {state.tool_geom}
        and {u.data.contact[i].geom1, u.data.contact[i].geom2} & set(state.surface_geoms)
    ]


def _start_gap(env):
    u = env.unwrapped
    state = u.task_state
    return min(
        mujoco.mj_geomDistance(u.model, u.data, state.tool_geom, g, 0.05, None) for g in state.surface_geoms
    )


# -- the table, the split, the draws ------------------------------------------------------------


def test_the_table_is_the_dataclass_and_the_preset_covers_it():
    names = [f.name for f in dataclasses.fields(Conditions)]
    assert [c.name for c in CONDITIONS] == names[:-1] and names[-1] == "heldout_fraction"
    part = ("part_offset", "part_tilt", "clearance")  # a held part's (the insertion's), not a surface's
    assert ALL.enabled == tuple(n for n in names[:-1] if n not in part)
    insertion = CONDITION_PRESETS["insertion"].enabled
    assert set(part) <= set(insertion) and not {"surface_offset", "surface_tilt"} & set(insertion)
    assert Conditions().enabled == () and CONDITION_PRESETS["none"] == Conditions()


@pytest.mark.parametrize("cond", CONDITIONS, ids=[c.name for c in CONDITIONS])
def test_heldout_ranges_are_disjoint_from_training(cond):
    """For every condition the two splits' parts do not overlap, and together they make the
    range; 400 draws of each split (every component) land in their own part only."""
    value, fraction = cond.documented, ALL.heldout_fraction
    train, heldout = cond.parts(value, "train", fraction), cond.parts(value, "heldout", fraction)
    rng = np.random.default_rng(0)
    draws = {
        s: np.ravel([cond.draw(value, s, fraction, rng) for _ in range(400)]) for s in ("train", "heldout")
    }
    if cond.scale == "integer":
        assert not set(train) & set(heldout) and set(train) | set(heldout) == set(
            range(value[0], value[1] + 1)
        )
        assert set(draws["train"]) == set(train) and set(draws["heldout"]) == set(heldout)
        return
    ((a, b),) = train
    (lo, left), (right, hi) = heldout
    assert (lo, hi) == pytest.approx(value) and lo < left <= a < b <= right < hi
    assert left == pytest.approx(a) and right == pytest.approx(b)  # they meet: the range is covered
    assert np.all((draws["train"] >= a) & (draws["train"] < b))
    assert np.all(
        ((draws["heldout"] >= lo) & (draws["heldout"] < left))
        | ((draws["heldout"] > right) & (draws["heldout"] <= hi))
    )
    assert np.any(draws["heldout"] < left) and np.any(draws["heldout"] > right)  # both ends


def test_the_nominal_conditions_are_in_the_training_part():
    """Training covers the nominal model and robot="fri" (docs/fri.md's values); what is held out
    lies beyond them on both sides (for the delay: no delay at all, and three cycles)."""
    fri = ROBOT_PRESETS["fri"]
    nominal = {
        "surface_friction": 0.3,
        "surface_stiffness": 1.0,
        "surface_damping": 1.0,
        "surface_offset": 0.0,
        "surface_tilt": 0.0,
        "tool_mass": 0.0,
        "base_offset": 0.0,
        "base_rotation": 0.0,
        "ft_bias": 0.0,
        **{name: getattr(fri, name) for name in ("delay_cycles", "cartesian_damping", "ft_cutoff_hz")},
        **{name: getattr(fri, name) for name in ("friction_scale", "model_error")},
        "part_offset": 0.0,
        "part_tilt": 0.0,
        "clearance": TASKS["insertion"].clearance,
    }
    assert list(nominal) == [c.name for c in CONDITIONS]
    for cond in CONDITIONS:
        train = cond.parts(cond.documented, "train", ALL.heldout_fraction)
        value = nominal[cond.name]
        assert value in train if cond.scale == "integer" else train[0][0] < value < train[0][1], cond.name


def test_the_log_conditions_split_in_log_space():
    stiffness = next(c for c in CONDITIONS if c.name == "surface_stiffness")
    ((a, b),) = stiffness.parts((0.25, 4.0), "train", 0.2)
    assert a == pytest.approx(0.25 * 16**0.1) and b == pytest.approx(4.0 / 16**0.1)


def test_the_draws_are_seeded_and_made_only_for_enabled_conditions():
    rng = lambda seed: np.random.default_rng(seed)  # noqa: E731
    a, b, c = ALL.draw("train", rng(1)), ALL.draw("train", rng(1)), ALL.draw("train", rng(2))
    assert list(a) == list(ALL.enabled)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
        if name != "delay_cycles":  # an integer of two training values may repeat
            assert np.all(np.asarray(a[name]) != np.asarray(c[name])), name
    # nothing enabled, nothing drawn: the generator is where it was
    g = rng(3)
    assert Conditions().draw("train", g) == {} and g.uniform() == rng(3).uniform()


# -- the env: seeded, reported, defaults unchanged ----------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_conditions_and_episode_other_seed_other(backend):
    env = _env(backend, "all", split="train", gains="tuned")
    first, info = _run(env, 5, 60)
    again, info_again = _run(_env(backend, "all", split="train", gains="tuned"), 5, 60)
    np.testing.assert_array_equal(first, again)
    for name, value in info["conditions"].items():
        np.testing.assert_array_equal(value, info_again["conditions"][name])
    other, info_other = _run(env, 6, 60)
    assert not np.array_equal(first, other)
    assert info_other["conditions"]["surface_stiffness"] != info["conditions"]["surface_stiffness"]
    # what the reset reports lies in the training part of each range
    for cond in (c for c in CONDITIONS if c.name in ALL.enabled):
        values = np.ravel(info["conditions"][cond.name])
        parts = cond.parts(cond.documented, "train", ALL.heldout_fraction)
        if cond.name == "ft_bias":  # the moments are reported as applied: 0.05 m times the draw
            values = values / np.array([1, 1, 1, 0.05, 0.05, 0.05])
        if cond.scale == "integer":
            assert set(values) <= set(parts), cond.name
        else:
            ((a, b),) = parts
            assert np.all((values >= a) & (values < b)), cond.name


@pytest.mark.parametrize("checker", ["gymnasium", "sb3"])
def test_env_checkers_pass_under_every_condition(checker):
    if checker == "sb3":
        from stable_baselines3.common.env_checker import check_env

        run = lambda env: check_env(env, warn=True)  # noqa: E731
    else:
        from gymnasium.utils.env_checker import check_env

        run = lambda env: check_env(env, skip_render_check=True)  # noqa: E731
    env = gym.make("DualArmCabinet-v0", episode_seconds=0.5, conditions="all", split="heldout")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run(env.unwrapped)


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_conditions_is_the_env_without_them(backend):
    """``conditions=None`` and the ``"none"`` preset draw nothing and report nothing: the episode
    is bit for bit the default env's (tests/test_fri.py also holds the default to episodes
    recorded before conditions existed)."""
    kwargs = {"gains": "tuned", "force_noise": 0.2}
    default, info = _run(gym.make("DualArmTable-v0", backend=backend, **kwargs), 2, 80)
    for conditions in (None, "none", Conditions()):
        got, got_info = _run(
            gym.make("DualArmTable-v0", backend=backend, conditions=conditions, **kwargs), 2, 80
        )
        np.testing.assert_array_equal(got, default)
        assert got_info.keys() == info.keys() and "conditions" not in info


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_second_episode_equals_a_fresh_env(backend):
    """Every setter starts from the nominal model: nothing of episode 1 carries into episode 2."""
    env = _env(backend, "all", gains="tuned")
    _run(env, 1, 40)
    second, _ = _run(env, 2, 40)
    fresh, _ = _run(_env(backend, "all", gains="tuned"), 2, 40)
    np.testing.assert_array_equal(second, fresh)


# -- each condition changes the physics the way it says -----------------------------------------


def _contact_rows(data):
    return [i for i in range(data.nefc) if data.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC]


@pytest.mark.parametrize("backend", BACKENDS)
def test_surface_stiffness_and_damping_set_mujocos_contact_dynamics_and_the_sink(backend):
    """MuJoCo's reference dynamics of the contact (``efc_KBIP``: stiffness K, damping B) scale as
    the condition says (K by the factor s, B by ζ √s, ζ the damping ratio, 1 nominally), and at
    the same force a stiffer surface lets the stylus sink less."""
    sinks, kb = {}, {}
    for s, z in ((1.0, 1.0), (0.25, 0.7), (4.0, 1.8)):
        env = _env(backend, _fixed(surface_stiffness=s, surface_damping=z), gains="tuned")
        _run(env, 0, 250)  # 2 s: pressing at -20 N after the 1 s ramp
        d = env.unwrapped.data
        rows = _contact_rows(d)
        assert rows, "the stylus presses on the table"
        kb[s] = d.efc_KBIP[rows[0], :2].copy(), z
        info = env.step(ZERO)[-1]
        assert info["contact_normal_force"] == pytest.approx(-20.0, abs=0.5)
        sinks[s] = -_surface_contacts(env)[0].dist
    (k0, b0), _ = kb[1.0]
    for s in (0.25, 4.0):
        (k, b), z = kb[s]
        assert k / k0 == pytest.approx(s, rel=1e-9) and b / b0 == pytest.approx(z * np.sqrt(s), rel=1e-9)
    assert sinks[4.0] < sinks[1.0] < sinks[0.25]
    assert sinks[0.25] - sinks[4.0] > 5e-4  # by more than half a millimetre


@pytest.mark.parametrize("task", ["table", "cabinet"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_tilted_surface_tilts_the_contact_normal_mujoco_measures(backend, task):
    """The contact normal MuJoCo computes while pressing is the nominal face normal rotated by
    the drawn tilt (the rotation vector θ₁ x_R + θ₂ z_R of the start's axes); the start gap stays."""
    tilt = (0.03, -0.02)
    env = _env(backend, {"surface_tilt": (min(tilt), max(tilt))}, task=task, gains="tuned")
    for seed in range(20):  # a seed whose two draws are apart enough to tell them from each other
        _, info = env.reset(seed=seed)
        theta = info["conditions"]["surface_tilt"]
        if abs(theta[0] - theta[1]) > 0.02:
            break
    u = env.unwrapped
    nominal = _env(backend, None, task=task)
    nominal.reset(seed=0)
    assert _start_gap(env) == pytest.approx(_start_gap(nominal), abs=1e-9)
    r_2 = u.data.site_xmat[u.cols.ref.ee_site].reshape(3, 3).copy()
    g = u.task_state.surface_geoms[0]
    r_g = nominal.unwrapped.data.geom_xmat[g].reshape(3, 3)
    n0 = r_g[:, np.argmax(np.abs(r_g.T @ r_2[:, 1]))]  # the nominal face's normal
    n0 = n0 * np.sign(n0 @ r_2[:, 1])
    vec = theta[0] * r_2[:, 0] + theta[1] * r_2[:, 2]
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, vec / np.linalg.norm(vec), np.linalg.norm(vec))
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    expected = rot.reshape(3, 3) @ n0
    body = u.model.geom_bodyid[g]
    r_body = u.data.xmat[body].reshape(3, 3).copy()
    for _ in range(250):
        env.step(ZERO)
    # door 2 yields a little into its stop under the stylus: its panel turns with the door
    turned = u.data.xmat[body].reshape(3, 3) @ r_body.T
    expected, n0 = turned @ expected, turned @ n0
    contacts = _surface_contacts(env)
    assert contacts
    normal = contacts[0].frame[:3]
    normal = normal * np.sign(normal @ expected)
    np.testing.assert_allclose(normal, expected, atol=1e-9)
    angle = np.arccos(np.clip(normal @ n0, -1, 1))
    assert angle == pytest.approx(np.linalg.norm(theta), rel=1e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_surface_offset_moves_where_the_stylus_meets_it(backend):
    """The start gap is the nominal one less the offset, and at the same pressing force the
    contact lies the offset further along the normal."""
    heights, gaps = {}, {}
    for offset in (0.0, -0.004, 0.0004):
        env = _env(backend, _fixed(surface_offset=offset), gains="tuned")
        _run(env, 0, 1)
        gaps[offset] = _start_gap(env)
        env.reset(seed=0)
        for _ in range(300):
            *_, info = env.step(ZERO)
        assert info["contact_normal_force"] == pytest.approx(-20.0, abs=0.5)
        heights[offset] = _surface_contacts(env)[0].pos[2]  # the table's normal is world z
    for offset in (-0.004, 0.0004):
        assert gaps[offset] == pytest.approx(gaps[0.0] - offset, abs=1e-9)
        assert heights[offset] - heights[0.0] == pytest.approx(offset, abs=5e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_surface_friction_is_the_contacts_friction_in_place_of_friction_range(backend):
    env = _env(backend, {"surface_friction": (0.1, 0.8)}, gains="tuned")
    _, info = env.reset(seed=4)
    mu = info["conditions"]["surface_friction"]
    assert info["friction"] == mu and 0.1 <= mu < 0.8 and not 0.25 <= mu <= 0.35
    for _ in range(200):
        env.step(ZERO)
    (con,) = _surface_contacts(env)
    assert con.friction[0] == mu  # what MuJoCo's contact uses (the larger of the two geoms')


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_heavier_tool_shifts_the_ft_reading_at_rest_by_its_weight(backend):
    """MuJoCo's sensor weighs the tool with the drawn mass; the F/T compensation keeps the nominal
    mass (the controller is not told), so the reading at rest is off by ``-Δm g`` (S2)."""
    dm = 0.25
    heavy, light = _env(backend, _fixed(tool_mass=dm)), _env(backend, None)
    obs_heavy, _ = heavy.reset(seed=0)
    obs_light, _ = light.reset(seed=0)
    u = heavy.unwrapped
    where = u.obs_layout.slices["wrench"]
    tool = u.cols.tool
    mass0 = light.unwrapped.model.body_mass[tool.tool_body]
    assert u.model.body_mass[tool.tool_body] == pytest.approx(mass0 + dm)
    r_s = u.data.site_xmat[tool.ft_site].reshape(3, 3)
    sensor = r_s @ u.data.sensordata[tool.force_adr : tool.force_adr + 3]  # flange on tool, world
    np.testing.assert_allclose(sensor, -(mass0 + dm) * u.model.opt.gravity, atol=1e-6)
    r_2 = u.data.site_xmat[u.cols.ref.ee_site].reshape(3, 3)
    shift = obs_heavy[where].astype(float) - obs_light[where].astype(float)
    np.testing.assert_allclose(shift[:3], r_2.T @ (-dm * u.model.opt.gravity), atol=1e-5)
    assert abs(shift[1]) == pytest.approx(dm * 9.81, rel=1e-3)  # y_R is up on the table


def _belief_model(model, side, offset, rotation):
    """The model the controller believes in, built here: the tool arm's base at its true pose
    times ``(exp(rotation), offset)`` in its own frame."""
    belief = copy.deepcopy(model)
    b = model.body(f"{side}_base").id
    r_local = np.empty(9)
    mujoco.mju_quat2Mat(r_local, model.body_quat[b])
    belief.body_pos[b] = model.body_pos[b] + r_local.reshape(3, 3) @ offset
    err = np.empty(4)
    mujoco.mju_axisAngle2Quat(err, rotation / np.linalg.norm(rotation), np.linalg.norm(rotation))
    mujoco.mju_mulQuat(belief.body_quat[b], model.body_quat[b], err)
    return belief


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_base_calibration_error_is_what_the_controller_believes_not_the_physics(backend):
    """The physics keeps its mounting (the start gap is the nominal one); the controller's
    relative pose is the one MuJoCo computes for the tool base moved by the drawn error: its start
    target, and the error it observes at every step, follow that pose, not the true one."""
    env = _env(backend, {"base_offset": (-0.002, 0.002), "base_rotation": (-0.005, 0.005)}, gains="tuned")
    _, info = env.reset(seed=3)
    u = env.unwrapped
    ref, tool = u.task.reference, u.task.tool
    drawn = info["conditions"]
    belief = _belief_model(u.model, tool, drawn["base_offset"], drawn["base_rotation"])
    nominal = _env(backend, None)
    nominal.reset(seed=3)
    assert _start_gap(env) == pytest.approx(_start_gap(nominal), abs=1e-12)

    def poses():
        d = mujoco.MjData(belief)
        d.qpos[:] = u.data.qpos
        mujoco.mj_kinematics(belief, d)
        return kinematics.relative_pose(belief, d, ref), kinematics.relative_pose(u.model, u.data, ref), d

    # the base relative pose 1T4 the belief model has: the true one times the error
    (p_b, _), (p_t, _), d = poses()
    r1, r4 = (d.xmat[belief.body(f"{s}_base").id].reshape(3, 3) for s in (ref, tool))
    t1, t4 = (u.data.xmat[u.model.body(f"{s}_base").id].reshape(3, 3) for s in (ref, tool))
    np.testing.assert_allclose(r1.T @ r4, (t1.T @ t4) @ _rot(drawn["base_rotation"]), atol=1e-12)
    np.testing.assert_allclose(u.task_state.p_rel0, p_b, atol=1e-12)  # the start it holds
    assert np.linalg.norm(p_b - p_t) > 1e-3  # the calibration error is millimetres at the tool
    where = u.obs_layout.slices["rel_pos_error"]
    for k in range(60):
        obs, *_ = env.step(ZERO)
        (p_b, _), (p_t, _), d = poses()
        target = u.task.target(u.task_state, u.time).p_rel
        np.testing.assert_allclose(obs[where], target - p_b, atol=2e-6, err_msg=f"step {k}")
        assert np.abs(obs[where] - (target - p_t)).max() > 5e-4
    # the F/T reading is turned into a wrench through the believed frames too
    wrench = tool_wrench(u.model, u.data, u.cols, None, d)
    np.testing.assert_allclose(obs[u.obs_layout.slices["wrench"]], wrench, atol=2e-5)


def _rot(vector):
    quat, mat = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(quat, vector / np.linalg.norm(vector), np.linalg.norm(vector))
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_start_bias_is_added_to_every_reading(backend):
    """The F/T reading at the start is the unbiased one plus the drawn bias (S2), and stays so:
    at every step it is the compensated MuJoCo reading at that state plus the bias."""
    biased, clean = _env(backend, {"ft_bias": (-2.0, 2.0)}), _env(backend, None)
    obs_b, info = biased.reset(seed=1)
    obs_c, _ = clean.reset(seed=1)
    bias = info["conditions"]["ft_bias"]
    u = biased.unwrapped
    where = u.obs_layout.slices["wrench"]
    assert np.abs(bias[:3]).max() > 0.5 and np.abs(bias[3:]).max() <= 0.1
    np.testing.assert_allclose(obs_b[where] - obs_c[where], bias, atol=1e-5)
    for _ in range(100):
        obs, *_ = biased.step(ZERO)
    np.testing.assert_allclose(obs[where], tool_wrench(u.model, u.data, u.cols) + bias, atol=2e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fri_effects_drawn_at_a_value_are_that_robot(backend):
    """The robot-side conditions set the episode's RobotConfig: drawn at fixed values, the episode
    is bit for bit that of a robot configured with them."""
    values = {"delay_cycles": 1, "cartesian_damping": 0.7, "ft_cutoff_hz": 30.0, "friction_scale": 1.0}
    kwargs = {"gains": "tuned", "friction_range": (0.3, 0.3)}
    action = np.full(6, 0.3, np.float32)
    drawn, info = _run(_env(backend, _fixed(**values), **kwargs), 0, 120, action)
    fixed, _ = _run(_env(backend, None, robot=values, **kwargs), 0, 120, action)
    np.testing.assert_array_equal(drawn, fixed)
    assert info["conditions"]["delay_cycles"] == 1 and type(info["conditions"]["delay_cycles"]) is int
    plain, _ = _run(_env(backend, None, **kwargs), 0, 120, action)
    assert not np.array_equal(drawn, plain)  # the effects act


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_drawn_friction_scale_scales_mujocos_joint_friction_and_damping(backend):
    """A drawn ``friction_scale`` reaches the joint friction MuJoCo integrates, not only the
    Stribeck term: on the FRI robot each arm joint's ``dof_frictionloss`` is ``s`` times the LWR's
    breakaway torque and its ``dof_damping`` the compiled damping plus ``s`` times its viscous
    friction, at two scales either side of the preset's 1 (so a scale left at 1 cannot pass)."""
    nominal = _env(backend).unwrapped.model  # the ideal robot: no joint friction added
    breakaway, viscous = np.array(LWR_FRICTION["breakaway"]), np.array(LWR_FRICTION["viscous"])
    for s in (0.4, 1.6):
        env = _env(backend, _fixed(friction_scale=s), robot="fri")
        _, info = env.reset(seed=0)
        u = env.unwrapped
        assert info["conditions"]["friction_scale"] == s
        for arm in u.cols.arm_dofs:
            np.testing.assert_allclose(u.model.dof_frictionloss[arm], s * breakaway, rtol=1e-12)
            np.testing.assert_allclose(
                u.model.dof_damping[arm] - nominal.dof_damping[arm], s * viscous, rtol=1e-12, atol=1e-15
            )
        # the same joint friction as a robot configured with that scale
        fixed = _env(backend, None, robot=dataclasses.replace(ROBOT_PRESETS["fri"], friction_scale=s))
        fixed.reset(seed=0)
        np.testing.assert_array_equal(u.model.dof_frictionloss, fixed.unwrapped.model.dof_frictionloss)
        np.testing.assert_array_equal(u.model.dof_damping, fixed.unwrapped.model.dof_damping)


def test_a_drawn_model_error_bounds_the_robot_models_errors():
    env = _env("numpy", {"model_error": (0.0, 0.1), "tool_mass": (0.2, 0.2)})
    seen = []
    for seed in range(5):
        _, info = env.reset(seed=seed)
        bound = info["conditions"]["model_error"]
        assert np.abs(info["robot_mass_error"]).max() <= bound
        seen.append(bound)
        robot = env.unwrapped.robot
        tool = list(robot.model_bodies).index(env.unwrapped.cols.tool.tool_body)
        # the robot's own model carries the nominal payload (it is not told of the heavier tool)
        assert robot.model_dyn.body_mass[robot.model_bodies[tool]] == pytest.approx(
            0.45 * (1 + info["robot_mass_error"][tool])
        )
    assert len(set(seen)) == 5


# -- settings ---------------------------------------------------------------------------------

REJECTED = [
    ({"split": "train"}, r"split='train' needs randomised conditions"),
    ({"conditions": "most"}, r"unknown conditions 'most'.*\['all', 'insertion', 'none'\]"),
    ({"conditions": {"friction": (0.1, 0.8)}}, r"unknown conditions \['friction'\]; valid names"),
    ({"conditions": "all", "split": "test"}, r"unknown split 'test'.*\['heldout', 'indist', 'train'\]"),
    ({"conditions": {"surface_friction": (0.8, 0.1)}}, r"conditions\.surface_friction .*low <= high"),
    ({"conditions": {"surface_friction": 0.3}}, r"conditions\.surface_friction must be \(low, high\)"),
    ({"conditions": {"surface_stiffness": (0.0, 2.0)}}, r"surface_stiffness is drawn log-uniformly"),
    ({"conditions": {"surface_stiffness": (1.0, 30.0)}}, r"contact time constant of 0\.001826 s, below two"),
    ({"conditions": {"surface_offset": (0.0, 0.002)}}, r"surface_offset .*below the start gap of 0\.98"),
    ({"conditions": {"tool_mass": (-0.5, 0.0)}}, r"tool_mass \(-0\.5, 0\.0\) would leave the 0\.45 kg tool"),
    ({"conditions": {"delay_cycles": (0.5, 2)}}, r"conditions\.delay_cycles must be two integers"),
    ({"conditions": {"delay_cycles": (1, 2)}, "split": "train"}, r"at least 3 values"),
    (
        {"conditions": {"tool_mass": (0.1, 0.1)}, "split": "heldout"},
        r"a split needs a range of positive width",
    ),
    ({"conditions": {"heldout_fraction": 1.0}}, r"heldout_fraction must be a number in \(0, 1\)"),
]


@pytest.mark.parametrize(("settings", "message"), REJECTED, ids=[repr(s) for s, _ in REJECTED])
def test_a_wrong_condition_is_rejected_naming_it(settings, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("DualArmTable-v0", backend="numpy", **settings)
