"""Memory: a policy that sees a window of its last observations (``frame_stack``), trained with
SB3's ``VecFrameStack`` and stacked the same way by the saved agent when it acts."""

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402

K = 3


@pytest.fixture(scope="module")
def history_agent(tmp_path_factory):
    folder = tmp_path_factory.mktemp("history")
    hyper = _hyperparams_file(
        folder, "ppo_history.yml", 0.5, n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256,
        keep_checkpoints=2, eval_every=10**6, n_eval_episodes=1, n_envs=2, frame_stack=K,
    )  # fmt: skip
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=hyper)
    training.train(config, folder / "run", progress=False)
    return agents.load(folder / "run")


def test_the_saved_agent_sees_the_window_it_was_trained_on(history_agent):
    env = DualArmEnv(task="table", episode_seconds=0.5)
    d = env.observation_space.shape[0]
    assert history_agent.frame_stack == K
    assert history_agent.model.observation_space.shape == (K * d,)
    obs, _ = env.reset(seed=1)
    seen = [obs]
    action, state = history_agent.predict(obs, episode_start=np.ones(1, bool))
    for _ in range(4):
        obs, *_ = env.step(action)
        seen.append(obs)
        action, state = history_agent.predict(obs, state=state, episode_start=np.zeros(1, bool))
    np.testing.assert_array_equal(state.stacked_obs[0], np.concatenate(seen[-K:]))  # newest last
    # a new episode: zeros before its first observation, as VecFrameStack gives after a reset
    _, state = history_agent.predict(seen[0], state=state, episode_start=np.ones(1, bool))
    np.testing.assert_array_equal(state.stacked_obs[0], np.concatenate([np.zeros(d * (K - 1)), seen[0]]))
    env.close()


def test_a_history_policy_tells_apart_what_a_memoryless_one_cannot(history_agent):
    """Two histories that end in the same observation: the history policy acts differently at
    their end; a memoryless policy (the shipped table residual) acts the same."""
    d = history_agent.model.observation_space.shape[0] // K
    last = np.random.default_rng(0).normal(0, 0.1, d).astype(np.float32)
    histories = [np.random.default_rng(seed).normal(0, 1.0, (K - 1, d)).astype(np.float32) for seed in (1, 2)]

    def final_action(agent, past):
        action, state = agent.predict(past[0], episode_start=np.ones(1, bool))
        for o in (*past[1:], last):
            action, state = agent.predict(o, state=state, episode_start=np.zeros(1, bool))
        return action

    assert not np.allclose(*(final_action(history_agent, h) for h in histories))
    memoryless = agents.load(agents.PRETRAINED_DIR / "table_JR")
    np.testing.assert_array_equal(*(final_action(memoryless, h) for h in histories))


def test_a_history_policy_runs_in_the_evaluation_and_is_deterministic(history_agent):
    env = DualArmEnv(task="table", episode_seconds=0.5)
    first = run_episode(history_agent, env, seed=3)
    again = run_episode(history_agent, env, seed=3)
    assert first.steps == env.max_steps and first.episode_return == again.episode_return
    env.close()
