"""The slower residual PPO (``action_hold``): the batched SB3 env holds each action for k control
cycles as a ``gym.make`` env stepped k times does, and the trained agent holds its decisions the
same way when it is scored, so that the return its ``best/`` was chosen on is its score's."""

import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import (
    DamagedAgent,  # noqa: E402
    training,  # noqa: E402
)
from dualarm_gym.agents.residual_setup import VALIDATION_SEED  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402


def _held_single(env_id, kwargs, seed, actions, hold, ahead, cut=None):
    """One ``gym.make`` env under SB3's conventions with each action held for ``hold`` cycles,
    after ``ahead`` zero-action cycles (the adapter's staggered start ``"ahead"``), or with its
    first episode ended as a time limit after ``cut`` cycles (``"cut"``): the cycles' rewards
    summed, an ended episode stops the hold, is reset (no seed: its generator goes on) and gives
    its last observation as the terminal one and its decisions as the episode's length."""
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    for _ in range(ahead):
        obs = env.step(np.zeros(6, np.float32))[0]
    out, decisions, cycles = [], 0, 0
    for action in actions:
        total, done, decisions = 0.0, False, decisions + 1
        for _ in range(hold):
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            cycles += 1
            if cut is not None and cycles == cut and not terminated:
                truncated, cut = True, None
            done = terminated or truncated
            if done:
                cut = None  # only the first episode is cut
                break
        terminal, length = obs, decisions
        if done:
            obs, _ = env.reset()
            decisions = 0
        out.append((obs, np.float32(total), done, truncated, terminal, info, length))
    env.close()
    return out


@pytest.mark.parametrize(
    "stagger, hold, expected_ends",
    [
        ("ahead", 4, [(0, 2), (0, 5), (1, 1), (1, 4), (1, 7), (2, 0), (2, 3), (2, 6)]),
        # the first episodes cut after 10, 7 and 4 cycles: in a hold's third cycle, at its end
        ("cut", 4, [(0, 2), (0, 5), (1, 1), (1, 4), (1, 7), (2, 0), (2, 3), (2, 6)]),
        ("cut", 1, [(0, 9), (0, 19), (1, 6), (1, 16), (2, 3), (2, 13)]),
    ],
)
def test_the_held_adapter_is_a_gym_make_env_stepped_k_times(stagger, hold, expected_ends):
    """Observations, summed rewards, dones, ``TimeLimit.truncated``, ``terminal_observation``,
    the last cycle's info and the episode's length in decisions: 10-cycle episodes with a hold of
    4 and staggered starts (0, 3, 6 cycles in) end in the second cycle of a hold, in its third and
    at its end, each env stopping there while the others go on. With the stagger ``"cut"`` the
    envs start at the episode's beginning and their first episodes end as time limits after 10,
    7 and 4 cycles, which spreads them as far apart."""
    from stable_baselines3.common.vec_env import VecMonitor

    from dualarm_gym.agents.vec_env import BatchedVecEnv

    env_id, kwargs, n = "DualArmTable-v0", {"episode_seconds": 0.08}, 3
    vec = VecMonitor(BatchedVecEnv(env_id, n, kwargs, n_threads=2, stagger=stagger, hold=hold))
    vec.seed(31)
    vec.reset()
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.0, 1.0, (8 if hold > 1 else 20, n, 6)).astype(np.float32)
    steps = [vec.step(a) for a in actions]
    ends = []
    for i, ahead in enumerate((0, 3, 6)):
        shift = {"ahead": {"ahead": ahead}, "cut": {"ahead": 0, "cut": 10 - ahead if ahead else None}}
        single = _held_single(env_id, kwargs, 31 + i, actions[:, i], hold, **shift[stagger])
        for k, ((obs, rewards, dones, infos), s) in enumerate(zip(steps, single, strict=True)):
            s_obs, s_reward, s_done, s_trunc, s_terminal, s_info, s_length = s
            where = f"env {i} decision {k}"
            np.testing.assert_array_equal(obs[i], s_obs, err_msg=where)
            assert rewards[i] == pytest.approx(s_reward, rel=1e-6) and dones[i] == s_done, where
            assert infos[i]["TimeLimit.truncated"] == s_trunc, where
            for key in ("time", "force_error", "contact_normal_force"):  # the last cycle's
                assert infos[i][key] == s_info[key], (where, key)
            if s_done:
                np.testing.assert_array_equal(infos[i]["terminal_observation"], s_terminal, err_msg=where)
                assert infos[i]["episode"]["l"] == s_length, where
                ends.append((i, k))
    assert ends == expected_ends
    vec.close()
    with pytest.raises(DualArmError, match="hold is a positive number of control cycles"):
        BatchedVecEnv(env_id, 1, kwargs, hold=0)
    with pytest.raises(DualArmError, match="unknown BatchedVecEnv stagger 'late'"):
        BatchedVecEnv(env_id, 1, kwargs, stagger="late")


