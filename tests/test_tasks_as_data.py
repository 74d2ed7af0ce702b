"""Tasks as data: a new task is one Python entry and one MJCF file, its trajectory a Python
function that both backends follow through the episode's target table, its success a box both
backends check; a task the compiled step cannot run is refused with the reason."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from test_native import _assert_same_rollout, _rollout

import dualarm_gym
from dualarm_gym import layout, tasks
from dualarm_gym.envs import DualArmEnv, DualArmVectorEnv
from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import ConfigError

# A scene of its own: a slab 5 cm higher and slightly tilted, where the table was (a new file,
# which includes the robot by its absolute path).
_SLAB_SCENE = """<mujoco model="dualarm_slab">
  <include file="{robot}"/>
  <worldbody>
    <light pos="0 -1.5 3" dir="0 0.5 -1" directional="true"/>
    <body name="slab" pos="-0.3 0.55 0.8">
      <geom name="slab_top" type="box" size="0.6 0.35 0.02" pos="0 0 -0.02" contype="1" conaffinity="2"
            friction="0.3 0.005 0.0001" solref="0.01 1" solimp="0 0.9 0.005"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def registry():
    """The task and trajectory tables and Gymnasium's registry as they were, after the test."""
    saved = dict(tasks.TASKS), dict(tasks.SCENES), dict(tasks.TRAJECTORIES)
    saved_ids = set(gym.registry)
    yield tasks
    for table, old in zip((tasks.TASKS, tasks.SCENES, tasks.TRAJECTORIES), saved, strict=True):
        table.clear()
        table.update(old)
    for env_id in set(gym.registry) - saved_ids:
        del gym.registry[env_id]


def _circle(task, t):
    """A kind no backend has code for: a 1 cm circle in the relative x-z plane at ω."""
    r, w = 0.01, task.omega
    shift, velocity = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    shift[:, 0], shift[:, 2] = r * np.sin(w * t), r * (np.cos(w * t) - 1.0)
    velocity[:, 0], velocity[:, 2] = r * w * np.cos(w * t), -r * w * np.sin(w * t)
    return shift, velocity


def _stepped(task: str, steps: int, seed: int = 0) -> DualArmEnv:
    """A native env of ``task`` after ``steps`` zero-action steps."""
    env = DualArmEnv(task=task, backend="native")
    env.reset(seed=seed)
    for _ in range(steps):
        env.step(np.zeros(6, np.float32))
    return env


def _slab_task(tmp_path, **changes):
    scene = tmp_path / "scene_slab.xml"
    scene.write_text(_SLAB_SCENE.format(robot=ASSETS_DIR / "robot.xml"))
    fields = {"name": "slab", "scene": str(scene), "surfaces": ("slab_top",), "env_id": "DualArmSlab-v0",
              "trajectory": "circle", "force": -15.0, "description": "circles on a slab"}  # fmt: skip
    return dataclasses.replace(tasks.TASKS["table"], **{**fields, **changes})


def test_a_new_task_is_one_entry_and_one_file_on_both_backends(registry, tmp_path):
    """One registered trajectory kind, one Task entry, one MJCF file: ``gym.make`` and
    ``gym.make_vec`` build it, and the compiled step and the numpy reference run the same episodes
    (with random residual actions), following the new kind's target."""
    registry.register_trajectory("circle", _circle)
    registry.register_task(_slab_task(tmp_path))
    env = gym.make("DualArmSlab-v0")
    assert env.unwrapped.backend == "native" and env.unwrapped.task.surfaces == ("slab_top",)
    env.close()
    vec = gym.make_vec("DualArmSlab-v0", num_envs=2)
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6), np.float32))
    vec.close()
    _assert_same_rollout(
        _rollout("numpy", "slab", "JR", "tuned", 200), _rollout("native", "slab", "JR", "tuned", 200)
    )
    # the compiled step tracks the kind's target: the relative x target after k steps, from _circle
    env = _stepped("slab", 300, seed=2)
    expected = env.task_state.p_rel0[0] + 0.01 * np.sin(env.task.omega * env.time)
    assert env.native.ctx.t_p_rel[0] == pytest.approx(expected, abs=1e-12)
    assert abs(expected - env.task_state.p_rel0[0]) > 5e-3  # the circle has moved it
    env.close()


