"""The tasks on the other arms (``gym.make(..., robot_model=...)``), on the path a user runs.

Each robot pair is checked as the LWR pair is: the start poses against the LWR pair's own
end-effector poses, the env checkers, the applied torque against the paper's law through the
library's Jacobian, the null-space torque against ``J_R M⁻¹ Δτ = 0`` (a 6-dimensional null space
on the UR5e pair), the compiled step against the numpy reference over whole episodes, and the
tuned preset's force tracking on the table; the F/T reading against MuJoCo's contact forces is
``test_control.py``'s test, run on every pair.
"""

import dataclasses
import pickle
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import data_at, measured_step

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import kinematics, robots
from dualarm_gym.controller import GAIN_PRESETS
from dualarm_gym.errors import ConfigError
from dualarm_gym.model import arm_index

ARMS = (*robots.ARM_MODELS, *robots.MIXED_PAIRS)
ENVS = {"table": "DualArmTable-v0", "cabinet": "DualArmCabinet-v0"}
JOINTS = {"panda": (7, 7), "iiwa": (7, 7), "ur5e": (6, 6), "iiwa_ur5e": (7, 6)}  # left, right
NO_NULL = dataclasses.replace(GAIN_PRESETS["paper"], null_kp=(0.0,) * 6, null_kd=(0.0,) * 6)
# the FRI robot side without the LWR's joint friction: Cartesian damping, a command delay, the
# filtered F/T sensor (docs/fri.md)
FRI_NO_FRICTION = {"cartesian_damping": 0.7, "delay_cycles": 1, "ft_cutoff_hz": 100.0}


def _env(arm, task="table", **kwargs):
    return gym.make(ENVS[task], robot_model=arm, **kwargs)


def _ee_poses(env):
    u = env.unwrapped
    return {
        side: (
            u.data.site_xpos[arm_index(u.model, side).ee_site].copy(),
            u.data.site_xmat[arm_index(u.model, side).ee_site].reshape(3, 3).copy(),
        )
        for side in ("left", "right")
    }


