"""Minari datasets of any agent's rollouts, loadable with ``minari.load_dataset``."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.errors import DualArmError

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

from dualarm_gym.datasets import METADATA_KEY, export_minari  # noqa: E402

ENV_KWARGS = {"episode_seconds": 0.2, "force_noise": 0.0, "reward_weights": {"motion": 4.0}}


@pytest.fixture(autouse=True)
def _datasets_root(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))


def test_an_analytic_agents_episodes_load_with_minari():
    from agents import AnalyticAgent

    export_minari("dualarm/table/analytic-v0", "DualArmTable-v0", AnalyticAgent(), [0, 1], ENV_KWARGS)
    dataset = minari.load_dataset("dualarm/table/analytic-v0")
    assert dataset.total_episodes == 2 and dataset.total_steps == 2 * 25
    env = gym.make("DualArmTable-v0", **ENV_KWARGS)
    for seed, episode in zip([0, 1], dataset.iterate_episodes(), strict=True):
        assert episode.observations.shape == (26, env.observation_space.shape[0])
        np.testing.assert_array_equal(episode.actions, np.zeros((25, 6), np.float32))
        assert episode.truncations[-1] and not episode.terminations.any()
        # the recorded episode is the env's own, step for step
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(episode.observations[0], obs)
        rewards = [env.step(np.zeros(6, np.float32))[1] for _ in range(25)]
        np.testing.assert_allclose(episode.rewards, rewards, rtol=1e-12)
    meta = dataset.storage.metadata[METADATA_KEY]
    assert meta["env_id"] == "DualArmTable-v0" and meta["env_kwargs"] == ENV_KWARGS
    assert meta["agent"] == "AnalyticAgent(action_dim=6)" and meta["seeds"] == [0, 1]
    recovered = dataset.recover_environment()
    assert recovered.unwrapped.max_steps == 25 and recovered.unwrapped.reward_weights.motion == 4.0


def test_a_learned_policys_episodes_are_its_actions():
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.make("DualArmCabinet-v0", **ENV_KWARGS)
    model = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, device="cpu")
    export_minari("dualarm/cabinet/ppo-v0", "DualArmCabinet-v0", model, [3], ENV_KWARGS)
    dataset = minari.load_dataset("dualarm/cabinet/ppo-v0")
    (episode,) = dataset.iterate_episodes()
    expected, _ = model.predict(episode.observations[:-1], deterministic=True)
    np.testing.assert_allclose(episode.actions, expected, atol=1e-6)
    assert np.abs(episode.actions).max() > 0  # not the zero residual
    assert "PPO" in dataset.storage.metadata[METADATA_KEY]["agent"]


def test_bad_requests_fail_before_any_episode_is_run():
    from agents import AnalyticAgent

    with pytest.raises(DualArmError, match=r"name-v\(version\).*got 'table-analytic'"):
        export_minari("table-analytic", "DualArmTable-v0", AnalyticAgent(), [0])
    with pytest.raises(DualArmError, match="unknown env id 'DualArmSink-v0'"):
        export_minari("dualarm/table/tiny-v0", "DualArmSink-v0", AnalyticAgent(), [0])
    with pytest.raises(DualArmError, match="at least one"):
        export_minari("dualarm/table/tiny-v0", "DualArmTable-v0", AnalyticAgent(), [])
    with pytest.raises(DualArmError, match="JSON"):
        export_minari(
            "dualarm/table/tiny-v0", "DualArmTable-v0", AnalyticAgent(), [0], {"friction_range": {0.1, 0.2}}
        )
    export_minari("dualarm/table/tiny-v0", "DualArmTable-v0", AnalyticAgent(), [0], {"episode_seconds": 0.04})
    with pytest.raises(DualArmError, match="already exists"):
        export_minari(
            "dualarm/table/tiny-v0", "DualArmTable-v0", AnalyticAgent(), [0], {"episode_seconds": 0.04}
        )


def test_the_command_line(tmp_path):
    env = dict(os.environ, MINARI_DATASETS_PATH=str(tmp_path / "cli"))
    run = [sys.executable, "-m", "dualarm_gym.cli.datasets"]
    help_ = subprocess.run([*run, "--help"], capture_output=True, text=True, env=env, timeout=120)
    assert help_.returncode == 0 and "--seeds" in help_.stdout and "--agent" in help_.stdout
    args = ["dualarm/mobile/analytic-v0", "--env", "DualArmMobileTable-v0", "--seeds", "0-1"]
    result = subprocess.run(
        [*run, *args, "--env-kwargs", '{"episode_seconds": 0.08}'],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "2 episodes, 20 steps" in result.stdout
