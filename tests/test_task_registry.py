"""Tasks as data: a task added to a temporary registry runs on both backends, and the compiled step
dispatches on its declared kind of trajectory."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from test_native import _assert_same_rollout, _rollout

import dualarm_gym
from dualarm_gym import tasks
from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import ConfigError


@pytest.fixture
def registry():
    """The task table, the scene table and Gymnasium's registry as they were, after the test."""
    saved_tasks, saved_scenes = dict(tasks.TASKS), dict(tasks.SCENES)
    saved_ids = set(gym.registry)
    yield tasks
    tasks.TASKS.clear()
    tasks.TASKS.update(saved_tasks)
    tasks.SCENES.clear()
    tasks.SCENES.update(saved_scenes)
    for env_id in set(gym.registry) - saved_ids:
        del gym.registry[env_id]


def _hold_task(**changes):
    fields = {"name": "table_hold", "env_id": "DualArmTableHold-v0", "trajectory": "hold", "force": -10.0}
    return dataclasses.replace(tasks.TASKS["table"], **{**fields, **changes})


def test_the_shipped_ids_and_scenes_come_from_the_task_table():
    assert dualarm_gym.envs.ENV_IDS == {t.env_id: n for n, t in tasks.TASKS.items() if t.env_id}
    assert set(dualarm_gym.envs.ENV_IDS) <= set(gym.registry)
    assert tasks.SCENES == {n: t.scene for n, t in tasks.TASKS.items()}


def test_a_registered_task_runs_on_both_backends_alike(registry):
    registry.register_task(_hold_task())
    assert "DualArmTableHold-v0" in gym.registry
    env = gym.make("DualArmTableHold-v0")
    assert env.unwrapped.task.name == "table_hold"
    env.close()
    vec = gym.make_vec("DualArmTableHold-v0", num_envs=2)
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6), np.float32))
    vec.close()
    _assert_same_rollout(
        _rollout("numpy", "table_hold", "JR", "tuned", 150),
        _rollout("native", "table_hold", "JR", "tuned", 150),
    )


@pytest.mark.parametrize("trajectory", ["hold", "eq15"])
@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_the_step_follows_the_declared_trajectory(registry, trajectory, backend):
    """The relative target's z: constant for ``"hold"``, eq. (15) for ``"eq15"`` (computed here)."""
    registry.register_task(_hold_task(trajectory=trajectory, env_id=None))
    env = dualarm_gym.envs.DualArmEnv(task="table_hold", backend=backend, force_noise=0.0)
    env.reset(seed=1)
    z0 = env.task_state.p_rel0[2]
    for _ in range(200):
        _, _, _, _, info = env.step(np.zeros(6, np.float32))
    t = env.time
    if backend == "native":
        z_target = env.native.ctx.t_p_rel[2]
    else:
        z_target = env._target.p_rel[2]
    a, w, phi = env.task.amplitude, env.task.omega, env.task.phase_lag
    expected = z0 + (a * (np.cos(w * t) - np.cos(w * t - phi)) if trajectory == "eq15" else 0.0)
    assert abs(expected - z0) > 1e-3 or trajectory == "hold"  # the two kinds differ here
    assert z_target == pytest.approx(expected, abs=1e-12)
    env.close()


def test_a_scene_given_as_a_path_is_compiled_from_it(registry):
    registry.register_task(_hold_task(scene=str(ASSETS_DIR / "scene_table.xml"), env_id=None))
    env = dualarm_gym.envs.DualArmEnv(task="table_hold")
    env.reset(seed=0)
    env.close()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"surfaces": ("no_such_geom",)}, "no_such_geom"),
        ({"scene": "no_such_scene"}, "no_such_scene"),
        ({"grasp": "no_such_weld"}, "no_such_weld"),
        ({"name": "table", "env_id": None}, "exists"),
        ({"env_id": "DualArmTable-v0"}, "taken"),
        ({"q_tool": (0.0,) * 6}, "q_tool has 6 joint angles, the right arm .* has 7 joints"),
    ],
)
def test_register_task_names_what_is_wrong(registry, changes, message):
    with pytest.raises((ConfigError, dualarm_gym.DualArmError), match=message):
        registry.register_task(_hold_task(**changes))
    assert "table_hold" not in tasks.TASKS


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"trajectory": "no_such_kind"}, "trajectory"),
        ({"reference": "middle"}, "reference"),
        ({"q_tool": ()}, "q_tool"),
        ({"q_tool": (0.0, float("inf"))}, "q_tool"),
        ({"force": float("nan")}, "force"),
        ({"motion_scale": 0.0}, "motion_scale"),
    ],
)
def test_a_task_checks_its_fields(changes, message):
    with pytest.raises(ConfigError, match=message):
        _hold_task(**changes)