@pytest.mark.parametrize("task", ENVS)
@pytest.mark.parametrize("arm", ARMS)
def test_start_poses_put_each_end_effector_where_the_lwr_pair_starts(arm, task):
    """After reset each stylus tip site has the LWR pair's world position (1e-8 m) and
    orientation (1e-8 rad), with every joint inside its range."""
    lwr = _env("lwr", task, force_noise=0.0)
    lwr.reset(seed=0)
    env = _env(arm, task, force_noise=0.0)
    env.reset(seed=0)
    want, got = _ee_poses(lwr), _ee_poses(env)
    for side in ("left", "right"):
        np.testing.assert_allclose(got[side][0], want[side][0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(got[side][1], want[side][1], rtol=0, atol=1e-8)
    model, data = env.unwrapped.model, env.unwrapped.data
    for side, joints in zip(("left", "right"), JOINTS[arm], strict=True):
        idx = arm_index(model, side)
        assert idx.n_joints == joints
        lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
        q = data.qpos[idx.qpos_adr]
        assert np.all(q > lo) and np.all(q < hi)


@pytest.mark.parametrize("arm", ARMS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(arm):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    for task in ENVS:
        env = _env(arm, task, episode_seconds=0.5)
        n = sum(JOINTS[arm])
        assert env.observation_space.shape == (22 + 2 * n,)
        assert env.unwrapped.observation_structure["joint_pos"] == n
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            gym_check(env.unwrapped, skip_render_check=True)
            sb3_check(env.unwrapped, warn=True)


@pytest.mark.parametrize("arm", ARMS)
def test_zero_action_applies_the_paper_law(arm):
    """Under the zero action (paper gains, no null-space law, 1 kHz) the applied torque is
    ``J_Rᵀ F_R``: ``F_R`` from the observation (K e on the motion axes, 0.2 (F_des - F) on
    ``y_R``), ``J_R`` from the kinematics library, the torque from MuJoCo's ``qfrc_actuator``."""
    for backend in ("native", "numpy"):
        env = _env(arm, control_hz=1000, gains=NO_NULL, backend=backend, force_noise=0.0)
        obs, _ = env.reset(seed=1)
        model = env.unwrapped.model
        dofs = kinematics.relative_dofs(model, "left")
        assert len(dofs) == sum(JOINTS[arm])
        for k in range(400):
            new_obs, tau, before = measured_step(env)
            if k % 40 == 0:
                o = obs.astype(float)
                wrench = np.array([200.0, 200.0, 200.0, 100.0, 100.0, 100.0]) * o[0:6]
                wrench[1] = 0.2 * (o[18] - o[13])
                jac = kinematics.relative_jacobian(model, before, "left", True)
                expected = jac.T @ wrench
                np.testing.assert_allclose(
                    tau[dofs], expected, rtol=0, atol=1e-5 * (1e-3 + np.abs(expected).max())
                )
                others = np.setdiff1d(np.arange(model.nv), dofs)
                assert np.abs(tau[others]).max(initial=0.0) == 0.0
            obs = new_obs
        assert abs(obs[18]) > 1.0  # the force axis was exercised


@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
@pytest.mark.parametrize("arm", ARMS)
def test_null_space_torque_causes_no_relative_acceleration(arm, jacobian):
    """The torque the null-space law adds, at one moving state, satisfies ``J_R M⁻¹ Δτ = 0``
    (M from ``mj_fullM``) and is not zero; on the UR5e pair (6 + 6 joints) the null space of
    ``J_R`` is 6-dimensional, as many dimensions as the reference arm's pose task (7 on the mixed
    7 + 6 pair)."""
    taus = []
    for gains in ("paper", NO_NULL):
        env = _env(arm, control_hz=1000, gains=gains, jacobian=jacobian, force_noise=0.0)
        env.reset(seed=2)
        u = env.unwrapped
        u.data.qvel[:] = np.random.default_rng(0).normal(size=u.model.nv) * 0.3
        mujoco.mj_forward(u.model, u.data)
        _, tau, before = measured_step(env)
        taus.append(tau)
    model = u.model
    delta = taus[0] - taus[1]
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, before, mass)
    minv_delta = np.linalg.solve(mass, delta)
    jac = kinematics.relative_jacobian(model, before, "left", jacobian == "JR")
    rel_accel = jac @ minv_delta[kinematics.relative_dofs(model, "left")]
    assert np.linalg.norm(delta) > 1.0
    assert np.linalg.norm(rel_accel) <= 1e-8 * np.linalg.norm(jac, 2) * np.linalg.norm(minv_delta)
    assert jac.shape[1] - np.linalg.matrix_rank(jac) == sum(JOINTS[arm]) - 6


@pytest.mark.parametrize("task", ENVS)
@pytest.mark.parametrize("arm", ARMS)
def test_compiled_episode_equals_the_numpy_reference(arm, task):
    """A whole episode (3 s, to its truncation) of random actions on the FRI robot side (no joint
    friction) and randomised tool mass: the compiled step and the numpy reference agree at every
    step (float32 rounding of the observation; the reward and the contact force to 1e-9
    relative)."""
    runs = {}
    for backend in ("native", "numpy"):
        env = _env(
            arm,
            task,
            gains="tuned",
            backend=backend,
            robot=FRI_NO_FRICTION,
            conditions={"tool_mass": (-0.2, 0.2)},
            episode_seconds=3.0,
        )
        assert env.unwrapped.backend == backend
        env.reset(seed=4)
        rng = np.random.default_rng(0)
        rows = []
        for k in range(375):
            obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
            rows.append((obs, reward, info["contact_normal_force"], info["in_contact"]))
            assert not term and trunc == (k == 374)
        runs[backend] = rows
    for (o1, r1, f1, c1), (o2, r2, f2, c2) in zip(runs["native"], runs["numpy"], strict=True):
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-6)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-9)
        assert f1 == pytest.approx(f2, rel=1e-9, abs=1e-9)
        assert c1 == c2
    assert any(c for *_, c in runs["native"])  # the stylus touched


