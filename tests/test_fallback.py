"""The fallback to the zero action (``agents/fallback.py``), on a policy trained, fitted and loaded
by the user's path: it probes with the zero action first, against the zero action's own ranges,
and an episode it trips in the probe is the analytic controller's step for step; after the probe
it does not act on the episodes it was fitted on, it switches (latched, until the next episode)
on an observation outside its ranges and on an oscillating force error, and its file is part of
what ``agents.load`` reads and fingerprints."""

import json

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.agent_files import DamagedAgent, read_agent  # noqa: E402
from dualarm_gym.agents.fallback import MARGIN, WATCHED, FallbackAgent  # noqa: E402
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
    # the probe kept whatever it costs here: its own test below holds the choice
    fallback.make(folder / "run", folder / "with_fallback", episodes=2, probe_tolerance=np.inf)
    return folder


def _obs_of(env, agent, seed, probe=0):
    """The observations of ``agent``'s episode, the zero action in its first ``probe`` steps."""
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for step in range(env.max_steps - 1):
        action = agent.predict(obs, deterministic=True)[0]
        obs, *_ = env.step(np.zeros_like(action) if step < probe else action)
        out.append(obs)
    return out


def _ranges(observations):
    w = np.asarray([o[WATCHED] for o in observations], dtype=float)
    lo, hi = w.min(axis=0), w.max(axis=0)
    width = np.maximum(hi - lo, 1e-6)
    return lo - MARGIN * width, hi + MARGIN * width


