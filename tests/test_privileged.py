"""The privileged reward: scored on MuJoCo's contact force, while the observation stays what the
robot senses."""

import numpy as np
import pytest

from dualarm_gym.envs import DualArmEnv
from dualarm_gym.errors import ConfigError

KWARGS = {"task": "table", "gains": "tuned", "robot": "fri", "conditions": "all", "split": "train"}


def _episode(backend, reward_force, steps=200):
    env = DualArmEnv(backend=backend, reward_force=reward_force, **KWARGS)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    out = [(obs, 0.0, None)]
    for _ in range(steps):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        out.append((obs, reward, info))
    env.close()
    return out


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_the_contact_reward_scores_the_contact_force_and_the_observation_is_unchanged(backend):
    reading, contact = _episode(backend, "reading"), _episode(backend, "contact")
    differ = 0
    for (o_r, r_r, i_r), (o_c, r_c, i_c) in zip(reading, contact, strict=True):
        np.testing.assert_array_equal(o_r, o_c)  # nothing privileged reaches the policy
        if i_r is None:
            continue
        # the force term, from the info values: -w min((F_des - F)^2 / F_des^2, 4)
        for info, force in ((i_r, i_r["normal_force"]), (i_c, i_c["contact_normal_force"])):
            e = (info["desired_force"] - force) / 20.0
            assert info["reward_force"] == pytest.approx(-min(e * e, 4.0), rel=1e-9, abs=1e-12)
        assert i_r["reward_motion"] == i_c["reward_motion"]
        differ += r_r != r_c
    assert differ > 100  # the reading and the contact force differ (bias, noise, filter)


def test_an_unknown_reward_force_is_an_error():
    with pytest.raises(ConfigError, match="reward_force"):
        DualArmEnv(reward_force="oracle")
