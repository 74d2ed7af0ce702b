"""The fallback to the zero action (``agents/fallback.py``), on a policy trained, fitted and loaded
by the user's path: it does not act on the episodes it was fitted on, it switches (latched, until
the next episode) on an observation outside its ranges and on an oscillating force error, and its
file is part of what ``agents.load`` reads and fingerprints."""

import json

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.agent_files import DamagedAgent, read_agent  # noqa: E402
from dualarm_gym.agents.fallback import FallbackAgent  # noqa: E402
from dualarm_gym.agents.residual_setup import VALIDATION_SEED  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.experiments import fallback  # noqa: E402

TINY = dict(n_steps=64, batch_size=64, n_epochs=2, checkpoint_every=256, keep_checkpoints=2,
            eval_every=10**6, n_eval_episodes=1, n_envs=2, learning_rate=3e-3)  # fmt: skip


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fallback")
    hyper = _hyperparams_file(folder, "tiny.yml", 1.6, **TINY)
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=hyper)
    training.train(config, folder / "run", progress=False)
    fallback.make(folder / "run", folder / "with_fallback", episodes=2)
    return folder


def _obs_of(env, agent, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(env.max_steps - 1):
        obs, *_ = env.step(agent.predict(obs, deterministic=True)[0])
        out.append(obs)
    return out


def test_the_fitted_policy_acts_as_itself_where_it_was_fitted(shipped):
    plain = agents.load(shipped / "run")
    wrapped = agents.load(shipped / "with_fallback")
    assert isinstance(wrapped, FallbackAgent) and not isinstance(plain, FallbackAgent)
    env = DualArmEnv(task="table", episode_seconds=1.6)
    observations = _obs_of(env, plain, VALIDATION_SEED)
    start = True
    for obs in observations:
        a, _ = wrapped.predict(obs, episode_start=np.array([start]))
        start = False
        np.testing.assert_array_equal(a, plain.predict(obs, deterministic=True)[0])
    assert wrapped.fell_back is None
    assert np.abs(plain.predict(observations[50], deterministic=True)[0]).max() > 0  # it does act


def test_it_falls_back_outside_its_ranges_and_on_oscillation_until_the_next_episode(shipped):
    wrapped = agents.load(shipped / "with_fallback")
    env = DualArmEnv(task="table", episode_seconds=1.6)
    observations = _obs_of(env, agents.load(shipped / "run"), VALIDATION_SEED)
    far = observations[10].copy()
    far[13] += 1e3  # an F/T force far beyond anything it met
    wrapped.predict(observations[0], episode_start=np.array([True]))
    a, _ = wrapped.predict(far)
    np.testing.assert_array_equal(a, 0.0)
    a, _ = wrapped.predict(observations[11])  # latched: back in range, still the zero action
    np.testing.assert_array_equal(a, 0.0)
    a, _ = wrapped.predict(observations[0], episode_start=np.array([True]))  # a new episode
    assert wrapped.fell_back is None and np.array_equal(a, wrapped.agent.predict(observations[0])[0])
    # an oscillating force error after the ramp, each observation inside the ranges
    bounds = wrapped.bounds
    base = observations[-1].copy()
    wrapped.predict(base, episode_start=np.array([True]))
    amplitude = 3.0 * bounds["max_force_error_std"] + 1e-3
    lo, hi = bounds["low"][13], bounds["high"][13]
    for k in range(bounds["ramp_steps"] + 2 * bounds["window_steps"]):
        obs = base.copy()
        if k >= bounds["ramp_steps"]:
            obs[13] = np.clip(base[13] + (amplitude if k % 2 else -amplitude), lo + 1e-9, hi - 1e-9)
        wrapped.predict(obs)
    assert hi - lo > 2 * amplitude  # the oscillation fits inside the ranges: the window must see it
    assert wrapped.fell_back is not None and wrapped.fell_back >= bounds["ramp_steps"]


def test_the_fallback_file_is_read_checked_and_fingerprinted(shipped, tmp_path):
    folder = shipped / "with_fallback"
    before = read_agent(folder).sha256
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in folder.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    bounds = json.loads((copy / "fallback.json").read_text())
    bounds["max_force_error_std"] *= 2
    (copy / "fallback.json").write_text(json.dumps(bounds))
    assert read_agent(copy).sha256 != before
    (copy / "fallback.json").write_text("{")
    with pytest.raises(DamagedAgent, match="fallback.json is not a fallback's bounds"):
        agents.load(copy)


def test_fitting_into_a_folder_of_other_files_is_refused(shipped, tmp_path):
    (tmp_path / "notes.md").write_text("my own")
    with pytest.raises(DualArmError, match="holds files and no fallback.json"):
        fallback.make(shipped / "run", tmp_path, episodes=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.md"]


def test_a_schedule_carries_its_fallback_in_its_file(tmp_path):
    from dualarm_gym.agents.constant import load_constant
    from dualarm_gym.agents.schedule import N_FEATURES, LinearScheduleAgent, write_schedule

    kwargs = {"episode_seconds": 1.6}
    plain = LinearScheduleAgent(np.full((6, N_FEATURES + 1), 0.01), -20.0, "DualArmTable-v0", kwargs)
    write_schedule(tmp_path / "s.json", plain, {"made": "here"})
    bounds = fallback.make(tmp_path / "s.json", tmp_path / "s_fallback.json", episodes=1)
    agent, env_id, _ = load_constant(tmp_path / "s_fallback.json")
    assert isinstance(agent, FallbackAgent) and env_id == "DualArmTable-v0"
    assert agent.bounds == bounds and not isinstance(load_constant(tmp_path / "s.json")[0], FallbackAgent)
    with pytest.raises(DualArmError, match="has a fallback already"):
        fallback.make(tmp_path / "s_fallback.json", tmp_path / "again.json", episodes=1)


def test_the_fit_rolls_a_held_schedule_out_as_the_evaluation_does(tmp_path):
    """A schedule that holds its decision 25 cycles: the fitted ranges are those of its own
    validation episode, stepped with its state passed back (as ``run_episode`` does); without the
    state it would decide every cycle and be fitted on another rollout."""
    from dualarm_gym.agents.fallback import MARGIN, WATCHED
    from dualarm_gym.agents.schedule import N_FEATURES, LinearScheduleAgent, write_schedule

    kwargs = {"episode_seconds": 1.6}
    params = np.random.default_rng(2).normal(0.0, 0.3, (6, N_FEATURES + 1))
    held = LinearScheduleAgent(params, -20.0, "DualArmTable-v0", kwargs, hold=25)
    write_schedule(tmp_path / "s.json", held, {"made": "here"})
    bounds = fallback.make(tmp_path / "s.json", tmp_path / "s_fallback.json", episodes=1)
    env = DualArmEnv(task="table", **kwargs)  # no conditions: fit keeps the split unset
    obs, _ = env.reset(seed=VALIDATION_SEED)
    seen, state = [obs[WATCHED]], None
    for t in range(env.max_steps - 1):
        action, state = held.predict(obs, state=state, episode_start=np.array([t == 0]))
        obs, *_ = env.step(action)
        seen.append(obs[WATCHED])
    seen = np.asarray(seen, dtype=float)
    lo, hi = seen.min(axis=0), seen.max(axis=0)
    width = np.maximum(hi - lo, 1e-6)
    np.testing.assert_allclose(bounds["low"], lo - MARGIN * width, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bounds["high"], hi + MARGIN * width, rtol=1e-9, atol=1e-12)