def test_a_subclass_overriding_target_table_is_followed_by_both_backends(registry):
    class Faster(tasks.Task):
        def target_table(self, state, times):
            return super().target_table(state, 2.0 * np.asarray(times))

    registry.register_task(
        Faster(**{**dataclasses.asdict(tasks.TASKS["table"]), "name": "fast", "env_id": None})
    )
    _assert_same_rollout(
        _rollout("numpy", "fast", "JR", "tuned", 150), _rollout("native", "fast", "JR", "tuned", 150)
    )
    env = _stepped("fast", 100)
    dz, _ = tasks.TASKS["table"].z_offset(2.0 * env.time)
    assert env.native.ctx.t_p_rel[2] == pytest.approx(env.task_state.p_rel0[2] + dz, abs=1e-12)
    env.close()


def test_a_hook_the_compiled_step_computes_itself_is_refused_with_the_reason(registry):
    class Rewarded(tasks.Task):
        def reward(self, *args, **kwargs):
            reward, terms = super().reward(*args, **kwargs)
            return reward + 1.0, terms

    registry.register_task(
        Rewarded(**{**dataclasses.asdict(tasks.TASKS["table"]), "name": "plus", "env_id": None})
    )
    with pytest.raises(ConfigError, match=r"overrides \['reward'\].*backend='numpy'"):
        DualArmEnv(task="plus", backend="native")
    env = DualArmEnv(task="plus", backend="numpy")  # the reference runs the hook
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(6, np.float32))
    plain = DualArmEnv(task="table", backend="numpy")
    plain.reset(seed=0)
    _, plain_reward, *_ = plain.step(np.zeros(6, np.float32))
    assert reward == pytest.approx(plain_reward + 1.0)
    with pytest.warns(RuntimeWarning, match="overrides"):
        auto = DualArmEnv(task="plus")
    assert auto.backend == "numpy"
    for e in (env, plain, auto):
        e.close()


def test_a_subclass_overriding_target_is_a_type_error():
    """Neither backend steps with ``Task.target`` (both read the table), so an override of it
    would be ignored: it is refused at class creation."""
    with pytest.raises(TypeError, match="target_table"):

        class Late(tasks.Task):  # noqa: F841
            def target(self, state, t):
                return super().target(state, t)


def _register_reach(registry, tmp_path) -> tasks.Success:
    """Register ``"reach"``: the slab task on eq. (15), succeeding when the tool's end-effector is
    3 cm beyond its start along -z_R (eq. (15)'s first swing takes it there); returns the box."""
    probe = DualArmEnv(task="table", backend="numpy")
    probe.reset(seed=0)
    z0 = probe.task_state.p_rel0[2]
    probe.close()
    box = tasks.Success(
        site="right_ee", frame="left_ee", low=(-1.0, -1.0, z0 - 1.0), high=(1.0, 1.0, z0 - 0.03)
    )
    registry.register_task(_slab_task(tmp_path, trajectory="eq15", env_id=None, success=box, name="reach"))
    return box


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_success_ends_the_episode_where_the_physics_reaches_the_box(registry, tmp_path, backend):
    """A Success box on the tool end-effector's position in the reference end-effector's frame:
    the episode is ``terminated`` with ``info["is_success"]`` at the first step where that
    position, read here from MuJoCo's site poses, lies in the box, and not before."""
    box = _register_reach(registry, tmp_path)
    env = DualArmEnv(task="reach", backend=backend)
    _, info = env.reset(seed=0)
    d = env.data
    ended = None
    for k in range(3000):
        _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        r2 = d.site_xmat[env.model.site("left_ee").id].reshape(3, 3)
        local = r2.T @ (
            d.site_xpos[env.model.site("right_ee").id] - d.site_xpos[env.model.site("left_ee").id]
        )
        inside = bool(np.all(local >= box.low) and np.all(local <= box.high))
        assert info["is_success"] == inside == terminated, k
        assert not truncated
        if terminated:
            ended = k
            break
    assert ended is not None and ended > 100, "eq. (15)'s swing reaches the box mid-episode"
    assert info["reward_end"] == 0.0 and not info["contact_lost"]
    env.close()


