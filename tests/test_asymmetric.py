"""The asymmetric actor-critic (``privileged: critic``): the critic sees the episode's drawn
conditions, the policy only what the robot senses; trained, resumed, loaded and evaluated by the
user's path."""

import json
import math
import shutil

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.run_config import PPOSettings  # noqa: E402
from dualarm_gym.conditions import CONDITIONS, Conditions  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402

ENV_KWARGS = {"gains": "tuned", "robot": "fri", "conditions": "all", "split": "train", "episode_seconds": 0.5}
TINY = dict(n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256, keep_checkpoints=2,
            eval_every=128, n_eval_episodes=1, n_envs=2, privileged="critic")  # fmt: skip


def _by_hand(drawn: dict) -> np.ndarray:
    """Each drawn value's place in the "all" preset's range, -1 at its low end and 1 at its high,
    log-uniform conditions in log space (docs/conditions.md gives the ranges and scales)."""
    out = []
    for cond in (c for c in CONDITIONS if c.name in drawn):  # the draw order
        lo, hi = cond.documented
        for x in np.atleast_1d(drawn[cond.name]):
            if cond.scale == "log":
                t = (math.log(x) - math.log(lo)) / (math.log(hi) - math.log(lo))
            else:
                t = (x - lo) / (hi - lo)
            out.append(2 * t - 1)
    return np.array(out)


def test_the_features_place_each_drawn_value_in_its_range():
    conditions = Conditions.parse("all")
    env = DualArmEnv(task="table", **ENV_KWARGS)
    for seed in (0, 1, 2):
        _, info = env.reset(seed=seed)
        features = conditions.features(info["conditions"])
        np.testing.assert_allclose(features, _by_hand(info["conditions"]), atol=1e-12)
        assert features.shape == (conditions.n_features,) and np.all(np.abs(features) <= 1)
    env.close()
    # the ends of a range, and a range of zero width
    one = Conditions(surface_stiffness=(0.25, 4.0), delay_cycles=(2, 2))
    np.testing.assert_allclose(one.features({"surface_stiffness": 4.0, "delay_cycles": 2}), [1.0, 0.0])
    np.testing.assert_allclose(one.features({"surface_stiffness": 1.0, "delay_cycles": 2}), [0.0, 0.0])
    with pytest.raises(DualArmError, match="no 'delay_cycles'"):
        one.features({"surface_stiffness": 1.0})


def _config(hyper, vec_env="batch"):
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=hyper, vec_env=vec_env)
    return config


@pytest.mark.parametrize("vec_env", ["batch", "dummy"])
def test_the_training_env_appends_each_episode_s_own_conditions(tmp_path, vec_env):
    hyper = _hyperparams_file(tmp_path, "asym.yml", 0.5, env_kwargs=ENV_KWARGS, **TINY)
    config = _config(hyper, vec_env)
    venv = training.make_vec_env(config, n_envs=2)
    venv.seed(7)
    obs = venv.reset()
    n_robot = gym.make("DualArmTable-v0", **ENV_KWARGS).observation_space.shape[0]
    assert obs.shape == (2, n_robot + 24)
    single = DualArmEnv(task="table", **ENV_KWARGS)
    for i in range(2):  # env i was reset with seed 7 + i
        robot_obs, info = single.reset(seed=7 + i)
        np.testing.assert_allclose(obs[i, :n_robot], robot_obs, rtol=1e-6)
        np.testing.assert_allclose(obs[i, n_robot:], _by_hand(info["conditions"]), atol=1e-6)
    first = obs[:, n_robot:].copy()
    ends = 0
    for _ in range(70):  # past the 0.5 s episodes' end (62 steps at 125 Hz)
        obs, _, dones, infos = venv.step(np.zeros((2, 6), np.float32))
        for i in np.flatnonzero(dones):
            ends += 1
            np.testing.assert_array_equal(infos[i]["terminal_observation"][n_robot:], first[i])
            assert not np.array_equal(obs[i, n_robot:], first[i])  # the next episode's draw
    assert ends >= 1
    venv.close()
    single.close()


