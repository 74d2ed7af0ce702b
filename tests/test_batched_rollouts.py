"""PPO's batched rollouts (``rollouts: batched``, dualarm_gym.agents.batched_rollouts) against SB3's
own ``collect_rollouts``: the same rollout buffer, normaliser and episode statistics for the same
exploration noise, and a training run that a seed repeats."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

N_ENVS, N_STEPS = 4, 64
# the values and log-probabilities: one pass over the rollout against one per step, float32
# rounding of other batch sizes (measured: 3e-7 relative); the bound leaves room for other CPUs
RTOL = 1e-5


def _config(tmp_path, rollouts: str, **changes):
    import yaml

    from dualarm_gym.agents import training
    from dualarm_gym.agents.run_config import DEFAULT_HYPERPARAMS

    table = yaml.safe_load(DEFAULT_HYPERPARAMS.with_name("score.yml").read_text())
    entry = table["DualArmTable-v0"]
    # 1.3 s episodes over 4 staggered envs: within one 64-step rollout two envs pass t = 1 s (the
    # score's window: nonzero rewards) and one reaches its time limit (the bootstrapped value)
    entry["env_kwargs"]["episode_seconds"] = 1.3
    entry.update(n_envs=N_ENVS, n_steps=N_STEPS, batch_size=64, n_epochs=1, rollouts=rollouts)
    # the envs spread by zero-action steps ahead (not by cut first episodes, score.yml's), so that
    # the first rollout already holds the score's window
    entry.update(critic_burn_in=0, eval_every=10**6, n_eval_episodes=1, eval_envs=1, stagger_mode="ahead")
    entry.update(changes)
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / f"score_{rollouts}.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    return training.make_config("DualArmTable-v0", seed=7, timesteps=2 * N_STEPS * N_ENVS, hyperparams=path)


def _model(tmp_path, rollouts: str, **changes):
    """A new PPO of the run config, its actor's last layer set to random weights (the same for
    either collection), ready to collect its first rollout."""
    import torch

    from dualarm_gym.agents import training

    config = _config(tmp_path, rollouts, **changes)
    model, _ = training._new_model(config, tmp_path / rollouts)
    torch.manual_seed(11)
    with torch.no_grad():
        for p in model.policy.action_net.parameters():
            p.copy_(0.3 * torch.randn_like(p))
    _, callback = model._setup_learn(config.total_timesteps, callback=None)
    return model, callback


def _collect(model, callback, seed: int, monkeypatch):
    """One rollout with the noise ``torch.randn`` gives after ``seed`` (the batched collection's
    own draw), SB3's collection made to use the same draws step by step. The batched collection's
    mean is torch's here, as SB3 computes it: a contact amplifies float32 rounding within a few
    dozen steps, and :func:`test_the_numpy_actor_is_the_policys_mean` holds the numpy mean."""
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    from dualarm_gym.agents.batched_rollouts import NumpyActor

    def torch_mean(self, obs):
        with torch.no_grad():
            return model.policy.get_distribution(torch.as_tensor(obs)).distribution.mean.numpy()

    monkeypatch.setattr(NumpyActor, "mean", torch_mean)

    torch.manual_seed(seed)
    noise = torch.randn((N_STEPS, N_ENVS, 6))
    torch.manual_seed(seed)
    drawn = iter(noise)
    original = DiagGaussianDistribution.sample

    def sample(self):  # the batched collection's own arithmetic: mean + std * draw, in numpy
        d = self.distribution
        return torch.as_tensor(d.mean.numpy() + d.stddev.numpy() * next(drawn).numpy())

    DiagGaussianDistribution.sample = sample
    try:
        assert model.collect_rollouts(model.env, callback, model.rollout_buffer, N_STEPS)
    finally:
        DiagGaussianDistribution.sample = original
    return model.rollout_buffer


def test_the_numpy_actor_is_the_policys_mean(tmp_path):
    """NumpyActor's mean equals the torch policy's deterministic action to float32 rounding."""
    import torch

    from dualarm_gym.agents.batched_rollouts import NumpyActor

    model, _ = _model(tmp_path, "batched")
    obs = np.random.default_rng(0).normal(size=(32, model.observation_space.shape[0])).astype(np.float32)
    with torch.no_grad():
        torch_mean = model.policy.get_distribution(torch.as_tensor(obs)).distribution.mean.numpy()
    actor = NumpyActor(model.policy)
    np.testing.assert_allclose(actor.mean(obs), torch_mean, rtol=1e-5, atol=1e-6)
    assert np.abs(torch_mean).max() > 0.05  # the actor is not the zero action here
    np.testing.assert_allclose(actor.std, model.policy.log_std.exp().detach().numpy(), rtol=1e-6)


def test_a_batched_ppos_deterministic_action_is_sb3s(tmp_path):
    """The evaluations' model selection calls ``model.predict(obs, deterministic=True)`` on the
    eval envs' batch: the numpy mean, clipped to the action space as SB3 clips it, equals SB3's
    PPO.predict of the same policy to float32 rounding; a stochastic action and a single
    observation are SB3's own."""
    import io
    import zipfile

    import torch
    from stable_baselines3 import PPO

    model, _ = _model(tmp_path, "batched")
    with torch.no_grad():
        model.policy.action_net.weight.mul_(5.0)  # some actions beyond the Box, to be clipped
    obs = np.random.default_rng(1).normal(size=(8, model.observation_space.shape[0])).astype(np.float32)
    ours, state = model.predict(obs, deterministic=True)
    sb3, _ = PPO.predict(model, obs, deterministic=True)
    assert state is None and ours.shape == sb3.shape == (8, 6)
    assert (np.abs(sb3) == 1.0).any() and (np.abs(sb3) < 1.0).any()
    # float32 sums in another order: 3.5e-6 measured at these weights; room for other CPUs
    np.testing.assert_allclose(ours, sb3, rtol=0, atol=2e-5)
    with torch.no_grad():  # a changed policy is acted on as it is now (the actor is copied again)
        model.policy.action_net.bias.add_(0.5)
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0],
                               PPO.predict(model, obs, deterministic=True)[0], rtol=0, atol=2e-5)  # fmt: skip
    saved = io.BytesIO()  # the copy is not saved with the model (a checkpoint after an evaluation)
    model.save(saved)
    assert "_numpy_actor_cache" not in zipfile.ZipFile(saved).read("data").decode()
    single, _ = model.predict(obs[0], deterministic=True)
    np.testing.assert_array_equal(single, PPO.predict(model, obs[0], deterministic=True)[0])
    torch.manual_seed(5)
    stochastic, _ = model.predict(obs, deterministic=False)
    torch.manual_seed(5)
    np.testing.assert_array_equal(stochastic, PPO.predict(model, obs, deterministic=False)[0])


