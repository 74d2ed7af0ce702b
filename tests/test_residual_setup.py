"""PPO set up for a strong base controller (``agents/residual_setup.py``), trained by the user's
path (``training.train`` of a YAML) and checked on what it saves and loads:

* ``zero_init``: the untrained policy acts exactly as the analytic controller (an episode of the
  saved step-0 ``best/`` agent is the zero action's, bit for bit), and ``best/`` is that zero
  action until a policy beats it on the validation episodes;
* ``critic_burn_in``: the policy's parameters do not move while the critic learns;
* a per-entry ``log_std_init``, ``target_kl`` and the linear learning-rate schedule reach PPO;
* ``fixed_eval_seeds``: every evaluation runs the same episodes;
* ``eval_envs``: an evaluation on that many envs runs the validation seeds ``VALIDATION_SEED + i``
  (the policy search's), one env runs its episodes one after another from the one seed.
"""

import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.policies import AnalyticAgent  # noqa: E402
from dualarm_gym.agents.residual_setup import VALIDATION_SEED  # noqa: E402
from dualarm_gym.agents.run_config import PPOSettings  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402

TINY = dict(n_steps=64, batch_size=64, n_epochs=2, checkpoint_every=256, keep_checkpoints=2,
            eval_every=128, n_eval_episodes=2, n_envs=2)  # fmt: skip
STRONG = dict(zero_init=True, fixed_eval_seeds=True, target_kl=0.01, lr_schedule="linear",
              log_std_init=[-2.0, -3.0, -2.0, -3.0, -3.0, -3.0])  # fmt: skip


def _train(tmp_path, name, timesteps=256, **ppo):
    hyper = _hyperparams_file(tmp_path, f"{name}.yml", 0.4, **{**TINY, **ppo})
    config = training.make_config("DualArmTable-v0", timesteps=timesteps, hyperparams=hyper)
    training.train(config, tmp_path / name, progress=False)
    return tmp_path / name, config


def _params(model, names):
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items() if k.startswith(names)}


@pytest.fixture(scope="module")
def burned_in(tmp_path_factory):
    """A run whose whole budget is the critic's burn-in: its policy never moves."""
    folder = tmp_path_factory.mktemp("burn_in")
    return _train(folder, "run", critic_burn_in=10**6, **STRONG)


def test_the_zero_initialised_policy_is_the_analytic_controller(burned_in):
    """The step-0 evaluation saved ``best/``: its deterministic action is exactly zero on any
    observation, and its episode is the zero action's bit for bit."""
    run, config = burned_in
    best = agents.load(run / "best")
    assert json.loads((run / "best" / "agent.json").read_text())["num_timesteps"] == 0
    env = DualArmEnv(task="table", episode_seconds=0.4)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for probe in (obs, rng.uniform(-5, 5, obs.shape).astype(np.float32)):
        action, _ = best.predict(probe, deterministic=True)
        np.testing.assert_array_equal(action, np.zeros(6, np.float32))
    mine = run_episode(best, env, seed=3)
    zero = run_episode(AnalyticAgent(), env, seed=3)
    np.testing.assert_array_equal(mine.log, zero.log)
    assert mine.episode_return == zero.episode_return


def test_the_burn_in_leaves_the_policy_where_it_started_and_trains_the_critic(burned_in, tmp_path):
    run, config = burned_in
    trained = agents.load(run).model
    fresh, _ = training._new_model(config, tmp_path / "fresh")
    actor = ("mlp_extractor.policy_net", "action_net", "log_std")
    before, after = _params(fresh, actor), _params(trained, actor)
    for name in before:
        assert (before[name] == after[name]).all(), name
    critic = ("mlp_extractor.value_net", "value_net")
    c0, c1 = _params(fresh, critic), _params(trained, critic)
    assert any(not (c0[k] == c1[k]).all() for k in c0)


def test_the_settings_reach_ppo(burned_in):
    run, config = burned_in
    model = agents.load(run).model
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), STRONG["log_std_init"])
    assert model.target_kl == 0.01
    lr = config.ppo.learning_rate
    assert model.lr_schedule(1.0) == pytest.approx(lr) and model.lr_schedule(0.25) == pytest.approx(lr / 4)


