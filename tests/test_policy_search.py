"""Policy search on the score (``dualarm_gym.experiments.policy_search``) and its linear gain
schedule (``agents/schedule.py``): the batched scoring is the single env's episode, the zero
schedule is the analytic controller, the zero action is always a candidate of the choice, and an
interrupted search resumes to the same result."""

import json
import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("cma")

from dualarm_gym.agents.constant import ConstantAgent  # noqa: E402
from dualarm_gym.agents.policies import AnalyticAgent  # noqa: E402
from dualarm_gym.agents.schedule import N_FEATURES, LinearScheduleAgent, load_schedule  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import agent_settings, load_agent, run_episode  # noqa: E402
from dualarm_gym.experiments import policy_search  # noqa: E402

SHORT = {**policy_search.TRAINING_ENV, "episode_seconds": 1.6}


def _single_return(params, seed):
    env = gym.make("DualArmTable-v0", **SHORT)
    agent = LinearScheduleAgent(params, -20.0)
    return run_episode(agent, env, seed).episode_return


def test_the_batched_scores_are_the_single_envs_episodes():
    rng = np.random.default_rng(0)
    params = np.stack([np.zeros((6, N_FEATURES + 1)), rng.normal(0, 0.2, (6, N_FEATURES + 1))])
    venv = policy_search.make_batch("DualArmTable-v0", SHORT, 5)  # a spare row stays idle
    got = policy_search.batch_returns(venv, params, [3, 11])
    venv.close()
    for i in range(2):
        for j, seed in enumerate((3, 11)):
            assert got[i, j] == pytest.approx(_single_return(params[i], seed), rel=1e-12, abs=1e-9)
    zero = run_episode(AnalyticAgent(), gym.make("DualArmTable-v0", **SHORT), 3).episode_return
    assert got[0, 0] == pytest.approx(zero, rel=1e-12)


def test_the_search_keeps_the_zero_action_as_a_candidate_and_resumes(tmp_path):
    args = ("DualArmTable-v0", {"episode_seconds": 1.6})
    per_generation = 4 * 2 * 200
    small = dict(popsize=4, episodes_per_generation=2, validation_episodes=2, progress=False)
    whole = policy_search.search(*args, tmp_path / "whole.json", 3 * per_generation, **small)
    val = whole["validation"]["returns"]
    assert len(val) == 4  # the zero action and each generation's mean
    zero = np.mean([_single_return(np.zeros((6, N_FEATURES + 1)), s) for s in (20_000, 20_001)])
    assert val[0] == pytest.approx(zero, rel=1e-12)
    assert whole["selected_generation"] == int(np.argmax(val))
    agent = load_schedule(tmp_path / "whole.json")
    # the evaluation's own loading: dualarm-eval --agent takes the file as it takes a constant's
    assert agent_settings(tmp_path / "whole.json") == ("DualArmTable-v0", agent.env_kwargs)
    assert isinstance(load_agent(str(tmp_path / "whole.json")), LinearScheduleAgent)
    expected = np.zeros((6, N_FEATURES + 1)) if whole["zero_action_won"] else agent.params
    np.testing.assert_array_equal(agent.params, expected)
    # two generations, then on to three: the same search
    policy_search.search(*args, tmp_path / "resumed.json", 2 * per_generation, **small)
    resumed = policy_search.search(*args, tmp_path / "resumed.json", 3 * per_generation, **small)
    assert resumed["history"] == whole["history"]
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("whole.json", "resumed.json"))
    assert a["schedule"]["params"] == b["schedule"]["params"]