@pytest.mark.parametrize("arm", ARMS)
def test_tuned_jr_tracks_the_table_force_within_1_n(arm):
    """The tuned preset with ``J_R`` holds -20 N on the table: the contact force's RMSE after the
    1 s ramp and 1 s of settling is below 1 N over a 10 s episode, with the stylus in contact
    throughout and the relative motion tracked within 1 cm."""
    env = _env(arm, gains="tuned", jacobian="JR")
    env.reset(seed=0)
    forces, errors, contact = [], [], []
    for k in range(env.unwrapped.max_steps):
        _, _, term, trunc, info = env.step(np.zeros(6, np.float32))
        assert not term and not info["diverged"]
        if k * env.unwrapped.dt >= 2.0:
            forces.append(info["contact_normal_force"])
            errors.append(info["rel_pos_error"])
            contact.append(info["in_contact"])
    rmse = float(np.sqrt(np.mean((np.array(forces) + 20.0) ** 2)))
    assert rmse < 1.0, rmse
    assert all(contact)
    errors = np.abs(np.array(errors))
    assert errors[:, [0, 2]].max() < 0.01


def test_robot_model_is_checked_with_a_clear_error():
    with pytest.raises(
        ConfigError, match=r"robot_model.*'kuka'.*\['lwr', 'panda', 'iiwa', 'ur5e'\]|robot_model.*'kuka'"
    ):
        gym.make("DualArmTable-v0", robot_model="kuka")
    with pytest.raises(ConfigError, match="joint friction figures are the KUKA LWR"):
        gym.make("DualArmTable-v0", robot_model="ur5e", robot="fri")
    with pytest.raises(ConfigError, match="joint friction figures are the KUKA LWR"):
        gym.make("DualArmTable-v0", robot_model="panda", conditions="all")
    with pytest.raises(ConfigError, match="mobile_table.*no start poses"):
        gym.make("DualArmMobileTable-v0", robot_model="iiwa")


def test_the_lwr_model_is_the_default_and_unchanged():
    """``robot_model="lwr"`` is the default: the same model file and the same episode."""
    default, lwr = gym.make("DualArmTable-v0"), gym.make("DualArmTable-v0", robot_model="lwr")
    assert default.unwrapped.config.robot_model == "lwr"
    runs = []
    for env in (default, lwr):
        obs, _ = env.reset(seed=5)
        runs.append([obs] + [env.step(np.full(6, 0.3, np.float32))[0] for _ in range(50)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    assert (
        default.unwrapped.model.nq == 14
        and default.unwrapped.model.nbody == dualarm_gym.load_model("table").nbody
    )


@pytest.mark.parametrize("arm", ARMS)
def test_solve_start_pose_reaches_a_reachable_pose(arm):
    """The library's IK reaches the pose of a random configuration from another start."""
    model = robots.scene_model(arm, "table")
    idx = arm_index(model, "right")
    rng = np.random.default_rng(3)
    lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
    q_true = rng.uniform(0.6 * lo, 0.6 * hi)
    qpos = model.qpos0.copy()
    qpos[idx.qpos_adr] = q_true
    data = data_at(model, qpos, np.zeros(model.nv))
    p, r = data.site_xpos[idx.ee_site].copy(), data.site_xmat[idx.ee_site].reshape(3, 3).copy()
    q = robots.solve_start_pose(model, "right", p, r, q_true + 0.1)
    qpos[idx.qpos_adr] = q
    data = data_at(model, qpos, np.zeros(model.nv))
    np.testing.assert_allclose(data.site_xpos[idx.ee_site], p, rtol=0, atol=1e-9)
    np.testing.assert_allclose(data.site_xmat[idx.ee_site].reshape(3, 3), r, rtol=0, atol=1e-9)
    with pytest.raises(ConfigError, match="joint angles"):
        robots.solve_start_pose(model, "right", p, r, np.zeros(3))


def _random_data(model, rng):
    data = mujoco.MjData(model)
    for side in ("left", "right"):
        idx = arm_index(model, side)
        lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
        data.qpos[idx.qpos_adr] = rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5))
    mujoco.mj_forward(model, data)
    return data


