"""The held-out comparison (``python -m dualarm_gym.experiments.heldout``) on a small, real set of rows."""

import json

import numpy as np
import pytest
import recorded
import yaml

pytest.importorskip("stable_baselines3")
pytest.importorskip("cma")

from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.agents.constant import load_constant  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.report import ci_text  # noqa: E402
from dualarm_gym.experiments import baselines, cards, heldout  # noqa: E402

ENV = {**heldout.HELDOUT_ENV, "episode_seconds": 1.5}
SEEDS = [1000, 1001]


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    """A constant residual searched on the training conditions, the oracle on the held-out seeds
    and a (tiny) VICES-style PPO policy, for the table with J_R."""
    d = tmp_path_factory.mktemp("heldout")
    (d / "baselines").mkdir()
    train_kwargs = {**ENV, "jacobian": "JR", "split": "train"}
    const = baselines.search("DualArmTable-v0", train_kwargs, [0], 1000, "force_rmse", progress=False)
    (d / "baselines" / "constant_table_JR.json").write_text(json.dumps(const))
    # the same action as a J'_R row (a J'_R case of two fixed rows, to tell the cases apart)
    prime = {**const, "env_kwargs": {**const["env_kwargs"], "jacobian": "JR_prime"}}
    (d / "baselines" / "constant_table_JR_prime.json").write_text(json.dumps(prime))
    oracle = baselines.oracle(
        "DualArmTable-v0", {**ENV, "jacobian": "JR"}, SEEDS, 1500, [const["constant_action"]], progress=False
    )
    (d / "baselines" / "oracle_table_JR.json").write_text(json.dumps(oracle))
    table = yaml.safe_load(open(training.DEFAULT_HYPERPARAMS.parent / "heldout.yml"))
    entry = table["DualArmTable-v0"]
    entry["env_kwargs"] = {**entry["env_kwargs"], "episode_seconds": 1.5}
    entry.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256)
    path = d / "tiny.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    config = training.make_config(
        "DualArmTable-v0", hyperparams=path, timesteps=128, env_kwargs={"action_mode": "impedance"}
    )
    training.train(config, d / "table_JR_impedance", progress=False)
    return d, const, oracle


def test_every_row_runs_the_same_heldout_episodes(rows, tmp_path):
    d, const, oracle = rows
    report = heldout.heldout(tmp_path / "out", d, SEEDS, ["table"], workers=1, n_resamples=200, env=ENV)
    case = report["cases"]["table JR"]
    analytic = {"paper", "tuned", "tare", "adaptive", "indirect"}
    assert set(case["summaries"]) == analytic | {"constant", "oracle", "impedance"}
    assert any("residual PPO" in m for m in report["missing"])
    assert any(m.startswith("table JR_prime") for m in report["missing"])
    # each case holds its own Jacobian's episodes: J'_R differs, and its gap share is computed
    prime = report["cases"]["table JR_prime"]
    assert set(prime["summaries"]) == analytic | {"constant"} and "constant" in prime["gap_closed"]
    jr_tuned = [e["force_rmse"] for e in case["per_seed"]["tuned"]]
    assert jr_tuned != [e["force_rmse"] for e in prime["per_seed"]["tuned"]]
    assert all(p is None or "JR_prime" not in p for p in case["sources"].values())
    per_seed = {r: {e["seed"]: e["force_rmse"] for e in eps} for r, eps in case["per_seed"].items()}
    for s in SEEDS:
        # the oracle's episode, run again by the evaluation, is the one it was searched on
        assert per_seed["oracle"][s] == pytest.approx(oracle["force_rmse_by_seed"][str(s)], rel=1e-12)
        # and no fixed gain beats it on its own condition
        assert per_seed["oracle"][s] <= min(per_seed["tuned"][s], per_seed["constant"][s]) + 1e-12
    fixed = {r: np.mean(list(per_seed[r].values())) for r in (*analytic, "constant")}
    best = min(fixed, key=fixed.get)
    assert case["best_fixed"] == best
    # each row's share of the oracle's room over the best fixed row, by hand
    mean = {r: np.mean(list(v.values())) for r, v in per_seed.items()}
    room = case["oracle_room"]["impedance"]["estimate"]
    assert room == pytest.approx((mean[best] - mean["impedance"]) / (mean[best] - mean["oracle"]), rel=1e-9)
    assert case["oracle_room"]["oracle"]["estimate"] == pytest.approx(1.0)
    got = case["against_best_fixed"]["impedance"]["force_rmse_reduction"]["estimate"]
    assert got == pytest.approx(1 - np.mean(list(per_seed["impedance"].values())) / fixed[best], rel=1e-12)
    assert (
        case["budgets"]["impedance"]["env_steps"] >= 128 and case["budgets"]["constant"]["env_steps"] >= 1000
    )
    table = (tmp_path / "out" / "table.md").read_text()
    assert "VICES-style PPO (impedance)" in table and "per-condition oracle" in table
    # the model card of the learned row: its numbers from this very report
    (card,) = heldout.write_model_cards(report)
    text = card.read_text()
    assert card.parent.name == "table_JR_impedance" and text.startswith(
        "---\nlibrary_name: stable-baselines3"
    )
    assert ci_text(case["summaries"]["impedance"]["force_rmse"]) in text
    saved = json.loads((card.parent / cards.METRICS_FILE).read_text())["per_seed"]
    assert {int(k): v["force_rmse"] for k, v in saved.items()} == per_seed["impedance"]


