"""RL Baselines3 Zoo trains our envs from the shipped ``zoo_ppo.yml``, which is generated from
``ppo.yml`` (the one source of the hyperparameters) and says the same."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.train import zoo  # noqa: E402


def test_the_shipped_zoo_file_is_what_ppo_yml_generates():
    assert zoo.ZOO_HYPERPARAMS.read_text() == zoo.zoo_yaml(training.DEFAULT_HYPERPARAMS), (
        "zoo_ppo.yml is stale: python -m dualarm_gym.train.zoo --write train/hyperparams/zoo_ppo.yml"
    )


def test_every_hyperparameter_has_its_place_in_the_zoo_file():
    fields = {f.name for f in dataclasses.fields(training.PPOSettings)}
    mapped = {
        *zoo.PPO_ARGS,
        *zoo.NORMALIZE_ARGS,
        "n_timesteps",
        "n_envs",
        "net_arch",
        "activation",
        "log_std_init",
        "lstm_hidden_size",  # the policy's name and its policy_kwargs
    }
    others = set(zoo.ZOO_CLI_ONLY) | set(zoo.NOT_IN_ZOO) | set(zoo.ZOO_OPTIONAL) | set(zoo.OURS_ONLY)
    assert fields == mapped | others, "a new PPOSettings field needs a place in zoo_entry"


def test_the_zoo_file_says_what_ppo_yml_says():
    """Read the Zoo file as the Zoo does (its policy_kwargs is a Python expression over torch.nn)."""
    import torch

    table = yaml.safe_load(zoo.ZOO_HYPERPARAMS.read_text())
    assert set(table) == set(yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text()))
    for env_id, entry in table.items():
        ppo, env_kwargs = training.load_hyperparams(env_id)
        assert entry["env_kwargs"] == env_kwargs and entry["n_timesteps"] == ppo.n_timesteps
        assert entry["policy"] == "MlpPolicy" and entry["n_envs"] == 1
        for name in zoo.PPO_ARGS:
            assert entry[name] == getattr(ppo, name), (env_id, name)
        assert entry["normalize"] == {name: getattr(ppo, name) for name in zoo.NORMALIZE_ARGS}
        policy_kwargs = eval(entry["policy_kwargs"], {"__builtins__": {}, "dict": dict, "nn": torch.nn})
        assert policy_kwargs == {
            "net_arch": {"pi": list(ppo.net_arch), "vf": list(ppo.net_arch)},
            "activation_fn": training._activation(ppo.activation),
            "log_std_init": ppo.log_std_init,
        }
        assert not set(entry) & set(zoo.ZOO_CLI_ONLY)


def test_the_zoo_file_follows_an_edit_of_ppo_yml(tmp_path):
    table = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())
    table["DualArmTable-v0"].update(learning_rate=1.0e-4, net_arch=[32], activation="relu")
    source = tmp_path / "ppo.yml"
    source.write_text(yaml.safe_dump(table))
    out = tmp_path / "zoo.yml"
    assert zoo.main(["--write", str(out), "--hyperparams", str(source)]) == 0
    entry = yaml.safe_load(out.read_text())["DualArmTable-v0"]
    assert entry["learning_rate"] == 1.0e-4
    assert entry["policy_kwargs"].startswith("dict(net_arch=dict(pi=[32], vf=[32]), activation_fn=nn.ReLU")


@pytest.mark.slow
def test_rl_zoo_trains_dualarm_table_from_the_shipped_file(tmp_path):
    pytest.importorskip("rl_zoo3")
    from stable_baselines3 import PPO

    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "DualArmTable-v0",
        "--gym-packages", "dualarm_gym", "--conf-file", str(zoo.ZOO_HYPERPARAMS), "-n", "256",
        "-f", "logs", "--seed", "0", "--eval-freq", "-1",
    ]  # fmt: skip
    run = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    folder = tmp_path / "logs" / "ppo" / "DualArmTable-v0_1"
    assert (folder / "DualArmTable-v0" / "vecnormalize.pkl").is_file()
    model = PPO.load(folder / "DualArmTable-v0.zip", device="cpu")
    assert model.num_timesteps >= 256 and model.n_steps == 1024 and model.gamma == 0.99
    assert model.policy.action_space.shape == (6,) and model.observation_space.shape == (50,)
    # the env got our env_kwargs (the Zoo prints them; its config.yml needs an unsafe YAML loader)
    assert "'reward_weights': {'force': 1.0, 'motion': 4.0, 'action': 0.01}" in run.stdout