@pytest.mark.parametrize("reference", ["left", "right"])
@pytest.mark.parametrize("arm", ("lwr", *ARMS))
def test_relative_jacobian_agrees_with_minks_relative_frame_task(arm, reference):
    """``J_R`` against mink's ``RelativeFrameTask`` (the tool's end-effector site relative to
    the reference's), an independent implementation: at the target (zero error, ``jlog = I``)
    mink's Jacobian is the relative body twist in the tool frame's coordinates, so
    ``J_R = diag(R_23, R_23) J_mink`` (1e-9). ``J'_R`` differs from it in the reference columns,
    by exactly the missing ``Ψ`` (eq. 3)."""
    mink = pytest.importorskip("mink")
    model = robots.scene_model(arm, "table")
    tool = "right" if reference == "left" else "left"
    ref_idx, tool_idx = arm_index(model, reference), arm_index(model, tool)
    task = mink.RelativeFrameTask(
        model.site(tool_idx.ee_site).name, "site", model.site(ref_idx.ee_site).name, "site", 1.0, 1.0
    )
    rng = np.random.default_rng(12)
    dofs = kinematics.relative_dofs(model, reference)
    n_ref = ref_idx.n_joints
    for _ in range(5):
        data = _random_data(model, rng)
        configuration = mink.Configuration(model, data.qpos.copy())
        task.set_target_from_configuration(configuration)
        jac_mink = task.compute_jacobian(configuration)[:, dofs]
        _, r_23 = kinematics.relative_pose(model, data, reference)
        expected = np.vstack([r_23 @ jac_mink[:3], r_23 @ jac_mink[3:]])
        jac = kinematics.relative_jacobian(model, data, reference, True)
        np.testing.assert_allclose(jac, expected, rtol=0, atol=1e-9)
        jac_prime = kinematics.relative_jacobian(model, data, reference, False)
        np.testing.assert_array_equal(jac_prime[:, n_ref:], jac[:, n_ref:])
        p_23, _ = kinematics.relative_pose(model, data, reference)
        psi = kinematics.wrench_transformation_matrix(p_23)
        np.testing.assert_allclose(jac[:, :n_ref], psi @ jac_prime[:, :n_ref], rtol=0, atol=1e-12)
        assert np.abs(jac_prime - expected).max() > 1e-3


# --- bring your own dual-arm (docs/robots.md) -------------------------------------------------

ROBOTS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "robots.md"


def _page_example() -> str:
    """The Python block of the page's "Bring your own dual-arm" section."""
    text = ROBOTS_PAGE.read_text()
    section = text.split("## Bring your own dual-arm", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.fixture()
def own_robot(monkeypatch):
    """The page's example run from the checkout's root, its robot registered for this test only."""
    monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
    monkeypatch.chdir(ROBOTS_PAGE.parents[1])
    namespace: dict = {}
    exec(compile(_page_example(), str(ROBOTS_PAGE), "exec"), namespace)  # noqa: S102
    return namespace


def test_the_pages_example_builds_an_env_from_a_users_mjcf_and_description(own_robot):
    """The example registers a 6 + 6 robot whose names are its own; its env passes both checkers,
    holds -20 N within 1 N RMSE (contact force, after 2 s) and its two backends agree."""
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    assert abs(own_robot["info"]["contact_normal_force"] + 20.0) < 1.0  # what the example printed
    env = gym.make("DualArmTable-v0", robot_model="toy_pair", gains="tuned", episode_seconds=0.5)
    model = env.unwrapped.model
    assert model.joint(arm_index(model, "left").joint_names[0]).name == "arm_a_shoulder_pan"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)
    runs = {}
    for backend in ("native", "numpy"):
        env = gym.make("DualArmTable-v0", robot_model="toy_pair", gains="tuned", backend=backend)
        env.reset(seed=0)
        forces = []
        for _ in range(env.unwrapped.max_steps):
            _, _, term, _, info = env.step(np.zeros(6, np.float32))
            assert not term
            forces.append(info["contact_normal_force"])
        runs[backend] = np.array(forces)
    settled = runs["native"][int(2.0 / env.unwrapped.dt) :]
    assert np.sqrt(np.mean((settled + 20.0) ** 2)) < 1.0
    np.testing.assert_allclose(runs["native"], runs["numpy"], rtol=1e-6, atol=1e-6)
    # a copy (a new MjModel) keeps the description
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    copy.reset(seed=0)
    copy.step(np.zeros(6, np.float32))


