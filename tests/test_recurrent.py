"""Memory over the whole episode: sb3-contrib's RecurrentPPO (``lstm_hidden_size > 0``), trained
by the same ``dualarm-train`` path, saved, loaded by ``agents.load`` and run by the evaluation."""

import json

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.run_config import PPOSettings  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402

TINY = dict(n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256, keep_checkpoints=2,
            eval_every=128, n_eval_episodes=1, n_envs=2)  # fmt: skip


@pytest.fixture(scope="module")
def recurrent_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recurrent")
    hyper = _hyperparams_file(folder, "ppo_lstm.yml", 0.5, lstm_hidden_size=16, **TINY)
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=hyper)
    training.train(config, folder / "run", progress=False)
    return folder / "run", config


def test_the_saved_policy_is_a_recurrent_ppo_with_the_lstm_asked_for(recurrent_run):
    from sb3_contrib import RecurrentPPO

    run, _ = recurrent_run
    agent = agents.load(run)
    assert isinstance(agent.model, RecurrentPPO)
    assert agent.model.policy.lstm_actor.hidden_size == 16
    assert json.loads((run / "agent.json").read_text())["algo"] == "RecurrentPPO"


def test_it_acts_on_its_memory_and_forgets_it_at_an_episode_start(recurrent_run):
    agent = agents.load(recurrent_run[0])
    env = DualArmEnv(task="table", episode_seconds=0.5)
    obs, _ = env.reset(seed=1)
    first, state = agent.predict(obs, state=None, episode_start=np.ones(1, bool))
    for _ in range(5):  # the same observation, the memory moving on
        again, state = agent.predict(obs, state=state, episode_start=np.zeros(1, bool))
    assert not np.array_equal(first, again)  # a memoryless policy would repeat its action
    fresh, _ = agent.predict(obs, state=state, episode_start=np.ones(1, bool))
    np.testing.assert_array_equal(fresh, first)  # the start of an episode clears the LSTM
    a = run_episode(agent, env, seed=2)
    b = run_episode(agent, env, seed=2)
    np.testing.assert_array_equal(a.log, b.log)  # the evaluation runs it deterministically


def test_a_resumed_recurrent_run_goes_on_as_recurrent(recurrent_run, tmp_path):
    import shutil

    run, _ = recurrent_run
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    result = training.resume(copy, timesteps=512, progress=False)
    assert result.num_timesteps >= 512
    agent = agents.load(copy)
    assert type(agent.model).__name__ == "RecurrentPPO"


def test_a_window_and_an_lstm_at_once_is_an_error():
    import yaml

    entry = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())["DualArmTable-v0"]
    ppo = {k: v for k, v in entry.items() if k in PPOSettings.__dataclass_fields__}
    with pytest.raises(DualArmError, match="frame_stack 4 .* lstm_hidden_size 8"):
        PPOSettings.from_dict({**ppo, "frame_stack": 4, "lstm_hidden_size": 8})
    with pytest.raises(DualArmError, match="lstm_hidden_size must be an int >= 0"):
        PPOSettings.from_dict({**ppo, "lstm_hidden_size": -1})


def test_the_zoo_entry_of_an_lstm_run_is_a_recurrent_policy():
    import torch.nn as nn

    from dualarm_gym.train import zoo

    ppo, env_kwargs = training.load_hyperparams(
        "DualArmTable-v0", training.DEFAULT_HYPERPARAMS.parent / "heldout_recurrent.yml"
    )
    entry = zoo.zoo_entry(ppo, env_kwargs)
    kwargs = eval(entry["policy_kwargs"], {"nn": nn, "dict": dict})
    assert entry["policy"] == "MlpLstmPolicy" and kwargs["lstm_hidden_size"] == 64
