"""The per-condition oracle distilled: the probe-then-hold agent (dualarm_gym.agents.contextual)
on the env a user runs, its file, and the search and fit behind it (experiments/distill.py)."""

import dataclasses
import json
import math

import gymnasium as gym
import numpy as np
import pytest
import recorded

from dualarm_gym.agents.constant import load_constant
from dualarm_gym.agents.contextual import (
    FEATURES,
    ContextualGainsAgent,
    LinearGainModel,
    NeighbourGainModel,
    model_from_json,
    probe_features,
)
from dualarm_gym.errors import CorruptFile, DualArmError, InvalidObservation
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.experiments import distill

KW = {"control_hz": 125, "episode_seconds": 0.6, "robot": "fri", "conditions": "all", "split": "train"}
PROBE, START = 12, 2
# the observation's places, written out here (not read from the layout): the F/T reading along
# y_R is entry 13 (rel_pos_error 0-2, rel_rot_error 3-5, rel_twist 6-11, wrench 12-17), the
# desired force entry 18
WRENCH_Y, DESIRED = 13, 18


def _one_feature_model(weight: float, bias: float = 0.1) -> LinearGainModel:
    """stiffness_x = clip(bias + weight * log std of the force error); the other entries 0."""
    w = np.zeros((1, 6))
    w[0, 0] = weight
    return LinearGainModel(
        ("log_force_error_std",), np.zeros(1), np.ones(1), w, np.array([bias, 0, 0, 0, 0, 0.0]),
        np.full(6, -1.0), np.full(6, 1.0),
    )  # fmt: skip


def _episode(agent, seed: int, env_id: str = "DualArmTable-v0", **kw):
    """The observations an agent acted on and the actions it took, step by step."""
    env = gym.make(env_id, **{**KW, **kw})
    obs, _ = env.reset(seed=seed)
    state, start, seen, actions = None, np.ones(1, bool), [], []
    for _ in range(PROBE + 5):
        action, state = agent.predict(obs, state=state, episode_start=start)
        start = np.zeros(1, bool)
        seen.append(obs)
        actions.append(np.array(action))
        obs, *_ = env.step(action)
    env.close()
    return np.array(seen), np.array(actions)


def test_it_probes_with_the_zero_action_then_holds_the_models_action_of_the_window():
    agent = ContextualGainsAgent(_one_feature_model(0.2), PROBE, START)
    seen, actions = _episode(agent, seed=3)
    assert np.all(actions[:PROBE] == 0.0)
    window = seen[START:PROBE]
    by_hand = 0.1 + 0.2 * math.log(np.std(window[:, WRENCH_Y] - window[:, DESIRED]))
    expected = np.clip([by_hand, 0, 0, 0, 0, 0], -1, 1)
    np.testing.assert_allclose(actions[PROBE:], np.tile(expected, (5, 1)), rtol=1e-6, atol=1e-7)
    assert abs(actions[PROBE, 0]) > 1e-3  # the feature moved the action


def test_two_conditions_a_constant_cannot_tell_apart_get_different_gains():
    agent = ContextualGainsAgent(_one_feature_model(0.2), PROBE, START)
    (_, a), (_, b) = _episode(agent, seed=3), _episode(agent, seed=4)
    assert not np.allclose(a[PROBE], b[PROBE])
    assert np.all(a[:PROBE] == b[:PROBE])  # same start, the same probe


def test_an_episode_start_forgets_the_last_episode():
    """As a vector env's loop runs it: the state carried on, ``episode_start`` set at a reset."""
    agent = ContextualGainsAgent(_one_feature_model(0.2), PROBE, START)
    seen4, _ = _episode(agent, seed=4)
    seen3, fresh = _episode(ContextualGainsAgent(_one_feature_model(0.2), PROBE, START), seed=3)
    state = None
    for k, obs in enumerate(seen4[: PROBE + 2]):  # an episode on seed 4, past its probe
        _, state = agent.predict(obs, state=state, episode_start=np.array([k == 0]))
    for k, obs in enumerate(seen3):  # then one on seed 3, the state carried over
        action, state = agent.predict(obs, state=state, episode_start=np.array([k == 0]))
        np.testing.assert_array_equal(action, fresh[k])


def test_a_batch_keeps_one_record_per_row():
    agent = ContextualGainsAgent(_one_feature_model(0.2), PROBE, START)
    seen3, single3 = _episode(agent, seed=3)
    seen4, single4 = _episode(agent, seed=4)
    state, start = None, np.ones(2, bool)
    for k in range(PROBE + 5):
        actions, state = agent.predict(np.stack([seen3[k], seen4[k]]), state=state, episode_start=start)
        start = np.zeros(2, bool)
        np.testing.assert_array_equal(actions, np.stack([single3[k], single4[k]]))