def test_the_search_and_the_schedule_refuse_what_they_cannot_do(tmp_path):
    with pytest.raises(DualArmError, match="trains on split 'train'"):
        policy_search.search("DualArmTable-v0", {"split": "heldout"}, tmp_path / "x.json", 10**6)
    (tmp_path / "mine.json").write_text('{"my": "own"}')
    with pytest.raises(DualArmError, match="not a schedule's result file"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "mine.json", 10**6)
    assert (tmp_path / "mine.json").read_text() == '{"my": "own"}'
    with pytest.raises(DualArmError, match="below one generation"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 100)
    with pytest.raises(DualArmError, match="finite"):
        LinearScheduleAgent(np.full((6, N_FEATURES + 1), np.nan), -20.0)
    bad = {"env_id": "DualArmTable-v0", "env_kwargs": {}, "schedule": {"format": "other"}}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(DualArmError, match="'schedule' is not a linear gain schedule"):
        load_schedule(tmp_path / "bad.json")


def test_the_cvar_share_scores_the_worst_episodes_and_a_start_is_a_candidate(tmp_path):
    """``--cvar``: the choice scores each candidate by its worst episodes, here the worse of two
    single-env episodes; ``--start``: a constant residual is where the search starts and a
    candidate of the choice, scored as that constant's own agent scores."""
    assert policy_search.cvar(np.array([[3.0, -1.0, 2.0, 0.0]]), 0.5) == pytest.approx(-0.5)
    assert policy_search.cvar(np.array([3.0, -1.0, 2.0]), 1.0) == pytest.approx(4.0 / 3.0)
    action = [0.2, -0.1, 0.3, 0.0, -0.2, 0.4]
    start = tmp_path / "constant.json"
    doc = {"env_id": "DualArmTable-v0", "env_kwargs": SHORT, "constant_action": action}
    start.write_text(json.dumps(doc))
    small = dict(popsize=4, episodes_per_generation=2, validation_episodes=2, progress=False)
    rec = policy_search.search("DualArmTable-v0", {"episode_seconds": 1.6}, tmp_path / "s.json", 1600,
                               cvar_alpha=0.5, start=start, **small)  # fmt: skip
    zero = [_single_return(np.zeros((6, N_FEATURES + 1)), s) for s in (20_000, 20_001)]
    constant = [
        run_episode(ConstantAgent(action), gym.make("DualArmTable-v0", **SHORT), s).episode_return
        for s in (20_000, 20_001)
    ]
    val = rec["validation"]
    assert val["candidates"] == ["zero action", "start", "generation 1"]
    assert val["returns"][0] == pytest.approx(min(zero), rel=1e-12)
    assert val["returns"][1] == pytest.approx(min(constant), rel=1e-6)
    assert rec["cvar"] == 0.5 and np.asarray(rec["start"])[:, -1] == pytest.approx(action)
    assert rec["selected"] == val["candidates"][int(np.argmax(val["returns"]))]
    # the generation's candidates, drawn again from CMA-ES's own seed around the start, each
    # scored by the worse of its two paired single-env episodes
    import cma

    x0 = np.zeros((6, N_FEATURES + 1))
    x0[:, -1] = np.float32(action)  # the constant as its own agent acts it
    es = cma.CMAEvolutionStrategy(x0.ravel(), 0.01, {"popsize": 4, "seed": 1, "verbose": -9})
    gen = rec["history"][0]
    worst = [min(_single_return(np.reshape(x, (6, -1)), s) for s in gen["seeds"]) for x in es.ask()]
    assert gen["best"] == pytest.approx(max(worst), rel=1e-9) and gen["mean"] == pytest.approx(np.mean(worst))
    # the first generation is drawn around the start: its mean moved from it by sigma's scale only
    state = pickle.loads((tmp_path / "s.json.state").read_bytes())
    first = np.asarray(state["means"][0]).reshape(6, -1)
    assert np.abs(first[:, -1] - action).max() < 0.05 and np.abs(first[:, :-1]).max() < 0.05