def test_the_fitted_policy_probes_then_acts_as_itself_where_it_was_fitted(shipped):
    plain = agents.load(shipped / "run")
    wrapped = agents.load(shipped / "with_fallback")
    assert isinstance(wrapped, FallbackAgent) and not isinstance(plain, FallbackAgent)
    probe = wrapped.bounds["probe_steps"]
    assert probe == 62  # 0.5 s at 125 Hz
    env = DualArmEnv(task="table", episode_seconds=1.6)
    observations = _obs_of(env, plain, VALIDATION_SEED, probe)
    start = True
    for k, obs in enumerate(observations):
        a, _ = wrapped.predict(obs, episode_start=np.array([start]))
        start = False
        mine = plain.predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(a, np.zeros_like(mine) if k < probe else mine)
    assert wrapped.fell_back is None
    assert np.abs(plain.predict(observations[10], deterministic=True)[0]).max() > 0  # it would act there
    assert np.abs(plain.predict(observations[50], deterministic=True)[0]).max() > 0  # it does act
    # the probe's ranges are the zero action's own on the first 256 validation episodes
    zero = []
    for k in range(256):
        obs, _ = env.reset(seed=VALIDATION_SEED + k)
        for _ in range(probe):
            zero.append(obs)
            obs, *_ = env.step(np.zeros(env.action_space.shape))
    assert wrapped.bounds["probe_episodes"] == 256
    lo, hi = _ranges(zero)
    np.testing.assert_allclose(wrapped.bounds["probe_low"], lo, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(wrapped.bounds["probe_high"], hi, rtol=1e-9, atol=1e-12)


def test_an_episode_tripped_in_the_probe_is_the_analytic_controllers(shipped, tmp_path):
    """On the user's path (``agents.load``, ``run_episode``): a fallback whose probe ranges the
    episode leaves at its last probe step runs the zero action's episode exactly; the same
    fallback with the probe's ranges open lets the policy act, and the episode differs."""
    from dualarm_gym.agents import AnalyticAgent
    from dualarm_gym.evaluation.runner import run_episode

    env = DualArmEnv(task="table", episode_seconds=1.6)
    zero = run_episode(AnalyticAgent(env.action_space.shape[0]), env, 7)
    bounds = json.loads((shipped / "with_fallback" / "fallback.json").read_text())
    probe = bounds["probe_steps"]
    obs = _obs_of(env, agents.load(shipped / "run"), 7, env.max_steps)[:probe]
    w = np.asarray([o[WATCHED] for o in obs])
    entry = int(np.argmax(w[-1] - w[:-1].max(axis=0)))  # an entry the last probe step alone tops
    assert w[-1, entry] > w[:-1, entry].max()

    def run_with(probe_high):
        copy = tmp_path / f"copy_{len(list(tmp_path.iterdir()))}"
        copy.mkdir()
        for f in (shipped / "with_fallback").iterdir():
            (copy / f.name).write_bytes(f.read_bytes())
        (copy / "fallback.json").write_text(json.dumps({**bounds, "probe_high": probe_high}))
        agent = agents.load(copy)
        return agent, run_episode(agent, env, 7)

    high = np.full(len(bounds["probe_high"]), np.inf)
    high[entry] = 0.5 * (w[-1, entry] + w[:-1, entry].max())
    tripped, episode = run_with(high.tolist())
    assert tripped.fell_back == probe - 1
    np.testing.assert_array_equal(episode.log, zero.log)
    assert episode.episode_return == zero.episode_return
    opened, episode = run_with([float("inf")] * len(high))
    assert opened.fell_back is None and not np.array_equal(episode.log, zero.log)


def test_it_falls_back_outside_its_ranges_and_on_oscillation_until_the_next_episode(shipped):
    wrapped = agents.load(shipped / "with_fallback")
    env = DualArmEnv(task="table", episode_seconds=1.6)
    probe = wrapped.bounds["probe_steps"]
    observations = _obs_of(env, agents.load(shipped / "run"), VALIDATION_SEED, probe)
    far = observations[probe + 10].copy()
    far[13] += 1e3  # an F/T force far beyond anything it met
    wrapped.predict(observations[0], episode_start=np.array([True]))
    for obs in observations[1 : probe + 10]:
        wrapped.predict(obs)
    a, _ = wrapped.predict(far)
    np.testing.assert_array_equal(a, 0.0)
    assert wrapped.fell_back == probe + 10
    a, _ = wrapped.predict(observations[probe + 11])  # latched: back in range, still the zero action
    np.testing.assert_array_equal(a, 0.0)
    assert np.abs(wrapped.agent.predict(observations[probe + 11])[0]).max() > 0
    for k, obs in enumerate(observations[: probe + 12]):  # a new episode: the policy acts after the probe
        a, _ = wrapped.predict(obs, episode_start=np.array([k == 0]))
    assert wrapped.fell_back is None and np.array_equal(a, wrapped.agent.predict(obs)[0])
    # an oscillating force error after the ramp, each observation inside the ranges
    bounds = wrapped.bounds
    base = observations[-1].copy()
    amplitude = 3.0 * bounds["max_force_error_std"] + 1e-3
    lo, hi = bounds["low"][13], bounds["high"][13]
    for k in range(bounds["ramp_steps"] + 2 * bounds["window_steps"]):
        obs = observations[k].copy() if k < probe else base.copy()  # the probe on its own ranges
        if k >= bounds["ramp_steps"]:
            obs[13] = np.clip(base[13] + (amplitude if k % 2 else -amplitude), lo + 1e-9, hi - 1e-9)
        wrapped.predict(obs, episode_start=np.array([k == 0]))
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
    from dualarm_gym.agents.schedule import N_FEATURES, LinearScheduleAgent, write_schedule

    kwargs = {"episode_seconds": 1.6}
    params = np.random.default_rng(2).normal(0.0, 0.3, (6, N_FEATURES + 1))
    held = LinearScheduleAgent(params, -20.0, "DualArmTable-v0", kwargs, hold=25)
    write_schedule(tmp_path / "s.json", held, {"made": "here"})
    bounds = fallback.make(
        tmp_path / "s.json", tmp_path / "s_fallback.json", episodes=1, probe_tolerance=np.inf
    )
    env = DualArmEnv(task="table", **kwargs)  # no conditions: fit keeps the split unset
    probe = bounds["probe_steps"]
    obs, _ = env.reset(seed=VALIDATION_SEED)
    seen, state = [obs], None
    for t in range(env.max_steps - 1):
        action, state = held.predict(obs, state=state, episode_start=np.array([t == 0]))
        obs, *_ = env.step(np.zeros_like(action) if t < probe else action)  # the probe: the zero action
        seen.append(obs)
    lo, hi = _ranges(seen[probe:])  # after the probe (the probe's ranges: the zero action's, above)
    np.testing.assert_allclose(bounds["low"], lo, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bounds["high"], hi, rtol=1e-9, atol=1e-12)


def test_a_probe_of_zero_seconds_is_none_and_a_bad_one_is_named(shipped, tmp_path):
    """``--probe 0`` fits the fallback as it was before the probe: the policy acts from the first
    step; a probe of the whole episode or a negative one is refused, naming what is allowed; and
    bounds written before the probe (format 1) load as having none."""
    fallback.main([str(shipped / "run"), "--out", str(tmp_path / "none"), "--episodes", "1", "--probe", "0"])
    bounds = json.loads((tmp_path / "none" / "fallback.json").read_text())
    assert bounds["probe_steps"] == 0 and "probe_low" not in bounds
    plain, wrapped = agents.load(shipped / "run"), agents.load(tmp_path / "none")
    env = DualArmEnv(task="table", episode_seconds=1.6)
    obs = env.reset(seed=VALIDATION_SEED)[0]
    a, _ = wrapped.predict(obs, episode_start=np.array([True]))
    assert np.abs(a).max() > 0 and np.array_equal(a, plain.predict(obs, deterministic=True)[0])
    old = {k: v for k, v in bounds.items() if k != "probe_steps"}
    a, _ = FallbackAgent(plain, {**old, "format": "dualarm_gym fallback 1"}).predict(
        obs, episode_start=np.array([True])
    )
    np.testing.assert_array_equal(a, plain.predict(obs, deterministic=True)[0])
    for bad in ("1.6", "-0.1", "nan"):
        with pytest.raises(
            DualArmError, match=r"probe_seconds must be at least 0 and shorter than the episode \(1.6 s\)"
        ):
            fallback.make(shipped / "run", tmp_path / f"bad{bad}", episodes=1, probe_seconds=float(bad))


def _validation_rmse(env, agent, seeds, probe):
    """The scored force RMSE, from the env's info (the contact force against the desired force,
    t > 1 s), of ``agent``'s rollouts with the zero action in their first ``probe`` steps."""
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        errors = []
        for step in range(env.max_steps):
            action = agent.predict(obs, deterministic=True)[0]
            obs, _, terminated, truncated, info = env.step(np.zeros_like(action) if step < probe else action)
            if info["time"] > 1.0:
                errors.append(info["contact_normal_force"] - info["desired_force"])
            if terminated or truncated:
                break
        out.append(np.sqrt(np.mean(np.square(errors))))
    return float(np.mean(out))


def test_the_probe_is_kept_only_where_it_costs_little_on_the_validation_episodes(shipped, tmp_path):
    """The choice's two scores are the policy's own validation RMSE with the zero action in the
    probe and without it; the probe is kept where the first is within the tolerance of the
    second, and left out (the fallback fitted without one) where it is not."""
    plain = agents.load(shipped / "run")
    env = DualArmEnv(task="table", episode_seconds=1.6)
    seeds = [VALIDATION_SEED, VALIDATION_SEED + 1]
    with_probe, without = _validation_rmse(env, plain, seeds, 62), _validation_rmse(env, plain, seeds, 0)
    assert abs(with_probe - without) > 1e-4  # the probe changes the episodes: a choice to make
    tolerance = with_probe / without - 1.0
    for tol, kept in ((tolerance + 1e-6, True), (tolerance - 1e-6, False)):
        out = tmp_path / f"kept_{kept}"
        fallback.make(shipped / "run", out, episodes=2, probe_tolerance=tol)
        bounds = agents.load(out).bounds
        choice = bounds["probe_choice"]
        assert choice["kept"] is kept and bounds["probe_steps"] == (62 if kept else 0)
        assert ("probe_low" in bounds) is kept
        np.testing.assert_allclose(choice["validation_force_rmse"]["with"], with_probe, rtol=1e-9)
        np.testing.assert_allclose(choice["validation_force_rmse"]["without"], without, rtol=1e-9)


@pytest.mark.recorded
def test_a_shipped_fallback_is_what_the_fit_gives_now(tmp_path):
    """The shipped table `J_R` search's fallback, fitted again from its schedule by today's code,
    gives the bounds it ships with (a fallback changed without `scripts/heldout_fallbacks.sh`
    would leave every shipped fallback row stale): the same steps and choice, the ranges and the
    scores to a tolerance far above other CPUs' rounding (measured: identical on AMD EPYC)."""
    from dualarm_gym.agents import PRETRAINED_DIR

    folder = PRETRAINED_DIR / "heldout"
    shipped = json.loads((folder / "table_JR_search_fallback.json").read_text())["fallback"]
    again = fallback.make(folder / "table_JR_search.json", tmp_path / "again.json")
    assert sorted(again) == sorted(shipped)
    for key in ("format", "episodes", "validation_seed", "probe_steps", "probe_episodes", "window_steps",
                "ramp_steps"):  # fmt: skip
        assert again[key] == shipped[key], key
    for key in ("low", "high", "probe_low", "probe_high"):
        np.testing.assert_allclose(again[key], shipped[key], rtol=1e-4, atol=1e-6, err_msg=key)
    np.testing.assert_allclose(again["max_force_error_std"], shipped["max_force_error_std"], rtol=1e-3)
    mine, theirs = again["probe_choice"], shipped["probe_choice"]
    assert mine["kept"] is theirs["kept"] is True and mine["tolerance"] == theirs["tolerance"]
    for key in ("with", "without"):
        np.testing.assert_allclose(
            mine["validation_force_rmse"][key], theirs["validation_force_rmse"][key], rtol=1e-3
        )