def test_bad_observations_are_errors():
    agent = ContextualGainsAgent(_one_feature_model(0.2), PROBE, START, obs_dim=50)
    with pytest.raises(InvalidObservation, match=r"shape \(50,\)"):
        agent.predict(np.zeros(7))
    with pytest.raises(InvalidObservation, match="NaN"):
        agent.predict(np.full(50, np.nan))
    with pytest.raises(DualArmError, match="window_start"):
        ContextualGainsAgent(_one_feature_model(0.2), 4, 2)


def test_every_feature_against_its_definition_by_hand():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(20, 36))
    f = dict(zip(FEATURES, probe_features(w), strict=True))
    e = w[:, WRENCH_Y] - w[:, DESIRED]
    assert f["force_error_mean"] == pytest.approx(e.mean())
    assert f["log_force_error_std"] == pytest.approx(math.log(e.std()))
    assert f["log_force_rate_std"] == pytest.approx(math.log(np.diff(e).std()))
    for name, i in (("log_err_x", 0), ("log_err_y", 1), ("log_err_z", 2)):
        assert f[name] == pytest.approx(math.log(np.abs(w[:, i]).mean()))
    assert f["log_rot_err"] == pytest.approx(math.log(np.linalg.norm(w[:, 3:6], axis=1).mean()))
    assert f["log_twist_y_std"] == pytest.approx(math.log(w[:, 7].std()))
    assert f["log_twist_linear"] == pytest.approx(math.log(np.linalg.norm(w[:, 6:9], axis=1).mean()))
    assert f["log_twist_angular"] == pytest.approx(math.log(np.linalg.norm(w[:, 9:12], axis=1).mean()))
    # 36 entries: 22 before the columns, 7 joint positions, 7 joint velocities (the last 7)
    assert f["log_joint_speed"] == pytest.approx(math.log(np.linalg.norm(w[:, 29:], axis=1).mean()))


def test_the_fit_recovers_a_linear_map_and_keeps_within_the_targets():
    rng = np.random.default_rng(1)
    f = rng.normal(size=(40, len(FEATURES)))
    true = rng.normal(scale=0.1, size=(len(FEATURES), 6))
    a = 0.05 + f @ true
    targets = {"features": list(FEATURES), "by_seed": {
        str(i): {"features": f[i].tolist(), "action": a[i].tolist(), "steps": 1} for i in range(40)
    }}  # fmt: skip
    model = distill.fit(targets, 1e-9)
    np.testing.assert_allclose([model(x) for x in f], a, atol=1e-9)
    np.testing.assert_allclose(model.low, a.min(axis=0))
    assert np.all(model(f[0] + 1e3) <= a.max(axis=0)) and np.all(model(f[0] + 1e3) >= a.min(axis=0))
    mean_only = distill.fit(targets, 1e12)
    np.testing.assert_allclose(mean_only(f[3]), a.mean(axis=0), atol=1e-6)


def test_the_agent_file_round_trips_and_a_bad_one_names_what_is_wrong(tmp_path):
    targets = {"env_id": "DualArmTable-v0", "env_kwargs": KW, "probe_steps": PROBE, "window_start": START,
               "by_seed": {"0": {"steps": 10}}}  # fmt: skip
    path = tmp_path / "distilled.json"
    path.write_text(json.dumps(distill.agent_doc(targets, _one_feature_model(0.2))))
    agent, env_id, kwargs = load_constant(path)
    assert (env_id, kwargs) == ("DualArmTable-v0", KW) and isinstance(agent, ContextualGainsAgent)
    _, loaded = _episode(agent, seed=3)
    _, direct = _episode(ContextualGainsAgent(_one_feature_model(0.2), PROBE, START), seed=3)
    np.testing.assert_array_equal(loaded, direct)
    doc = json.loads(path.read_text())
    doc["contextual"]["model"]["weights"] = [[0.0] * 5]
    path.write_text(json.dumps(doc))
    with pytest.raises(CorruptFile, match="'contextual' is not a distilled oracle.*weights"):
        load_constant(path)
    doc["contextual"] = {"model": {}}
    path.write_text(json.dumps(doc))
    with pytest.raises(CorruptFile, match="'model', 'probe_steps' and 'window_start'"):
        load_constant(path)