def test_a_description_that_does_not_fit_the_file_names_what_is_wrong(own_robot):
    pair = own_robot["pair"]
    bad = dataclasses.replace(
        pair, right=dataclasses.replace(pair.right, ft_site="arm_b_wrist", tip_geom="arm_b_stylus")
    )
    robot = robots.DualArmRobot(
        "bad_pair",
        scenes={"table": own_robot["xml"]},
        start_poses={"table": own_robot["start"]},
        description=bad,
    )
    with pytest.raises(
        dualarm_gym.DualArmError, match=r"site 'arm_b_wrist'.*\n.*geom 'arm_b_stylus'|geom 'arm_b_stylus'"
    ):
        robots.register_robot(robot)
    short = {"left": own_robot["start"]["left"][:5], "right": own_robot["start"]["right"]}
    with pytest.raises(ConfigError, match="start pose 'left' has 5 angles, the arm 6 joints"):
        robots.register_robot(dataclasses.replace(robot, description=pair, start_poses={"table": short}))
    with pytest.raises(ConfigError, match="exists"):
        robots.register_robot(dataclasses.replace(robot, name="toy_pair", description=pair))
    with pytest.raises(ConfigError, match="no start poses"):
        gym.make("DualArmCabinet-v0", robot_model="toy_pair")


def test_the_batched_vector_env_runs_the_mixed_pair_as_gym_make_does():
    """``gym.make_vec`` of the 7 + 6 pair: env ``i`` gives exactly the episode of ``gym.make``
    reset with ``seed + i``."""
    vec = gym.make_vec("DualArmTable-v0", num_envs=3, robot_model="iiwa_ur5e", gains="tuned")
    single = gym.make("DualArmTable-v0", robot_model="iiwa_ur5e", gains="tuned")
    obs, _ = vec.reset(seed=10)
    one, _ = single.reset(seed=12)
    np.testing.assert_array_equal(obs[2], one)
    rng = np.random.default_rng(1)
    for _ in range(100):
        actions = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        obs, *_ = vec.step(actions)
        one, *_ = single.step(actions[2])
        np.testing.assert_array_equal(obs[2], one)
    assert obs.shape == (3, 22 + 2 * 13)


def test_the_shipped_panda_residual_is_30_percent_below_the_analytic_jr():
    """The residual PPO policy of the Panda pair (``agents/pretrained/panda_table_JR``, trained by
    ``dualarm-train`` on ``robot_model="panda"``) loads with its env and, on held-out seed 1000,
    holds the table's force at least 30 % closer than the analytic ``J_R`` it sits on (contact
    force RMSE after the 1 s ramp; measured over 20 seeds: 59 % closer)."""
    pytest.importorskip("stable_baselines3")
    from dualarm_gym import agents

    agent = agents.load(agents.PRETRAINED_DIR / "panda_table_JR")
    assert agent.env_id == "DualArmTable-v0" and agent.env_kwargs["robot_model"] == "panda"
    rmse = {}
    for name in ("analytic", "residual"):
        env = gym.make(agent.env_id, **agent.env_kwargs)
        obs, _ = env.reset(seed=1000)
        forces = []
        for k in range(env.unwrapped.max_steps):
            if name == "residual":
                action, _ = agent.predict(obs, deterministic=True)
            else:
                action = np.zeros(6, np.float32)
            obs, _, term, _, info = env.step(action)
            assert not term
            if k * env.unwrapped.dt > 1.0:
                forces.append(info["contact_normal_force"])
        rmse[name] = float(np.sqrt(np.mean((np.array(forces) + 20.0) ** 2)))
    assert rmse["residual"] <= 0.7 * rmse["analytic"], rmse


def test_a_robot_object_is_registered_and_then_named(own_robot):
    """``gym.make(..., robot_model=DualArmRobot(...))``: the env registers the robot (once) and
    runs it as its name does; another robot under a taken name is refused."""
    robot = robots.get_robot("toy_pair")
    named = gym.make("DualArmTable-v0", robot_model="toy_pair", episode_seconds=0.2)
    again = dataclasses.replace(robot, name="toy_pair_2")
    given = gym.make("DualArmTable-v0", robot_model=again, episode_seconds=0.2)
    assert given.unwrapped.config.robot_model == "toy_pair_2" and robots.get_robot("toy_pair_2") is again
    obs = [env.reset(seed=3)[0] for env in (named, given)]
    np.testing.assert_array_equal(obs[0], obs[1])
    gym.make("DualArmTable-v0", robot_model=again)  # the same robot again: fine
    with pytest.raises(ConfigError, match="exists"):
        gym.make("DualArmTable-v0", robot_model=dataclasses.replace(again, start_poses={}))
