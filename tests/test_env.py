"""The Gymnasium environments: API contract, checkers, determinism, bad input, divergence."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import DualArmError
from dualarm_gym.controller import Gains
from dualarm_gym.envs import DualArmEnv

ENV_IDS = ["DualArmTable-v0", "DualArmCabinet-v0", "DualArmMobileTable-v0"]
INFO_KEYS = {"normal_force", "force_error", "in_contact", "rel_pos_error", "diverged", "desired_force"}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_checker_passes_without_warnings(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, episode_seconds=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_checker_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, episode_seconds=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
def test_env_contract(env_id, jacobian):
    env = gym.make(env_id, jacobian=jacobian, control_hz=250, gains="tuned", episode_seconds=0.2)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Box(-1, 1, (6,), np.float32)
    u = env.unwrapped
    n = 20 if env_id == "DualArmMobileTable-v0" else 14
    assert u.relative_jacobian().shape == (6, n)
    assert len(u.relative_jacobian_joints) == n
    first = f"{u.task.reference}_base_x" if n == 20 else f"{u.task.reference}_j1"
    assert u.relative_jacobian_joints[0] == first
    for name in u.relative_jacobian_joints:
        u.model.joint(name)  # every column names a joint of the model
    p, r = u.relative_pose()
    assert p.shape == (3,) and r.shape == (3, 3)
    previous = obs
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert not np.shares_memory(obs, previous)
        assert INFO_KEYS <= info.keys()
        assert info["rel_pos_error"].shape == (3,)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert len(terms) == 6  # force, motion, action, time, overforce and the end penalty
        assert reward == pytest.approx(sum(terms), abs=1e-12)
        previous = obs
        if terminated or truncated:
            break
    assert steps == 50 and not info["diverged"]


def _rollout(env_id, seed, n=60, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, *_ = env.step(env.action_space.sample())
        out.append(np.append(obs, reward))
    return np.concatenate(out)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_numbers(env_id):
    a = _rollout(env_id, 3)
    b = _rollout(env_id, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(env_id, 4))


def test_reset_leaves_a_clean_state():
    env = gym.make("DualArmTable-v0")
    first, _ = env.reset(seed=0)
    for _ in range(30):
        env.step(np.ones(6, np.float32))
    again, _ = env.reset(seed=0)
    np.testing.assert_array_equal(first, again)
    assert env.unwrapped.time == 0.0


def test_actions_outside_the_box_are_clipped():
    def run(action):
        env = gym.make("DualArmTable-v0")
        env.reset(seed=0)
        return [env.step(np.asarray(action, np.float32))[0] for _ in range(5)][-1]

    np.testing.assert_array_equal(run([5, -7, 1, 1, -1, 3]), run([1, -1, 1, 1, -1, 1]))


def test_bad_input_is_a_clear_error():
    with pytest.raises(DualArmError, match=r"unknown jacobian 'JRR'.*\['JR', 'JR_prime'\]"):
        gym.make("DualArmTable-v0", jacobian="JRR")
    with pytest.raises(DualArmError, match=r"unknown gains preset 'best'"):
        gym.make("DualArmTable-v0", gains="best")
    tasks = r"'cabinet', 'insertion', 'mobile_table', 'table'"
    with pytest.raises(DualArmError, match=rf"unknown task 'sink'.*{tasks}"):
        DualArmEnv(task="sink")
    with pytest.raises(DualArmError, match=r"control_hz=300"):
        gym.make("DualArmTable-v0", control_hz=300)
    with pytest.raises(DualArmError, match="render_mode"):
        DualArmEnv(render_mode="window")
    with pytest.raises(DualArmError, match="shorter than one control period"):
        DualArmEnv(episode_seconds=0.001)
    env = DualArmEnv()
    with pytest.raises(DualArmError, match="before reset"):
        env.step(np.zeros(6, np.float32))
    env.reset(seed=0)
    with pytest.raises(DualArmError, match="finite"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0], np.float32))
    with pytest.raises(DualArmError, match="finite"):
        env.step(np.array([np.inf, 0, 0, 0, 0, 0], np.float32))
    with pytest.raises(DualArmError, match=r"shape \(6,\)"):
        env.step(np.zeros(5, np.float32))


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_divergence_ends_the_episode_cleanly(backend):
    absurd = Gains(kp=(1e7,) * 6, kd=(0.0,) * 6, kf=50.0)
    env = DualArmEnv(task="table", gains=absurd, control_hz=125, episode_seconds=5, backend=backend)
    # The motors' torque limits alone keep even these gains bounded; lift them to force a blow-up.
    env.model.actuator_ctrllimited[:] = 0
    obs, _ = env.reset(seed=0)
    for _ in range(625):
        last_obs = obs
        obs, reward, terminated, truncated, info = env.step(np.ones(6, np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert all(np.all(np.isfinite(v)) for v in info.values() if isinstance(v, (float, np.ndarray)))
        if terminated or truncated:
            break
    # divergence ends the episode (Gymnasium's terminated: no value to bootstrap), the step that
    # diverged paying every step the episode no longer has at its worst
    assert terminated and info["diverged"] and not truncated
    worst = -(1.0 * 4.0 + 1.0 * 4.0 + 0.01 * 6)  # the dense objective's caps at its default weights
    assert reward == pytest.approx(worst * (env.max_steps - env._step_count + 1))
    np.testing.assert_array_equal(obs, last_obs)  # the last good observation


def test_rgb_array_shows_the_robot():
    env = gym.make("DualArmTable-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    # the robot's orange links are in the picture
    orange = (image[..., 0] > 150) & (image[..., 1] > 60) & (image[..., 1] < 160) & (image[..., 2] < 80)
    assert orange.sum() > 50
    env.close()