def test_a_cvar_share_or_a_start_the_search_cannot_use_is_refused(tmp_path):
    for alpha in (0.0, 1.5):
        with pytest.raises(DualArmError, match=r"CVaR share is in \(0, 1\]"):
            policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 10**6, cvar_alpha=alpha)
    other = tmp_path / "other.json"
    other.write_text(
        json.dumps({"env_id": "DualArmCabinet-v0", "env_kwargs": {}, "constant_action": [0.0] * 6})
    )
    with pytest.raises(DualArmError, match="made for 'DualArmCabinet-v0', the search runs 'DualArmTable-v0'"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 10**6, start=other)
    neither = tmp_path / "neither.json"
    neither.write_text(
        json.dumps({"env_id": "DualArmTable-v0", "env_kwargs": {}, "actions_by_seed": {"0": [0.0] * 6}})
    )
    with pytest.raises(DualArmError, match="neither a constant residual"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 10**6, start=neither)
    wide = tmp_path / "wide.json"
    wide.write_text(
        json.dumps({"env_id": "DualArmTable-v0", "env_kwargs": {}, "constant_action": [2.0] + [0.0] * 5})
    )
    with pytest.raises(DualArmError, match=r"6 finite entries in \[-1, 1\]"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 10**6, start=wide)


# -- the slower schedule: a decision held for k control cycles ---------------------------------


def test_a_held_schedule_acts_its_decision_for_k_cycles_on_the_user_s_path(tmp_path):
    """``hold = 4``: through the evaluation's own loop (the state passed back, as ``run_episode``
    passes it), the action is the every-cycle schedule's action at the block's first observation,
    held for 4 cycles; the batched search scores the same episodes."""
    rng = np.random.default_rng(1)
    params = rng.normal(0, 0.3, (6, N_FEATURES + 1))
    held, every = LinearScheduleAgent(params, -20.0, hold=4), LinearScheduleAgent(params, -20.0)
    env = gym.make("DualArmTable-v0", **SHORT)
    obs, _ = env.reset(seed=5)
    state, changes, last = None, 0, None
    for t in range(40):
        action, state = held.predict(obs, state=state, episode_start=np.array([t == 0]))
        if t % 4 == 0:
            decision, _ = every.predict(obs)
        np.testing.assert_array_equal(action, decision)
        changes += last is not None and t % 4 == 0 and not np.array_equal(action, last)
        last = action
        obs, *_ = env.step(action)
    assert changes >= 8  # it does decide anew at each block
    # a reset decides anew at once, whatever the held state says
    obs, _ = env.reset(seed=6)
    action, _ = held.predict(obs, state=state, episode_start=np.array([True]))
    np.testing.assert_array_equal(action, every.predict(obs)[0])
    env.close()
    venv = policy_search.make_batch("DualArmTable-v0", SHORT, 2)
    got = policy_search.batch_returns(venv, params[None], [3, 11], hold=4)
    venv.close()
    for j, seed in enumerate((3, 11)):
        want = run_episode(held, gym.make("DualArmTable-v0", **SHORT), seed).episode_return
        assert got[0, j] == pytest.approx(want, rel=1e-12, abs=1e-9)


def test_the_search_writes_its_hold_and_an_older_file_decides_every_cycle(tmp_path):
    small = dict(popsize=4, episodes_per_generation=2, validation_episodes=2, progress=False)
    rec = policy_search.search("DualArmTable-v0", {"episode_seconds": 1.6}, tmp_path / "h.json", 1600,
                               hold=25, **small)  # fmt: skip
    assert rec["hold"] == 25 and load_schedule(tmp_path / "h.json").hold == 25
    doc = json.loads((tmp_path / "h.json").read_text())
    del doc["schedule"]["hold"]
    (tmp_path / "old.json").write_text(json.dumps(doc))
    assert load_schedule(tmp_path / "old.json").hold == 1
    for bad in (0, 1.5, True):
        with pytest.raises(DualArmError, match="hold is a positive number of control cycles"):
            LinearScheduleAgent(np.zeros((6, N_FEATURES + 1)), -20.0, hold=bad)
    with pytest.raises(DualArmError, match="hold is a positive number"):
        policy_search.search("DualArmTable-v0", {}, tmp_path / "x.json", 10**6, hold=0)