def test_success_is_the_same_step_on_both_backends_and_in_the_vector_env(registry, tmp_path):
    _register_reach(registry, tmp_path)
    ends = {}
    for backend in ("numpy", "native"):
        env = DualArmEnv(task="reach", backend=backend)
        env.reset(seed=4)
        for k in range(3000):
            *_, terminated, _, info = env.step(np.zeros(6, np.float32))
            if terminated:
                ends[backend] = (k, info["is_success"])
                break
        env.close()
    assert ends["numpy"] == ends["native"] and ends["native"][1]
    vec = DualArmVectorEnv(2, task="reach", autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    vec.reset(seed=[4, 4])
    for _ in range(ends["native"][0] + 1):
        _, _, terminations, _, infos = vec.step(np.zeros((2, 6), np.float32))
    assert terminations.all() and infos["final_info"]["is_success"].all()
    vec.close()


def test_a_task_without_success_has_no_is_success_key():
    """SB3 and Gymnasium's wrappers log a success rate where ``is_success`` is present: a force
    tracking task has none to log."""
    env = DualArmEnv(task="table")
    env.reset(seed=0)
    *_, info = env.step(np.zeros(6, np.float32))
    assert "is_success" not in info
    env.close()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"low": (0.0, 0.0)}, "3 finite"),
        ({"high": (0.0, 0.0, float("nan"))}, "3 finite"),
        ({"low": (1.0, 0.0, 0.0)}, "must not exceed"),
    ],
)
def test_a_success_box_checks_its_corners(changes, message):
    fields = {"site": "right_ee", "frame": "left_ee", "low": (0.0, 0.0, 0.0), "high": (0.5, 0.5, 0.5)}
    with pytest.raises(ConfigError, match=message):
        tasks.Success(**{**fields, **changes})


def test_register_trajectory_names_what_is_wrong(registry):
    with pytest.raises(ConfigError, match="exists"):
        registry.register_trajectory("eq15", _circle)
    with pytest.raises(ConfigError, match="function"):
        registry.register_trajectory("nothing", 3.0)
    with pytest.raises(ConfigError, match="trajectory"):
        dataclasses.replace(tasks.TASKS["table"], trajectory="circle")


def test_the_target_table_is_what_the_step_tracks():
    """The table's rows are the task's formulas (eq. 15, the force ramp, the cabinet's null-space
    travel), written here from the paper, and the phase the observation shows."""
    task = tasks.TASKS["cabinet"]
    env = DualArmEnv(task="cabinet", backend="numpy")
    env.reset(seed=0)
    state = env.task_state
    t = np.array([0.0, 0.5, 2.0, 7.3])
    table = task.target_table(state, t)
    a, w, phi = 0.5, 0.15 * np.pi, np.radians(10.0)
    np.testing.assert_allclose(
        table[:, 2] - state.p_rel0[2], a * (np.cos(w * t) - np.cos(w * t - phi)), atol=1e-15
    )
    np.testing.assert_allclose(table[:, layout.TARGET["force"].start], [0.0, -15.0, -30.0, -30.0])
    travel = 0.10 * 0.5 * (1 - np.cos(w * t))
    np.testing.assert_allclose(
        table[:, layout.TARGET["p_null"]], state.p_null0 + travel[:, None] * state.r_null0[:, 1]
    )
    obs, *_ = env.step(np.zeros(6, np.float32))
    phase = obs[env.obs_layout.slices["phase"]]
    np.testing.assert_allclose(phase, [np.sin(w * env.dt), np.cos(w * env.dt)], atol=1e-7)
    env.close()


def test_stepping_past_the_time_limit_holds_the_last_target():
    env = DualArmEnv(task="table", episode_seconds=0.1, backend="native")
    env.reset(seed=0)
    for _ in range(env.max_steps + 5):
        env.step(np.zeros(6, np.float32))
    last = env._targets[-1]
    np.testing.assert_array_equal(env.native.ctx.t_p_rel[:3], last[layout.TARGET["p_rel"]])
    env.close()


def test_the_env_pages_read_each_task_s_description():
    from dualarm_gym.envs import pages

    for name, task in dualarm_gym.tasks.TASKS.items():
        assert task.description, name
        if task.env_id is not None:
            assert pages._md(task.description) in pages.env_page(task.env_id), name