def test_a_subset_of_rows_is_the_same_rows_of_the_whole_table(rows, tmp_path):
    """``--rows``/``--jacobians``: only those rows run, each on the episodes of the whole table, and
    the best fixed row and the oracle's room are of the rows given."""
    d, const, oracle = rows
    whole = heldout.heldout(tmp_path / "all", d, SEEDS, ["table"], workers=1, n_resamples=200, env=ENV)
    part = heldout.heldout(tmp_path / "part", d, SEEDS, ["table"], workers=1, n_resamples=200, env=ENV,
                           rows=["tuned", "constant", "oracle"], jacobians=["JR"])  # fmt: skip
    assert list(part["cases"]) == ["table JR"]
    case, full = part["cases"]["table JR"], whole["cases"]["table JR"]
    assert set(case["per_seed"]) == {"tuned", "constant", "oracle"}
    for r in case["per_seed"]:
        assert case["per_seed"][r] == full["per_seed"][r]
    means = {r: np.mean([e["force_rmse"] for e in case["per_seed"][r]]) for r in ("tuned", "constant")}
    assert case["best_fixed"] == min(means, key=means.get)
    for bad, match in ((["constant", "nope"], r"unknown \['nope'\]"), (["oracle"], "no fixed row")):
        with pytest.raises(DualArmError, match=match):
            heldout.heldout(tmp_path / "x", d, SEEDS, ["table"], workers=1, env=ENV, rows=bad)
    with pytest.raises(DualArmError, match=r"unknown \['J'\]"):
        heldout.heldout(tmp_path / "x", d, SEEDS, ["table"], workers=1, env=ENV, jacobians=["J"])


def test_a_row_made_for_other_episodes_is_refused(rows, tmp_path):
    d, const, _ = rows
    other = tmp_path / "other"
    (other / "baselines").mkdir(parents=True)
    wrong = {**const, "env_kwargs": {**const["env_kwargs"], "robot": "ideal"}}
    (other / "baselines" / "constant_table_JR.json").write_text(json.dumps(wrong))
    with pytest.raises(DualArmError, match="would not be comparable"):
        heldout.heldout(tmp_path / "out2", other, SEEDS, ["table"], workers=1, env=ENV)


def test_the_oracle_refuses_a_seed_it_was_not_searched_on(rows):
    agent, _, _ = load_constant(rows[0] / "baselines" / "oracle_table_JR.json")
    assert np.array_equal(agent.for_seed(1000).action, np.float32(rows[2]["actions_by_seed"]["1000"]))
    with pytest.raises(DualArmError, match="not on seed 5"):
        agent.for_seed(5)