@pytest.mark.parametrize("hold", [1, 3])
def test_batched_rollouts_collect_what_sb3_collects(tmp_path, monkeypatch, hold):
    """Two rollouts, with PPO's update between them: the batched collection's buffer (observations,
    actions, rewards with the time limit's bootstrapped value, episode starts: to the bit; values,
    log-probabilities, advantages, returns: to float32 rounding), the normaliser's statistics and
    the episodes the monitor counted equal SB3's own collect_rollouts with the same noise; with
    each action held 3 cycles too (action_hold: the batched env steps the hold)."""
    from dualarm_gym.agents.batched_rollouts import ppo_class

    ours, ours_cb = _model(tmp_path / "ours", "batched", action_hold=hold)
    sb3, sb3_cb = _model(tmp_path / "sb3", "sb3", action_hold=hold)
    assert type(ours) is ppo_class() and type(sb3) is not ppo_class()
    for k, seed in enumerate((3, 4)):
        a, b = _collect(ours, ours_cb, seed, monkeypatch), _collect(sb3, sb3_cb, seed, monkeypatch)
        for name in ("observations", "actions", "episode_starts"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        for name in ("rewards", "values", "log_probs", "advantages", "returns"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=RTOL, atol=1e-6, err_msg=name)
        assert a.full and a.pos == a.buffer_size
        if k == 0:
            assert np.abs(a.rewards).max() > 0  # the score's window was reached
            assert a.episode_starts[1:].any()  # an episode ended within the rollout (bootstrapped)
        for name in ("obs_rms", "ret_rms"):
            x, y = getattr(ours.env, name), getattr(sb3.env, name)
            np.testing.assert_array_equal(x.mean, y.mean, err_msg=name)
            np.testing.assert_array_equal(x.var, y.var, err_msg=name)
            assert x.count == y.count
        np.testing.assert_array_equal(ours.env.returns, sb3.env.returns)
        assert ours.num_timesteps == sb3.num_timesteps == (k + 1) * N_STEPS * N_ENVS  # decisions
        assert [e["l"] for e in ours.ep_info_buffer] == [e["l"] for e in sb3.ep_info_buffer]
        assert [e["r"] for e in ours.ep_info_buffer] == [e["r"] for e in sb3.ep_info_buffer]
        # PPO's update of the buffer (SB3's own, either way); then one policy for both again: the
        # updates' minibatches are drawn in turn from numpy's generator, so they differ
        ours.train()
        sb3.policy.load_state_dict(ours.policy.state_dict())


def test_a_batched_run_is_repeated_by_its_seed(tmp_path):
    """Two short trainings with rollouts 'batched' and one seed end with the same policy and
    normaliser, to the bit; their exploration comes from torch's seeded generator."""
    from dualarm_gym import agents
    from dualarm_gym.agents import training

    states = []
    for i in range(2):
        config = _config(tmp_path, "batched")
        training.train(config, tmp_path / f"run{i}", progress=False)
        agent = agents.load(tmp_path / f"run{i}")
        policy = {k: v.numpy().copy() for k, v in agent.model.policy.state_dict().items()}
        states.append((policy, agent.vec_normalize.obs_rms.mean.copy()))
    (p0, m0), (p1, m1) = states
    assert p0.keys() == p1.keys()
    for k in p0:
        np.testing.assert_array_equal(p0[k], p1[k], err_msg=k)
    np.testing.assert_array_equal(m0, m1)
    assert np.abs(p0["action_net.weight"]).max() > 0  # it trained: the policy left the zero action


def test_a_run_cut_staggered_trains_on_every_env_step(tmp_path):
    """``stagger_mode: cut`` (score.yml's): PPO's envs start at the episode's beginning, none
    stepped ahead, and env ``i``'s first episode ends as a time limit after ``(1 - i/4)`` of an
    episode (1.3 s, 162 cycles: 41 cycles for env 3, within the first rollout), its last value
    bootstrapped; every env step of the rollout is one PPO trains on."""
    model, callback = _model(tmp_path, "batched", stagger_mode="cut")
    raw = model.env.venv.venv
    assert raw.stagger == "cut" and list(raw.venv.step_counts) == [0, 0, 0, 0]
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, N_STEPS)
    starts = model.rollout_buffer.episode_starts
    assert [np.flatnonzero(starts[1:, i]).tolist() for i in range(N_ENVS)] == [[], [], [], [40]]
    assert [e["l"] for e in model.ep_info_buffer] == [41]
    assert list(raw.venv.step_counts) == [64, 64, 64, 64 - 41]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"rollouts": "fast"}, "unknown rollouts 'fast'"),
        ({"frame_stack": 2}, "rollouts 'batched' is built on PPO's memoryless MLP policy"),
        ({"privileged": "critic"}, "rollouts 'batched' is built on PPO's memoryless MLP policy"),
    ],
)
def test_batched_rollouts_refuse_what_they_are_not_built_for(tmp_path, changes, message):
    from dualarm_gym.errors import DualArmError

    changes = dict(changes)
    with pytest.raises(DualArmError, match=message):
        _config(tmp_path, changes.pop("rollouts", "batched"), **changes)


