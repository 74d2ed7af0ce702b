"""The score rows' cards (``dualarm_gym.experiments.score_cards``): both splits' numbers, each
against the row's own zero action (its base analytic row, paired over seeds), from the reports
the held-out table writes."""

import json
from pathlib import Path

import numpy as np
import pytest

from dualarm_gym.agents import PRETRAINED_DIR
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import reduction
from dualarm_gym.experiments import score_cards
from dualarm_gym.experiments.heldout import HELDOUT_ENV


def _episodes(rmse, seeds):
    return [{"seed": s, "force_rmse": r, "reading_rmse": r, "out_of_contact": 0.0, "err_x": 0.01,
             "err_z": 0.02, "diverged": False} for s, r in zip(seeds, rmse, strict=True)]  # fmt: skip


def _stat(values):
    m, lo, hi = stats.mean_ci(values)
    return {"mean": m, "ci95": [lo, hi]}


def _report(split, seeds, tare, score, path):
    rows = {"tare": _episodes(tare, seeds), "residual_score": _episodes(score, seeds)}
    names = ("force_rmse", "out_of_contact", "err_x", "err_z")
    summaries = {r: {k: _stat([e[k] for e in eps]) for k in names} for r, eps in rows.items()}
    red = {"estimate": 0.1, "ci95": [0.0, 0.2]}
    case = {"summaries": summaries, "best_fixed": "tare", "per_seed": rows, "oracle_room": {},
            "against_best_fixed": {"residual_score": {"force_rmse_reduction": red}},
            "sources": {"tare": None, "residual_score": str(path)}}  # fmt: skip
    return {"env": {**HELDOUT_ENV, "split": split}, "seeds": list(seeds), "cases": {"table JR": case}}


def test_the_card_states_both_splits_against_the_zero_action(tmp_path):
    folder = tmp_path / "table_JR_score"
    folder.mkdir()
    kwargs = {**HELDOUT_ENV, "robot": "fri_tare", "jacobian": "JR", "split": "train", "reward": "score"}
    (folder / "config.json").write_text(json.dumps({"env_id": "DualArmTable-v0", "env_kwargs": kwargs,
                                                    "total_timesteps": 600000}))  # fmt: skip
    runs = [{"run": str(tmp_path / f"s{s}"), "seed": s, "zero_action": -100.0, "best": -90.0 - s,
             "best_step": 300000, "env_steps": 600000, "seconds": 100.0} for s in range(3)]  # fmt: skip
    (folder / "selection.json").write_text(
        json.dumps({"selected_seed": 0, "selected_step": 300000, "runs": runs})
    )
    rng = np.random.default_rng(0)
    tare = {"indist": rng.uniform(0.3, 0.6, 30), "heldout": rng.uniform(0.5, 2.0, 30)}
    score = {"indist": tare["indist"] * 0.8, "heldout": tare["heldout"] * 1.1}
    reports = {
        "indist": _report("indist", range(2000, 2030), tare["indist"], score["indist"], folder),
        "heldout": _report("heldout", range(1000, 1030), tare["heldout"], score["heldout"], folder),
    }
    (card,) = score_cards.write_cards(reports, n_resamples=500)
    text = card.read_text()
    assert card == folder / "README.md"
    saved = json.loads((folder / "split_metrics.json").read_text())
    for split, want in (("indist", 0.2), ("heldout", -0.1)):
        got = saved["splits"][split]["vs_zero_action"]
        assert got["estimate"] == pytest.approx(want)  # 1 - mean(score) / mean(zero action)
        lo, hi = stats.bootstrap_ci(reduction, [tare[split], score[split]], 500)[1:]
        assert got["ci95"] == pytest.approx([lo, hi])
        assert saved["splits"][split]["zero_action"] == "tare"
    assert "| in distribution (split indist) | 2000-2029 |" in text
    assert "| extrapolation (split heldout) | 1000-1029 |" in text
    assert "+20.0 %" in text and "-10.0 %" in text
    assert "seed 0 at env step 300000" in text


def test_a_report_of_another_split_is_refused(tmp_path):
    report = _report("heldout", range(2), [1.0, 1.0], [1.0, 1.0], tmp_path)
    with pytest.raises(DualArmError, match="the 'indist' report is of split 'heldout'"):
        score_cards.write_cards({"indist": report})


# (task, Jacobian, row): a row's files are <task>_<Jacobian><its folder suffix> or <task>_<Jacobian>_<row>
SHIPPED = [
    *[(task, jac, row) for task, jac in (("table", "JR"), ("cabinet", "JR_prime"))
      for row in ("residual_score_fallback", "search_fallback")],
    ("cabinet", "JR", "search_constant_fallback"),
    ("cabinet", "JR_prime", "search_cvar_fallback"),
    ("table", "JR", "residual_hold_fallback"),  # the slower residual: its decisions held 5 cycles
]  # fmt: skip