@pytest.mark.recorded
@pytest.mark.parametrize("name", recorded.SHIPPED_HELDOUT)
def test_shipped_policies_reproduce_their_model_cards(name):
    """Each shipped policy with a card loads with ``agents.load`` and gives, on two held-out seeds
    through the evaluation's own runner, the numbers its card's metrics file records (the cards as
    written on 2026-12-17, AMD EPYC), to the cross-CPU drift measured by
    scripts/cross_cpu_drift.py, which the card states (``recorded.assert_card_metrics``: to 0.5 %
    where the episode keeps contact; a bouncing seed is held to still bouncing)."""
    from dualarm_gym import agents

    folder = agents.PRETRAINED_DIR / "heldout" / name
    agent = agents.load(folder)
    assert agent.env_kwargs["robot"] in ("fri", "fri_tare") and agent.env_kwargs["split"] == "train"
    card = (folder / cards.CARD_FILE).read_text()
    saved = json.loads((folder / cards.METRICS_FILE).read_text())
    assert len(saved["per_seed"]) >= 30  # the card's table is over at least 30 held-out seeds
    for seed, got in recorded.card_metrics(name).items():
        recorded.assert_card_metrics(got, saved["per_seed"][str(seed)], (name, seed))
    assert f"{agent.env_id}" in card and "Held-out evaluation" in card
    assert cards.reproducibility_note(saved["per_seed"]) in card  # how closely it reproduces


def test_dualarm_eval_heldout_refuses_agents_and_ablation(capsys):
    from dualarm_gym.cli import evaluate

    for extra in (["--agent", "agents/pretrained/table_JR"], ["--ablation"]):
        with pytest.raises(SystemExit) as exc:
            evaluate.main(["--heldout", *extra])
        assert exc.value.code == 2
        assert "--heldout scores its own rows" in capsys.readouterr().err


def test_the_no_ft_offset_diagnostic_holds_the_offset_at_zero_and_keeps_every_other_condition(rows, tmp_path):
    """``--diagnostic no_ft_offset``: every row (the policy and the constant as they are) runs the
    held-out episodes with no F/T bias and no tool-mass error, every other condition drawn as in
    the held-out table; the oracle is the one searched on those episodes, and the F/T reading's
    offset on the contact force falls."""
    import gymnasium as gym

    d, const, _ = rows
    diag, _ = heldout.contenders(d, ["table"], {**ENV, "split": "heldout"}, "no_ft_offset")
    plain, _ = heldout.contenders(d, ["table"], {**ENV, "split": "heldout"})
    assert [c.kind for c in diag] == [c.kind for c in plain if c.kind != "oracle"]  # no oracle of its own yet
    for c in diag[:: len(diag) - 1]:  # the first (paper) and the last (the VICES-style policy)
        reference = next(p for p in plain if p.name == c.name)
        got = gym.make(c.env_id, **c.env_kwargs).reset(seed=SEEDS[0])[1]["conditions"]
        want = gym.make(reference.env_id, **reference.env_kwargs).reset(seed=SEEDS[0])[1]["conditions"]
        assert np.abs(got.pop("ft_bias")).max() < 1e-9 and abs(got.pop("tool_mass")) < 1e-9
        assert np.abs(want.pop("ft_bias")).max() > 1.0 and abs(want.pop("tool_mass")) > 0.2
        assert got.keys() == want.keys()
        for k in got:
            assert np.array_equal(got[k], want[k]), k
    # its oracle: searched on the diagnostic's episodes (the held-out table's one does not count)
    wrong = d / "baselines" / "oracle_table_JR_no_ft_offset.json"
    wrong.write_text((d / "baselines" / "oracle_table_JR.json").read_text())
    rows_found, missing = heldout.contenders(d, ["table"], {**ENV, "split": "heldout"}, "no_ft_offset")
    assert "oracle" not in {c.kind for c in rows_found}
    assert any("not searched on the conditions of diagnostic no_ft_offset" in m for m in missing)
    kwargs = {**ENV, "jacobian": "JR", "conditions": heldout.diagnostic_conditions("no_ft_offset")}
    oracle = baselines.oracle(
        "DualArmTable-v0", kwargs, SEEDS, 1500, [const["constant_action"]], progress=False
    )
    (d / "baselines" / "oracle_table_JR_no_ft_offset.json").write_text(json.dumps(oracle))
    report = heldout.heldout(
        tmp_path / "diag", d, SEEDS, ["table"], workers=1, n_resamples=200, env=ENV, diagnostic="no_ft_offset"
    )
    main = heldout.heldout(tmp_path / "out", d, SEEDS, ["table"], workers=1, n_resamples=200, env=ENV)
    case = report["cases"]["table JR"]
    analytic = {"paper", "tuned", "tare", "adaptive", "indirect"}
    assert set(case["summaries"]) == analytic | {"constant", "oracle", "impedance"}
    for s, e in zip(SEEDS, case["per_seed"]["oracle"], strict=True):
        assert e["force_rmse"] == pytest.approx(oracle["force_rmse_by_seed"][str(s)], rel=1e-12)
    offset = case["summaries"]["tuned"]["sensor_offset"]["mean"]
    assert offset < 0.5 * main["cases"]["table JR"]["summaries"]["tuned"]["sensor_offset"]["mean"]
    assert (
        "Diagnostic no_ft_offset: ft_bias, tool_mass held at zero"
        in (tmp_path / "diag" / "table.md").read_text()
    )
    assert (
        case["made_on_diagnostic"] == []
        and "as made for the held-out table" in (tmp_path / "diag" / "table.md").read_text()
    )
    with pytest.raises(DualArmError, match="not a diagnostic's"):
        heldout.write_model_cards(report)
    # a constant made on the diagnostic's own training conditions is a row of it, and says so
    made = tmp_path / "made"
    (made / "baselines").mkdir(parents=True)
    conditions = heldout.diagnostic_conditions("no_ft_offset")
    own = {**const, "env_kwargs": {**const["env_kwargs"], "conditions": conditions}}
    (made / "baselines" / "constant_table_JR.json").write_text(json.dumps(own))
    found, _ = heldout.contenders(made, ["table"], {**ENV, "split": "heldout"}, "no_ft_offset")
    (row,) = [c for c in found if c.kind == "constant"]
    assert row.label.endswith(heldout.MADE_ON_DIAGNOSTIC) and row.env_kwargs["conditions"] == conditions
    with pytest.raises(DualArmError, match="would not be comparable"):  # but not for the plain table
        heldout.contenders(made, ["table"], {**ENV, "split": "heldout"})
    with pytest.raises(DualArmError, match="unknown diagnostic 'nope'; valid choices"):
        heldout.diagnostic_conditions("nope")