def test_fixed_evaluation_seeds_run_the_same_episodes_each_time(tmp_path):
    """With the policy frozen (burn-in) every evaluation scores one policy: on fixed seeds the
    same number each time, on fresh draws (the legacy setting) not. Not zero-initialised (the
    zero action's evaluations after step 0 are skipped, the next test) and on raw observations
    (a frozen policy acts on normalised ones differently as their statistics move)."""
    scores = {}
    for fixed in (True, False):
        settings = {**STRONG, "fixed_eval_seeds": fixed, "zero_init": False, "norm_obs": False}
        run, _ = _train(tmp_path, f"fixed_{fixed}", 384, critic_burn_in=10**6, **settings)
        scores[fixed] = np.load(run / "eval" / "evaluations.npz")["results"].mean(axis=1)
        assert len(scores[fixed]) >= 3  # step 0 and the later ones
    assert np.ptp(scores[True]) == 0.0
    assert np.ptp(scores[False]) > 0.0


def test_evaluations_of_the_unmoved_zero_action_are_skipped(tmp_path):
    """Zero-initialised on fixed seeds, an evaluation is made at step 0 and then only once the
    policy has left the zero action: the burn-in's (the updates at 128 and 256 steps fit the
    critic alone) would score the step-0 policy on the same episodes again. Evaluations every
    128 steps, 2 envs x 64 steps a rollout: at 128 and 256 the policy has not moved, at 384 it has."""
    run, _ = _train(tmp_path, "skip", 512, critic_burn_in=192, **STRONG)
    log = np.load(run / "eval" / "evaluations.npz")
    assert log["timesteps"].tolist() == [0, 384, 512]
    assert agents.load(run).model.policy.action_net.weight.any()  # it did move


def test_the_evaluation_envs_run_the_validation_seeds(tmp_path):
    """The step-0 evaluation (the zero action) of a run on randomised training conditions, episode
    by episode, against the analytic controller on ``gym.make`` envs: with ``eval_envs`` equal to
    the episodes, episode ``i`` is a fresh env reset with ``VALIDATION_SEED + i``; with one env,
    the first episode is that seed's and the next ones follow from it."""
    randomised = {"jacobian": "JR", "gains": "tuned", "robot": "fri_tare", "conditions": "all",
                  "split": "train", "control_hz": 125}  # fmt: skip
    returns = {}
    for n in (3, 1):
        settings = dict(n_eval_episodes=3, eval_envs=n, stagger_starts=True, env_kwargs=dict(randomised))
        run, config = _train(tmp_path, f"eval_envs_{n}", 128, critic_burn_in=10**6, **settings, **STRONG)
        returns[n] = np.load(run / "eval" / "evaluations.npz")["results"][0]
    env = gym.make(config.env_id, **config.env_kwargs)
    fresh = [run_episode(AnalyticAgent(), env, seed=VALIDATION_SEED + i).episode_return for i in range(3)]
    np.testing.assert_allclose(returns[3], fresh, rtol=1e-6)
    stream = []
    for _ in range(3):
        obs, _ = env.reset() if stream else env.reset(seed=VALIDATION_SEED)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(np.zeros(6))
            total, done = total + float(reward), terminated or truncated
        stream.append(total)
    np.testing.assert_allclose(returns[1], stream, rtol=1e-6)
    assert abs(stream[1] - fresh[1]) > 1e-3 * abs(fresh[1])  # the two ways are other episodes


def test_a_per_entry_exploration_must_fit_the_action(tmp_path):
    with pytest.raises(DualArmError, match="log_std_init has 2 entries; this policy's action has 6"):
        _train(tmp_path, "short", log_std_init=[-2.0, -2.0])


def test_the_new_settings_are_checked():
    ppo = training.load_hyperparams("DualArmTable-v0")[0].to_dict()
    bad_values = (
        ({"lr_schedule": "cosine"}, "lr_schedule.*'constant'.*'linear'"),
        ({"target_kl": -1}, "target_kl"),
        ({"critic_burn_in": -5}, "critic_burn_in"),
        ({"zero_init": "yes"}, "zero_init"),
        ({"log_std_init": []}, "log_std_init"),
        ({"eval_envs": 0}, "eval_envs must be a positive int"),
        ({"eval_envs": ppo["n_eval_episodes"] + 1}, "eval_envs .* must be at most n_eval_episodes"),
        ({"stagger_mode": "late"}, "unknown stagger_mode 'late'; valid choices: \\['ahead', 'cut'\\]"),
    )
    for bad, match in bad_values:
        with pytest.raises(DualArmError, match=match):
            PPOSettings.from_dict({**ppo, **bad})