def test_the_search_keeps_the_zero_action_as_a_candidate_and_resumes(tmp_path):
    kw = {**KW, "episode_seconds": 1.4}
    out = tmp_path / "targets.json"
    doc = distill.search_targets("DualArmTable-v0", kw, [0], 1000, out, progress=False)
    zero_agent = ContextualGainsAgent(LinearGainModel.constant(np.zeros(6)), *distill.probe_steps_of(kw))
    env = gym.make("DualArmTable-v0", **kw)
    ep = run_episode(zero_agent, env, 0)
    from dualarm_gym.evaluation.metrics import episode_metrics

    zero = episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"]
    found = doc["by_seed"]["0"]
    assert found["force_rmse"] <= zero + 1e-12
    np.testing.assert_allclose(found["features"], distill.probe(env, 0, *distill.probe_steps_of(kw)))
    assert found["steps"] >= 1000
    only_zero = distill.search_targets("DualArmTable-v0", kw, [0], 1, progress=False)["by_seed"]["0"]
    assert only_zero["action"] == [0.0] * 6 and only_zero["force_rmse"] == zero  # no budget left to search
    again = distill.search_targets("DualArmTable-v0", kw, [0, 1], 1000, out, progress=False)
    assert again["by_seed"]["0"] == found and "1" in again["by_seed"]  # seed 0 not searched again
    with pytest.raises(DualArmError, match="other settings"):
        distill.search_targets("DualArmTable-v0", kw, [0], 2000, out, progress=False)
    with pytest.raises(DualArmError, match="training conditions"):
        distill.search_targets("DualArmTable-v0", {**kw, "split": "heldout"}, [0], 1000, progress=False)


def test_the_distilled_row_runs_on_the_heldout_episodes_with_its_card(tmp_path):
    pytest.importorskip("cma")
    from dualarm_gym.experiments import cards, heldout

    env = {**heldout.HELDOUT_ENV, "episode_seconds": 1.5}
    d = tmp_path / "rows"
    (d / "baselines").mkdir(parents=True)
    path = d / "baselines" / "distilled_table_JR_best.json"
    kw = {**env, "jacobian": "JR", "split": "train", "robot": "fri_tare"}
    doc = distill.distill(
        "DualArmTable-v0", kw, [0, 1], [500], 1000, path, ridges=(1.0,), neighbours=(1,), n_candidates=4,
        progress=False,
    )  # fmt: skip
    assert set(doc["validation_force_rmse"]) == {"zero", "ridge 1", "neighbours 1"}
    assert doc["steps_used"] > 2000 and doc["selected"] in doc["validation_force_rmse"]
    seeds = [1000, 1001]
    report = heldout.heldout(tmp_path / "out", d, seeds, ["table"], workers=1, n_resamples=200, env=env)
    case = report["cases"]["table JR"]
    assert "distilled_best" in case["summaries"] and case["sources"]["distilled_best"] == str(path.resolve())
    assert case["budgets"]["distilled_best"]["env_steps"] == doc["steps_used"]
    assert case["budgets"]["distilled_best"]["wall_seconds"] > 0
    # the evaluation ran the file's agent on the held-out episodes of the tared controller
    agent, env_id, _ = load_constant(path)
    e = gym.make(env_id, **{**kw, "split": "heldout"})
    from dualarm_gym.evaluation.metrics import episode_metrics

    for got in case["per_seed"]["distilled_best"]:
        ep = run_episode(agent, e, got["seed"])
        assert got["force_rmse"] == pytest.approx(
            episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"], rel=1e-12
        )
    (card,) = heldout.write_model_cards(report)
    assert card == path.with_suffix(".md")
    text = card.read_text()
    assert f"model `{doc['selected']}`" in text and "Held-out evaluation (2 seeds" in text
    saved = json.loads(path.with_name(f"{path.stem}.{cards.METRICS_FILE}").read_text())["per_seed"]
    assert {int(k): v["force_rmse"] for k, v in saved.items()} == {
        g["seed"]: g["force_rmse"] for g in case["per_seed"]["distilled_best"]
    }


@pytest.mark.recorded
@pytest.mark.parametrize("name", recorded.SHIPPED_DISTILLED)
def test_shipped_distilled_oracles_reproduce_their_cards(name):
    """Each shipped distilled oracle loads with ``load_constant``, was fitted on the training
    conditions only, and gives on two held-out seeds, through the evaluation's runner, the numbers
    its card's metrics file records, to the measured cross-CPU drift its card states."""
    from dualarm_gym import agents
    from dualarm_gym.experiments import cards

    path = agents.PRETRAINED_DIR / "heldout" / name
    agent, env_id, kwargs = load_constant(path)
    doc = json.loads(path.read_text())
    assert isinstance(agent, ContextualGainsAgent) and kwargs["split"] == "train"
    assert not set(doc["training_seeds"]) & set(doc["validation_seeds"])
    saved = json.loads(path.with_name(f"{path.stem}.{cards.METRICS_FILE}").read_text())
    assert len(saved["per_seed"]) >= 30 and min(map(int, saved["per_seed"])) >= 1000
    assert max(doc["training_seeds"] + doc["validation_seeds"]) < 1000  # no held-out seed in its making
    for seed, got in recorded.card_metrics(name).items():
        recorded.assert_card_metrics(got, saved["per_seed"][str(seed)], (name, seed))
    card = path.with_suffix(".md").read_text()
    assert (
        env_id in card
        and "Held-out evaluation" in card
        and cards.reproducibility_note(saved["per_seed"]) in card
    )