def test_the_diagnostics_own_rows_load_and_were_made_on_its_training_conditions():
    """The twelve policies and four constants of agents/pretrained/heldout/no_ft_offset were made on
    the diagnostic's conditions (split train), so ``--diagnostic no_ft_offset --dir`` takes them all."""
    from dualarm_gym import agents

    folder = agents.PRETRAINED_DIR / "heldout" / "no_ft_offset"
    found, missing = heldout.contenders(folder, diagnostic="no_ft_offset")
    # the diagnostic was made before the rows on the best analytic row: those are all it lacks
    later = [r for r in heldout.ROWS if "best analytic row" in heldout.ROWS[r][0]]
    assert len(missing) == 2 * 2 * len(later) and all("best analytic row" in m for m in missing)
    assert len(found) == 2 * 2 * (len(heldout.ROWS) - len(later))
    made = [c for c in found if c.kind not in (*heldout.ANALYTIC, "oracle")]
    assert len(made) == 16 and all(c.label.endswith(heldout.MADE_ON_DIAGNOSTIC) for c in made)
    for c in made:
        if c.kind != "constant":
            agent = agents.load(c.agent_path)
            assert agent.env_kwargs["split"] == "train" and agent.env_kwargs["robot"] == "fri"


def test_a_diverged_episode_is_left_out_of_the_paired_comparisons_as_of_the_means():
    """A learned row with one diverged episode (no force RMSE): its reduction against the best
    fixed row is over the seeds where both finished, not NaN, and it does not meet the target."""

    def row(values, diverged=()):
        return [
            {"seed": i, "force_rmse": v, "reading_rmse": v, "sensor_offset": 0.0, "out_of_contact": 0.0,
             "err_x": 0.001, "err_z": 0.002, "diverged": i in diverged}
            for i, v in enumerate(values)
        ]  # fmt: skip

    tuned, learned = [1.0, 2.0, 3.0, 4.0], [0.5, float("nan"), 1.0, 1.0]
    case = heldout.compare({"tuned": row(tuned), "search": row(learned, diverged={1})}, None, 200)
    got = case["against_best_fixed"]["search"]
    assert got["force_rmse_reduction"]["estimate"] == pytest.approx(1 - 2.5 / 8.0)
    assert np.isfinite(got["force_rmse_reduction"]["ci95"]).all() and got["target_met"] is False
