"""The force laws on the user's path: the adaptive impedance and the indirect adaptive law in both
backends, their settings' checks, and the presets."""

import dataclasses

import pytest
from test_native import _assert_same_rollout, _rollout

from dualarm_gym.controller import GAIN_PRESETS, make_gains
from dualarm_gym.errors import ConfigError


@pytest.mark.parametrize("gains", ["adaptive", "indirect"])
@pytest.mark.parametrize("task", ["table", "cabinet", "mobile_table"])
def test_force_law_episode_equals_the_numpy_reference(task, gains):
    """Observations, rewards and every info value over 200 steps of random actions (whose force
    factors scale the laws' gains), on the tared FRI robot with randomised conditions."""
    kwargs = {"robot": "fri_tare", "conditions": "all", "split": "train"}
    _assert_same_rollout(
        _rollout("numpy", task, "JR", gains, 200, **kwargs),
        _rollout("native", task, "JR", gains, 200, **kwargs),
    )


def test_the_presets_are_tuned_with_another_force_law():
    tuned = GAIN_PRESETS["tuned"]
    for name in ("adaptive", "indirect"):
        preset = GAIN_PRESETS[name]
        assert preset.force_law == name
        assert dataclasses.replace(preset, force_law="pi") == tuned


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"force_law": "fuzzy", "inertia_shaping": True}, "force_law"),
        ({"force_law": "adaptive"}, "needs inertia_shaping=True"),
        ({"force_law": "adaptive", "inertia_shaping": True, "adaptive": {"mass": 3.0}}, "mass"),
        ({"force_law": "indirect", "inertia_shaping": True, "indirect": {"forgetting": 2.0}}, "forgetting"),
        ({"adaptive": 3.0}, "AdaptiveImpedanceGains"),
    ],
)
def test_bad_force_law_settings_name_what_is_wrong(value, message):
    with pytest.raises(ConfigError, match=message):
        make_gains(value)


def test_force_law_settings_by_name():
    gains = make_gains({"force_law": "adaptive", "inertia_shaping": True, "adaptive": {"rate": 0.3}})
    assert gains.adaptive.rate == 0.3 and gains.adaptive.damping == GAIN_PRESETS["adaptive"].adaptive.damping
