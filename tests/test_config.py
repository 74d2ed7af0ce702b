"""EnvConfig: every wrong setting fails at construction, on either backend, naming the value and
what is allowed; numpy scalars work wherever a Python number does."""

import math

import numpy as np
import pytest

from dualarm_gym.config import EnvConfig
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.errors import ConfigError
from dualarm_gym.tasks import RewardWeights

NAN, INF = float("nan"), float("inf")

REJECTED = [
    # (settings, what the message must say: the setting, the value, what is allowed)
    ({"reward_weights": {"force": NAN}}, r"reward_weights\.force .*finite.*got nan"),
    ({"reward_weights": {"motion": INF}}, r"reward_weights\.motion .*finite.*got inf"),
    ({"reward_weights": {"action": -INF}}, r"reward_weights\.action .*finite.*got -inf"),
    ({"reward_weights": {"motion": -1.0}}, r"reward_weights\.motion .*in \[0\.0, 1000000\.0\].*got -1\.0"),
    ({"reward_weights": {"force": 1e308}}, r"reward_weights\.force .*in \[0\.0, 1000000\.0\].*got 1e\+308"),
    ({"reward_weights": {"force": "1"}}, r"reward_weights\.force .*number.*got '1'"),
    ({"reward_weights": {"force": True}}, r"reward_weights\.force .*number.*got True"),
    ({"reward_weights": {"force": None}}, r"reward_weights\.force .*number.*got None"),
    (
        {"reward_weights": [1.0, 1.0, 0.01]},
        r"reward_weights must be given by name.*got \[1\.0, 1\.0, 0\.01\]",
    ),
    ({"reward_weights": (1.0, 1.0, 0.01)}, r"reward_weights must be given by name"),
    ({"reward_weights": 1.0}, r"reward_weights must be given by name.*got 1\.0"),
    (
        {"reward_weights": {"forces": 1.0}},
        r"unknown reward_weights \['forces'\].*\['force', 'motion', 'action', 'time', 'overforce'\]",
    ),
    ({"force_noise": NAN}, r"force_noise .*finite.*>= 0.*got nan"),
    ({"force_noise": INF}, r"force_noise .*got inf"),
    ({"force_noise": -0.1}, r"force_noise .*>= 0.*got -0\.1"),
    ({"width": 0}, r"width must be an integer >= 1, got 0"),
    ({"height": -5}, r"height must be an integer >= 1, got -5"),
    ({"width": 480.0}, r"width must be an integer >= 1, got 480\.0"),
    ({"width": True}, r"width must be an integer >= 1, got True"),
    ({"residual_scale": NAN}, r"residual_scale .*finite.*got nan"),
    ({"residual_scale": 9.0}, r"residual_scale .*\[0\.0, 8\.0\].*got 9\.0"),
    ({"episode_seconds": INF}, r"episode_seconds .*got inf"),
    ({"episode_seconds": 0}, r"episode_seconds must be a positive number, got 0"),
    ({"friction_range": (NAN, 0.3)}, r"friction_range\[0\] .*finite.*got nan"),
    ({"friction_range": (0.3, 0.2)}, r"friction_range .*lo <= hi.*got \(0\.3, 0\.2\)"),
    ({"friction_range": (0.1, 0.2, 0.3)}, r"friction_range must be \(lo, hi\), got \(0\.1, 0\.2, 0\.3\)"),
    ({"control_hz": NAN}, r"control_hz must be a positive number, got nan"),
    ({"control_hz": -125}, r"control_hz must be a positive number, got -125"),
    ({"action_mode": "vices"}, r"unknown action_mode 'vices'.*\['delta_pose', 'gains', 'impedance'\]"),
    ({"target_scale": 0.02}, r"target_scale must be \(position \[m\], rotation \[rad\]\), got 0\.02"),
    ({"target_scale": (0.02, NAN)}, r"target_scale\[1\] .*finite.*got nan"),
    ({"target_scale": (0.9, 0.05)}, r"target_scale\[0\] .*\[0\.0, 0\.5\].*got 0\.9"),
    ({"force_target_scale": -0.1}, r"force_target_scale .*\[0\.0, 2\.0\].*got -0\.1"),
]


@pytest.mark.parametrize("backend", ["numpy", "native"])
@pytest.mark.parametrize(("settings", "message"), REJECTED, ids=[repr(s) for s, _ in REJECTED])
def test_a_wrong_setting_is_rejected_naming_it(settings, message, backend):
    with pytest.raises(ConfigError, match=message):
        DualArmEnv(backend=backend, **settings)


def test_reward_weights_are_checked_when_made_directly():
    with pytest.raises(ConfigError, match=r"reward_weights\.force .*got nan"):
        RewardWeights(force=NAN)
    with pytest.raises(ConfigError, match=r"reward_weights\.action .*in \[0\.0, 1000000\.0\].*got -0\.01"):
        RewardWeights(action=-0.01)


NUMPY_SETTINGS = {
    "control_hz": np.int64(125),
    "episode_seconds": np.float32(0.2),
    "residual_scale": np.float32(1.5),
    "force_noise": np.float32(0.2),
    "friction_range": np.array([0.25, 0.35], np.float32),
    "reward_weights": {"force": np.float32(2.0), "motion": np.int64(4), "action": np.array(0.01)},
    "width": np.int64(64),
    "height": np.int32(48),
    "task": np.str_("table"),
    "jacobian": np.str_("JR"),
}


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_numpy_scalars_are_accepted_wherever_a_number_is(backend):
    env = DualArmEnv(backend=backend, **NUMPY_SETTINGS)
    config = env.config
    assert config.control_hz == 125.0 and type(config.control_hz) is float
    assert config.width == 64 and type(config.width) is int and type(config.height) is int
    assert math.isclose(config.force_noise, 0.2, rel_tol=1e-6) and type(config.force_noise) is float
    assert config.reward_weights == RewardWeights(force=2.0, motion=4.0, action=0.01)
    assert all(type(w) is float for w in config.reward_weights.as_tuple())
    assert type(config.task) is str and env.max_steps == 25
    env.reset(seed=0)
    obs, reward, *_ = env.step(np.zeros(6, np.float32))
    assert np.isfinite(reward)


def test_settings_are_plain_python_values():
    config = EnvConfig(backend=np.str_("numpy"), render_mode=np.str_("rgb_array"), task=np.str_("cabinet"))
    assert type(config.backend) is str and type(config.render_mode) is str and type(config.task) is str
