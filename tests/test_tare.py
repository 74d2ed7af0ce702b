"""The F/T tare (``RobotConfig.ft_tare_seconds``, docs/fri.md "F/T tare"), on the user's path:
``gym.make``, reset, step, ``info``; both backends."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.errors import ConfigError
from dualarm_gym.robot import ROBOT_PRESETS, RobotConfig

BACKENDS = ("numpy", "native")
BIAS = {"ft_bias": (2.5, 3.0)}  # N on every force axis (moments 0.05 m times it)
NOISE = 0.2  # the env's force_noise [N], the default


def _reading_error(backend, robot, seconds=(1.5, 2.0), seed=0):
    """Mean over ``seconds`` of the normal force the controller gets minus MuJoCo's own contact
    force, and the start's drawn bias on the force axis [N]."""
    env = gym.make("DualArmTable-v0", robot=robot, conditions=BIAS, backend=backend, force_noise=NOISE)
    _, info0 = env.reset(seed=seed)
    bias = info0["conditions"]["ft_bias"][env.unwrapped.cols.force_axis]
    zero = np.zeros(env.action_space.shape, np.float32)
    errors = []
    for k in range(int(seconds[1] / env.unwrapped.dt)):
        _, _, _, _, info = env.step(zero)
        if (k + 1) * env.unwrapped.dt >= seconds[0]:
            assert info["contact_normal_force"] != 0.0  # in contact
            errors.append(info["normal_force"] - info["contact_normal_force"])
    env.close()
    return float(np.mean(errors)), float(bias)


@pytest.mark.parametrize("backend", BACKENDS)
def test_tared_reading_is_the_contact_force_despite_a_bias(backend):
    """With the tare, the reading the controller uses is MuJoCo's contact force within the noise's
    spread; without it, off by the drawn bias."""
    tared, _ = _reading_error(backend, "fri_tare")
    raw, bias = _reading_error(backend, "fri")
    assert abs(tared) < NOISE, tared
    assert abs(raw - bias) < NOISE and abs(raw) > 2.0, (raw, bias)


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_tare_is_bit_identical_to_fri(backend):
    """``ft_tare_seconds=0`` is the "fri" robot, number for number."""
    runs = []
    explicit = {**dataclasses.asdict(ROBOT_PRESETS["fri"]), "ft_tare_seconds": 0.0}
    for robot in ("fri", explicit):
        env = gym.make("DualArmCabinet-v0", robot=robot, conditions="all", split="heldout", backend=backend)
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(5)
        out = [obs]
        for _ in range(40):
            obs, reward, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out += [obs, np.array([reward, info["normal_force"], info["contact_normal_force"]])]
        env.close()
        runs.append(np.concatenate(out))
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize(
    ("value", "match"),
    [(-0.1, ">= 0.0"), (float("nan"), "finite"), ("0.1", "finite"), (10.0, "shorter than the episode")],
)
def test_bad_tare_is_a_config_error(value, match):
    with pytest.raises(ConfigError, match=match):
        gym.make("DualArmTable-v0", robot={"ft_tare_seconds": value})


def test_preset_window_is_six_cycles():
    assert RobotConfig.parse("fri_tare").ft_tare_seconds == pytest.approx(0.048)


@pytest.mark.parametrize("task", ["table", "cabinet"])
def test_tared_episode_equals_the_numpy_reference(task):
    """A whole tared episode (every condition drawn, the bias and tool mass among them): the
    compiled step equals the numpy reference."""
    from test_native import _assert_same_rollout, _rollout

    kwargs = {"robot": "fri_tare", "conditions": "all", "split": "heldout", "seed": (3, 4)}
    _assert_same_rollout(
        _rollout("numpy", task, "JR", "paper", 150, **kwargs),
        _rollout("native", task, "JR", "paper", 150, **kwargs),
    )