TINY = dict(n_steps=32, batch_size=64, n_epochs=2, checkpoint_every=128, keep_checkpoints=2,
            eval_every=64, n_eval_episodes=2, eval_envs=2, n_envs=2, zero_init=False, fixed_eval_seeds=True,
            critic_burn_in=0, log_std_init=-1.0, learning_rate=3e-3, action_hold=4)  # fmt: skip


@pytest.fixture(scope="module")
def held_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hold")
    hyper = _hyperparams_file(folder, "hold.yml", 0.4, **TINY)
    config = training.make_config("DualArmTable-v0", timesteps=192, hyperparams=hyper, seed=3)
    result = training.train(config, folder / "run", progress=False)
    return folder / "run", result


def test_a_held_run_counts_decisions_and_its_env_steps(held_run):
    run, result = held_run
    meta = json.loads((run / "agent.json").read_text())
    assert meta["action_hold"] == 4 and result.num_timesteps == meta["num_timesteps"] == 192
    session = json.loads((run / "config.json").read_text())["sessions"][-1]
    assert result.steps_per_second == pytest.approx(4 * 192 / result.seconds, rel=1e-6)
    assert session["steps_per_second"] == pytest.approx(result.steps_per_second, abs=0.1)


def test_the_loaded_agent_decides_every_k_cycles_and_scores_its_validation_return(held_run):
    """On the user's path (``agents.load``, the evaluation's ``run_episode``): the agent's action
    changes only every ``action_hold`` cycles from the episode's start, each time the policy's own
    deterministic action for that cycle's observation; and the return of its ``best/`` on the
    validation episodes, which the run recorded when it chose that folder, is the return of the
    loaded ``best/`` on those episodes."""
    run, _ = held_run
    agent = agents.load(run / "best")
    assert agent.hold == 4
    env = gym.make("DualArmTable-v0", **agent.env_kwargs)
    seen, acted = [], []
    original = agent.predict

    def spy(obs, state=None, episode_start=None, deterministic=True):
        action, state = original(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        seen.append(np.array(obs)), acted.append(np.array(action))
        return action, state

    agent.predict = spy
    returns = [run_episode(agent, env, seed=VALIDATION_SEED + i).episode_return for i in range(2)]
    best = json.loads((run / "best" / "agent.json").read_text())["eval_mean_reward"]
    assert np.mean(returns) == pytest.approx(best, rel=1e-5)
    n = len(acted) // 2  # the second episode's cycles follow the first's
    for start in (0, n):
        for k in range(n):
            due = start + k - k % 4
            policy, _ = agent.model.predict(agent.normalize_obs(seen[due]), deterministic=True)
            np.testing.assert_array_equal(acted[start + k], policy, err_msg=f"cycle {k}")
    assert any(not np.array_equal(acted[k], acted[k + 1]) for k in range(3, n - 1, 4))  # it does decide
    env.close()


def test_a_held_agent_refuses_what_it_cannot_hold(held_run, tmp_path):
    import shutil

    run, _ = held_run
    for bad, match in ((0, "action_hold must be an int >= 1"), (2.0, "action_hold must be an int >= 1")):
        folder = tmp_path / f"bad{bad}"
        shutil.copytree(run / "best", folder)
        meta = json.loads((folder / "agent.json").read_text())
        (folder / "agent.json").write_text(json.dumps({**meta, "action_hold": bad}))
        with pytest.raises(DamagedAgent, match=match):
            agents.load(folder)
    with pytest.raises(DualArmError, match="action_hold 4 is built on PPO's memoryless MLP policy"):
        training.PPOSettings.from_dict({**training.read_config(run).ppo.to_dict(), "frame_stack": 2})
    with pytest.raises(DualArmError, match="needs vec_env 'batch'"):
        hyper = training.read_config(run).hyperparams_file
        training.make_config("DualArmTable-v0", hyperparams=hyper, vec_env="dummy", n_envs=2)