def _neighbour_model(neighbours: int) -> NeighbourGainModel:
    # two features; training conditions at x = 0, 1, 10, 11 (y = 0); three candidates
    f = np.array([[0.0, 0], [1, 0], [10, 0], [11, 0]])
    costs = np.array([[1.0, 0.5, 9], [1.0, 0.6, 9], [1.0, 50, 0.2], [1.0, 40, 0.3]])
    actions = np.array([[0.0] * 6, [0.5] + [0.0] * 5, [-0.5] + [0.0] * 5])
    return NeighbourGainModel(
        ("force_error_mean", "log_err_x"), np.zeros(2), np.ones(2), f, costs, actions, neighbours
    )


def test_the_neighbour_model_takes_the_cheapest_candidate_of_the_nearest_conditions():
    two = _neighbour_model(2)
    assert two.choice(np.array([0.4, 0])) == 1 and two.choice(np.array([10.6, 0])) == 2
    np.testing.assert_array_equal(two(np.array([12.0, 0])), [-0.5, 0, 0, 0, 0, 0])
    # beyond the training conditions' reach (each lies 1 from its nearest other): the zero action
    assert two.reach == pytest.approx(1.0) and two.choice(np.array([13.0, 0])) == 0
    assert two.choice(np.array([0.4, 0.5])) == 1  # 0.64 from (0, 0): within reach
    extrapolating = dataclasses.replace(two, fallback=False)
    assert extrapolating.choice(np.array([13.0, 0])) == 2
    # all four: the mean cost decides, and the cliff (50, 40) rules candidate 1 out; zero wins
    assert _neighbour_model(4).choice(np.array([0.4, 0])) == 0
    back = model_from_json(json.loads(json.dumps(two.to_json())))
    assert isinstance(back, NeighbourGainModel) and back.choice(np.array([10.6, 0])) == 2
    with pytest.raises(DualArmError, match=r"neighbours must be in \[1, 4\]"):
        _neighbour_model(5)
    with pytest.raises(DualArmError, match="'kind' must be one of"):
        model_from_json({"features": []})


def test_the_cost_matrix_is_each_candidates_episode_and_resumes(tmp_path):
    kw = {**KW, "episode_seconds": 1.4}
    p, w = distill.probe_steps_of(kw)
    targets = {
        "probe_steps": p,
        "window_start": w,
        "by_seed": {"3": {"action": [0.3] * 6}, "1": {"action": [-0.2] * 6}},
    }
    cands = distill.candidate_actions(targets, 5)
    np.testing.assert_allclose(cands[:3], [[0.0] * 6, [0.05] * 6, [0.025] * 6])
    out = tmp_path / "costs.json"
    doc = distill.cost_matrix(
        "DualArmTable-v0",
        kw,
        {**targets, "by_seed": {"1": targets["by_seed"]["1"]}},
        cands,
        out,
        progress=False,
    )
    env = gym.make("DualArmTable-v0", **kw)
    from dualarm_gym.evaluation.metrics import episode_metrics

    for a, cost in zip(cands, doc["by_seed"]["1"], strict=True):
        ep = run_episode(ContextualGainsAgent(LinearGainModel.constant(a), p, w), env, 1)
        assert cost == episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"]
    again = distill.cost_matrix("DualArmTable-v0", kw, targets, cands, out, progress=False)
    assert again["by_seed"]["1"] == doc["by_seed"]["1"] and len(again["by_seed"]["3"]) == len(cands)
    with pytest.raises(DualArmError, match="other candidates"):
        distill.cost_matrix("DualArmTable-v0", kw, targets, cands[:4], out, progress=False)


def test_the_command_line_writes_the_agent_and_names_the_model_it_kept(tmp_path, capsys):
    out = tmp_path / "d.json"
    kw = json.dumps({**KW, "episode_seconds": 1.4})
    args = [
        "DualArmTable-v0",
        "--env-kwargs",
        kw,
        "--seeds",
        "0-1",
        "--validation-seeds",
        "500",
        "--budget",
        "200",
    ]
    assert distill.main([*args, "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert f"{doc['selected']}: validation force RMSE" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        distill.main(
            [*args[:6], "0-1", "--out", str(tmp_path / "e.json")]
        )  # validation seeds = training seeds
    assert "must differ from the training seeds" in capsys.readouterr().err