def test_batched_rollouts_need_the_batched_env(tmp_path):
    from dualarm_gym.agents import training
    from dualarm_gym.errors import DualArmError

    config = _config(tmp_path, "batched", stagger_starts=False)
    with pytest.raises(DualArmError, match="rollouts 'batched' needs vec_env 'batch'"):
        training.make_config("DualArmTable-v0", hyperparams=config.hyperparams_file, vec_env="dummy")


def test_the_batched_env_gives_infos_only_where_episodes_end():
    """BatchedVecEnv(infos="ends"): the envs whose episode ended get the info that "all" gives
    them (its terminal observation, its time limit); the others an empty dict."""
    from dualarm_gym.agents.vec_env import BatchedVecEnv

    kwargs = {"episode_seconds": 0.1}
    envs = {m: BatchedVecEnv("DualArmTable-v0", 3, kwargs, stagger=True, infos=m) for m in ("all", "ends")}
    try:
        for venv in envs.values():
            venv.seed(5)
            venv.reset()
        zero = np.zeros((3, 6))
        seen_end = False
        for _ in range(14):
            out = {}
            for mode, venv in envs.items():
                venv.step_async(zero)
                out[mode] = venv.step_wait()
            (obs_a, r_a, d_a, i_a), (obs_e, r_e, d_e, i_e) = out["all"], out["ends"]
            np.testing.assert_array_equal(obs_a, obs_e)
            np.testing.assert_array_equal(r_a, r_e)
            np.testing.assert_array_equal(d_a, d_e)
            for i in range(3):
                if d_a[i]:
                    seen_end = True
                    assert i_e[i].keys() == i_a[i].keys()
                    last = i_a[i]["terminal_observation"]
                    np.testing.assert_array_equal(i_e[i]["terminal_observation"], last)
                    assert i_e[i]["TimeLimit.truncated"] == i_a[i]["TimeLimit.truncated"]
                else:
                    assert i_e[i] == {} and "TimeLimit.truncated" in i_a[i]
        assert seen_end
    finally:
        for venv in envs.values():
            venv.close()