@pytest.fixture(scope="module")
def asymmetric_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("asymmetric")
    hyper = _hyperparams_file(folder, "asym.yml", 0.5, env_kwargs=ENV_KWARGS, **TINY)
    config = _config(hyper)
    training.train(config, folder / "run", progress=False)
    return folder / "run"


def test_no_privileged_entry_reaches_the_policy_and_the_critic_reads_them(asymmetric_run):
    model = agents.load(asymmetric_run).model
    policy = model.policy
    n = policy.n_private
    assert n == 24 and json.loads((asymmetric_run / "agent.json").read_text())["privileged_features"] == 24
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(size=(16, model.observation_space.shape[0])), dtype=torch.float32)
    other = obs.clone()
    other[:, -n:] = torch.as_tensor(rng.normal(size=(16, n)), dtype=torch.float32)
    with torch.no_grad():
        a, _, _ = policy.forward(obs, deterministic=True)
        b, _, _ = policy.forward(other, deterministic=True)
        values = policy.predict_values(obs), policy.predict_values(other)
    torch.testing.assert_close(a, b, rtol=0, atol=0)  # the actor never reads them
    assert not torch.allclose(*values)  # the critic does
    # and the actor reads every robot entry: each changes some action
    base = policy.get_distribution(obs).distribution.mean
    for k in range(model.observation_space.shape[0] - n):
        moved = obs.clone()
        moved[:, k] += 1.0
        assert not torch.equal(policy.get_distribution(moved).distribution.mean, base), k


def test_the_saved_agent_acts_on_the_robot_s_observation_alone(asymmetric_run):
    agent = agents.load(asymmetric_run)
    env = DualArmEnv(task="table", **{**ENV_KWARGS, "split": "heldout"})
    obs, _ = env.reset(seed=3)
    action, _ = agent.predict(obs)
    assert action.shape == (6,)
    full = np.concatenate([obs, np.ones(24, np.float32)])
    with pytest.raises(DualArmError, match=rf"observation shape \({obs.shape[0]},\)"):
        agent.predict(full)  # the privileged entries are not an input of the shipped policy
    a, b = run_episode(agent, env, seed=4), run_episode(agent, env, seed=4)
    np.testing.assert_array_equal(a.log, b.log)
    env.close()


def test_a_resumed_asymmetric_run_keeps_its_critic(asymmetric_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(asymmetric_run, copy)
    result = training.resume(copy, timesteps=512, progress=False)
    assert result.num_timesteps >= 512
    assert type(agents.load(copy).model.policy).__name__ == "AsymmetricActorCriticPolicy"


def test_what_an_asymmetric_critic_cannot_be_built_on_is_an_error(tmp_path):
    import yaml

    entry = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())["DualArmTable-v0"]
    ppo = {k: v for k, v in entry.items() if k in PPOSettings.__dataclass_fields__}
    for other in ({"lstm_hidden_size": 8}, {"frame_stack": 4}):
        with pytest.raises(DualArmError, match="privileged 'critic' is built on PPO's memoryless MLP"):
            PPOSettings.from_dict({**ppo, "privileged": "critic", **other})
    with pytest.raises(
        DualArmError, match="privileged True; valid choices: \\['critic', 'none', 'teacher'\\]"
    ):
        PPOSettings.from_dict({**ppo, "privileged": True})
    no_conditions = {k: v for k, v in ENV_KWARGS.items() if k not in ("conditions", "split")}
    hyper = _hyperparams_file(tmp_path, "asym.yml", 0.5, env_kwargs=no_conditions, **TINY)
    with pytest.raises(DualArmError, match="privileged training needs randomised conditions"):
        training.make_vec_env(_config(hyper, "dummy"), n_envs=1)

    from dualarm_gym.train import zoo

    with pytest.raises(DualArmError, match="no RL Zoo form"):
        zoo.zoo_entry(*training.load_hyperparams("DualArmTable-v0", hyper))