@pytest.mark.recorded
@pytest.mark.parametrize(("task", "jac", "row"), SHIPPED)
def test_shipped_score_rows_reproduce_their_cards_on_both_splits(task, jac, row):
    """A shipped row, loaded as the tables load it (``heldout.contenders``: the episodes' env
    kwargs, the reward's left out) and run by the evaluation's runner on the first seed of each
    split, gives the per-seed numbers its card's metrics file records (measured 2026-12-21, AMD
    EPYC), to the cross-CPU tolerance of the other cards (``recorded.assert_card_metrics``)."""
    from recorded import assert_card_metrics

    from dualarm_gym.agents import PRETRAINED_DIR
    from dualarm_gym.evaluation.metrics import episode_metrics
    from dualarm_gym.evaluation.runner import run_contender
    from dualarm_gym.experiments import heldout
    from dualarm_gym.experiments.heldout_rows import FOLDER_SUFFIX

    name = f"{task}_{jac}{FOLDER_SUFFIX[row]}" if row in FOLDER_SUFFIX else f"{task}_{jac}_{row}"
    folder = PRETRAINED_DIR / "heldout"
    metrics_file = (
        folder / name / "split_metrics.json" if "score" in name else folder / f"{name}.metrics.json"
    )
    saved = json.loads(metrics_file.read_text())["per_seed"]
    for split, seed in (("indist", heldout.INDIST_SEEDS[0]), ("heldout", heldout.SEEDS[0])):
        rows, _ = heldout.contenders(folder, [task], {**HELDOUT_ENV, "split": split})
        (c,) = [r for r in rows if r.kind == row and r.jacobian == jac]
        ep = run_contender(c, seed)
        m = episode_metrics(ep.log, ep.diverged, ep.episode_return)
        got = {k: float(m[k]) for k in ("force_rmse", "err_x", "err_z", "out_of_contact")}
        assert_card_metrics(got, saved[split][str(seed)], (name, split, seed))


def _made_by(card: str) -> list[str]:
    """The ``policy_search`` command line of a search row's card, as argv after the module."""
    import re
    import shlex

    (command,) = re.findall(r"- made by: `python -m dualarm_gym\.experiments\.policy_search ([^`]*)`", card)
    return shlex.split(command)


@pytest.mark.parametrize(
    "name",
    sorted(
        p.stem
        for p in (PRETRAINED_DIR / "heldout").glob("*_search*.json")
        if not p.stem.endswith("_fallback") and not p.name.endswith(".metrics.json")
    ),
)
def test_a_search_cards_command_repeats_its_search(name, monkeypatch):
    """The command a shipped search row's card gives, run through ``policy_search``'s own command
    line, asks for the search its file records: budget, population, episodes per generation, step
    size, validation episodes, seed, CVaR, hold and whether it starts from a constant."""
    from dualarm_gym.experiments import policy_search

    folder = PRETRAINED_DIR / "heldout"
    rec = json.loads((folder / f"{name}.json").read_text())["search"]
    asked = {}

    def fake_search(env_id, env_kwargs, out, budget, popsize, episodes, sigma, validation, **kw):
        asked.update(budget=budget, popsize=popsize, episodes=episodes, sigma=sigma, validation=validation)
        asked.update(seed=kw["seed"], cvar=kw["cvar_alpha"], hold=kw["hold"], start=kw["start"] is not None)
        return {"selected": "-", "env_steps": 0, "seconds": 0}

    want = {
        "budget": rec["budget_steps"],
        "popsize": rec["popsize"],
        "episodes": rec["episodes_per_generation"],
        "sigma": rec["sigma0"],
        "validation": rec["validation"]["episodes"],
        "seed": rec["seed"],
        "cvar": rec.get("cvar", 1.0),
        "hold": rec.get("hold", 1),
        "start": rec.get("start") is not None,
    }
    # the shipped card, and the card the generator writes from the shipped record now
    task, jac = name.split("_search")[0].split("_", 1)
    splits = json.loads((folder / f"{name}.metrics.json").read_text())["splits"]
    seeds = {"indist": list(range(2000, 2030)), "heldout": list(range(1000, 1030))}
    written = score_cards.card_text("search", f"{task} {jac}", folder / f"{name}.json", splits, seeds)
    monkeypatch.setattr(policy_search, "search", fake_search)
    for card in ((folder / f"{name}.md").read_text(), written):
        asked.clear()
        assert policy_search.main(_made_by(card)) == 0
        assert asked == want


@pytest.mark.parametrize("paired", [False, True])
def test_a_search_cards_selection_command_repeats_its_selection(paired, monkeypatch):
    """The ``select`` command a search card gives asks for the selection its record made: the
    seeds' files, and the paired validation (episodes, share) where the record has one; its table
    has a row per seed, the shipped one marked."""
    import shlex

    from dualarm_gym.experiments import select

    runs = [
        {"seed": s, "file": f"runs/x_s{s}.json", "env_steps": 10, "seconds": 1.0, "zero_action": -9.0,
         "best": -5.0 - s, "selected": "generation 3", "paired": {"mean": 1.0, "worst": -s, "cvar": 0.5 - s}}
        for s in (0, 1, 2)
    ]  # fmt: skip
    sel = {"runs": runs, "selected_seed": 0, "validation": {"episodes": 32, "seed": 20000}}
    if paired:
        sel["paired_validation"] = {"seed": 20032, "episodes": 256, "alpha": 0.1, "zero_action_mean": -9.0}
    lines = score_cards.search_selection_lines(sel, "x.json")
    command = lines[0].split("then `", 1)[1].split("`", 1)[0]
    asked = {}

    def fake_select(files, out, paired_episodes=0, alpha=0.1):
        asked.update(files=[Path(f).name for f in files], out=out, episodes=paired_episodes, alpha=alpha)
        return {**sel, "runs": runs}

    monkeypatch.setattr(select, "select_search", fake_select)
    assert select.main(shlex.split(command)[3:]) == 0
    assert asked == {"files": ["x_s0.json", "x_s1.json", "x_s2.json"], "out": "x.json",
                     "episodes": 256 if paired else 0, "alpha": 0.1}  # fmt: skip
    table = [line for line in lines if line.startswith("| ") and line[2].isdigit()]
    assert len(table) == 3 and table[0].endswith("shipped |") and not table[1].endswith("shipped |")
    assert ("worst 10%" in lines[2]) == paired
