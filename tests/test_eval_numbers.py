"""The numbers of the evaluation tables, held to truths computed here, not by the evaluation.

Every table a user reads goes through a few functions: the paired bootstrap
(:func:`dualarm_gym.evaluation.stats.bootstrap_ci`), the J_R - J'_R rows of ``dualarm-eval``
(:func:`dualarm_gym.experiments.comparison.summarize`), the agent table
(:func:`~dualarm_gym.experiments.agents.evaluate_agents`, :func:`~dualarm_gym.evaluation.report.format_table`)
and the held-out table (:func:`dualarm_gym.experiments.heldout.heldout`,
:func:`~dualarm_gym.experiments.heldout.compare`, :func:`~dualarm_gym.experiments.heldout.format_report`).
Here they run on synthetic episodes whose metrics are known in closed form (a force RMSE is a constant force
error, a contact loss a share of samples out of contact): only the physics is replaced (the
``episodes`` fixture); the results store writes and reads them and the tables are made from them
as from real ones. The truths are algebraic: values paired exactly
(``b = 0.6 a``, ``P - R = 2``) give the same statistic on every resample, so a paired interval
has no width and any unpairing widens it; an interval over two seeds is the range of the
per-seed values; a t-interval is written out with the table's critical value.

Also here: the ``--agent`` default seeds against every seed training uses (measured on a tiny
run, then applied to the shipped configs' budgets), and the held-out episodes' conditions
(drawn from the held-out parts only, the same for every row of a seed).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.cli import evaluate as cli
from dualarm_gym.conditions import CONDITION_PRESETS, CONDITIONS
from dualarm_gym.evaluation import metrics, runner, stats
from dualarm_gym.evaluation.report import format_table
from dualarm_gym.experiments import agents as agent_comparison
from dualarm_gym.experiments import comparison, heldout

# per-seed offsets common to every row of a seed: the seed's condition, which pairing cancels
SPREAD = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
AGENT_SEEDS = list(range(1000, 1000 + len(SPREAD)))
T975_4 = 2.776  # t_{0.975, 4}: the 95 % t-interval over 5 seeds


# -- synthetic episodes in the results store ----------------------------------------------------


def _log(force_error: float, err_x: float = 0.0, err_z: float = 0.0, out_of_contact: float = 0.0, n=100):
    """A log of ``n`` samples, all after the force ramp (the settle rule keeps every one), whose
    metrics are known: force RMSE ``|force_error|`` [N], mean ``|e_x|``, ``|e_z|`` [m], and the
    share ``out_of_contact`` (rounded to 1/n) of samples out of contact."""
    t = 1.5 + 0.008 * np.arange(n)
    desired = np.full(n, -20.0)
    contact = desired + force_error
    in_contact = (np.arange(n) >= round(out_of_contact * n)).astype(float)
    e_x, e_y, e_z = np.full(n, err_x), np.zeros(n), np.full(n, err_z)
    return np.column_stack([t, contact, desired, contact, in_contact, e_x, e_y, e_z])


@pytest.fixture
def episodes(monkeypatch):
    """Synthetic episodes in place of the physics: ``episodes(fn)`` makes every episode the
    evaluation runs the :func:`_log` of ``fn(contender, seed)`` (its keyword arguments). Only the
    runner (:func:`dualarm_gym.evaluation.runner.run_contender`) is replaced: the results store
    writes, fingerprints and reads them back, and the tables are made from them, as from real
    episodes (in this process: ``workers=1``)."""

    def use(fn):
        def run(c, seed, video=None):
            log = _log(**fn(c, int(seed)))
            return runner.Episode(log=log, episode_return=-1.0, steps=len(log), diverged=False, friction=0.3)

        monkeypatch.setattr(runner, "run_contender", run)
        # no agent acts in them, so none is loaded up front (the held-out rows' files are fakes)
        monkeypatch.setattr(runner, "check_contenders", lambda contenders, seeds: None)

    return use


def _width(ci) -> float:
    return ci[1] - ci[0]


# -- the paired bootstrap ---------------------------------------------------------------------


def _reduction(base, new):
    return 1.0 - np.mean(new) / np.mean(base)


def test_a_paired_bootstrap_of_exactly_proportional_pairs_has_no_width():
    """``new = 0.6 base`` seed by seed: on every resample of seeds the reduction is 40 %, however
    much the seeds differ, so the paired interval is [40 %, 40 %]; unpaired (one side shuffled),
    the seeds' spread enters and the interval is wide."""
    base = np.array([1.0, 9.0, 3.0, 20.0, 5.0, 14.0, 2.0, 7.0])
    new = 0.6 * base
    est, lo, hi = stats.bootstrap_ci(_reduction, [base, new], n_resamples=2000)
    assert (est, lo, hi) == pytest.approx((0.4, 0.4, 0.4), abs=1e-12)
    shuffled = new[np.random.default_rng(0).permutation(len(new))]
    _, lo_s, hi_s = stats.bootstrap_ci(_reduction, [base, shuffled], n_resamples=2000)
    assert hi_s - lo_s > 0.3


def test_a_bootstrap_over_two_seeds_is_the_range_of_the_per_seed_values():
    """With two seeds a resample is (1, 1), (1, 2), (2, 1) or (2, 2): the mean difference takes
    d₁, (d₁ + d₂)/2 or d₂, the ends a quarter of the time each, so the 2.5 / 97.5 % percentiles
    are d₁ and d₂ exactly. Unpaired, a₁ - b₂ and a₂ - b₁ would be possible: far outside."""
    a, b = np.array([10.0, 20.0]), np.array([9.0, 18.0])  # d = [1, 2]
    est, lo, hi = stats.bootstrap_ci(lambda x, y: np.mean(x) - np.mean(y), [a, b], n_resamples=4000)
    assert (est, lo, hi) == pytest.approx((1.5, 1.0, 2.0), abs=1e-12)


def test_the_paired_interval_is_the_percentile_bootstrap_over_seed_indices_and_narrower_than_unpaired():
    """Strongly correlated pairs (a seed's condition moves both rows by the same amount): the
    paired interval of the mean difference is the percentile bootstrap written out here over the
    documented resampling indices; about the t-interval of the differences; and far narrower than
    the unpaired bootstrap (each side resampled on its own) and than a shuffled pairing."""
    rng = np.random.default_rng(42)
    n, resamples, seed = 20, 4000, 7
    a = 10.0 + 3.0 * rng.standard_normal(n)
    b = a - 1.0 + 0.1 * rng.standard_normal(n)
    diff = lambda x, y: np.mean(x) - np.mean(y)  # noqa: E731
    paired = stats.bootstrap_ci(diff, [a, b], n_resamples=resamples, seed=seed)
    idx = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    by_hand = np.percentile(a[idx].mean(axis=1) - b[idx].mean(axis=1), [2.5, 97.5])
    assert paired[0] == pytest.approx(np.mean(a - b), abs=1e-12)
    assert paired[1:] == pytest.approx(tuple(by_hand), abs=1e-12)
    _, t_lo, t_hi = stats.mean_ci(a - b)
    assert _width(paired[1:]) == pytest.approx(t_hi - t_lo, rel=0.25)
    other = np.random.default_rng(seed + 1).integers(0, n, size=(resamples, n))
    unpaired = np.percentile(a[idx].mean(axis=1) - b[other].mean(axis=1), [2.5, 97.5])
    assert _width(unpaired) > 10 * _width(paired[1:])
    shuffled = stats.bootstrap_ci(diff, [a, b[rng.permutation(n)]], n_resamples=resamples, seed=seed)
    assert _width(shuffled[1:]) > 10 * _width(paired[1:])


# -- gap closed ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("res_prime", "closed"),
    [(8.0, 0.5), (6.0, 1.0), (10.0, 0.0), (11.0, -0.25), (4.0, 1.5)],
    ids=["half", "all", "none", "worse", "beyond J_R"],
)
def test_gap_closed_is_the_share_of_the_jr_prime_to_jr_gap(res_prime, closed):
    """J'_R at 10 N, J_R at 6 N: a J'_R row at 8 N closes half of the 4 N gap; one worse than J'_R
    closes a negative share; one below J_R more than all of it."""
    assert metrics.gap_closed([10.0], [6.0], [res_prime]) == pytest.approx(closed, abs=1e-12)


# -- the J_R / J'_R comparison of dualarm-eval ---------------------------------------------------


def test_the_jr_minus_jr_prime_rows_have_its_sign_its_label_and_pair_by_seed(tmp_path, capsys, episodes):
    """Synthetic episodes where J_R is known better: force RMSE 1 N + c_s against 3 N + c_s and
    |e_x| 2 mm against 5 mm, c_s the seed's own offset (0-8 N). The J_R - J'_R row reads -2.00 N
    [-2.00, -2.00] and -3.0 mm in the Markdown table, the CSV and the JSON: the sign of J_R minus
    J'_R and, paired by seed, no width (unpaired, the offsets would spread it over ±8 N). The
    case rows are the means over exactly the requested seeds: the folder holds the episodes of
    three more seeds (from an earlier evaluation), far off, which are not read."""
    seeds = (0, 2, 3, 5)
    offsets = {0: 0.0, 1: 50.0, 2: 5.0, 3: 1.0, 4: 50.0, 5: 8.0, 6: 50.0}  # 1, 4 and 6 not asked for
    base = {"JR": (1.0, 0.002), "JR_prime": (3.0, 0.005)}

    def episode(c, seed):
        rmse, err_x = base[c.jacobian]
        return {"force_error": rmse + offsets[seed], "err_x": err_x, "err_z": 0.01}

    episodes(episode)
    sweep = dict(tasks=("table",), rates=(125,), gains=("paper",), duration=2.0, workers=1, progress=False)
    comparison.evaluate(tmp_path, seeds=tuple(offsets), **sweep)
    capsys.readouterr()
    summary = comparison.evaluate(tmp_path, seeds=seeds, **sweep)
    cases = [comparison.Case("table", j, 125, "paper") for j in ("JR", "JR_prime")]
    mean_off = np.mean([offsets[s] for s in seeds])  # 3.5 N
    (row,) = summary["comparison"]
    assert row["d_force_rmse"] == pytest.approx(-2.0, abs=1e-9)
    assert (row["d_force_rmse_ci_lo"], row["d_force_rmse_ci_hi"]) == pytest.approx((-2.0, -2.0), abs=1e-9)
    assert row["d_err_x"] == pytest.approx(-0.003, abs=1e-12) and row["d_err_z"] == pytest.approx(0.0)
    jr, prime = (summary["cases"][case.name] for case in cases)
    assert jr["seeds"] == len(seeds) and jr["force_rmse"] == pytest.approx(1.0 + mean_off, abs=1e-9)
    half = 3.182 * np.std([offsets[s] for s in seeds], ddof=1) / 2  # t_{0.975, 3} s / sqrt(4)
    assert (jr["force_rmse_ci_lo"], jr["force_rmse_ci_hi"]) == pytest.approx(
        (1.0 + mean_off - half, 1.0 + mean_off + half), abs=1e-9
    )
    assert prime["force_rmse"] == pytest.approx(3.0 + mean_off, abs=1e-9)
    # what the user reads: the Markdown table (printed and summary.md), comparison.csv, summary.json
    text = (tmp_path / "summary.md").read_text()
    assert text in capsys.readouterr().out
    assert "| Δ force RMSE, J_R − J'_R (N) [95 % CI] |" in text
    assert (
        "| table | paper | 125 Hz | -2.00 [-2.00, -2.00] | +0.0 | -3.0 [-3.0, -3.0] | +0.0 [+0.0, +0.0] |"
        in text
    )
    rows = {
        ln.split(" | ")[3]: ln for ln in text.splitlines() if ln.startswith("| table | paper | 125 Hz | J")
    }
    assert rows.keys() == {"J_R", "J'_R"}
    assert "| 4.50 ± " in rows["J_R"] and "| 6.50 ± " in rows["J'_R"]  # the means of 1 N and 3 N + c_s
    with open(tmp_path / "comparison.csv") as f:
        (csv_row,) = list(csv.DictReader(f))
    assert float(csv_row["d_force_rmse"]) == pytest.approx(-2.0, abs=1e-9)
    assert float(csv_row["d_err_x"]) == pytest.approx(-0.003, abs=1e-12)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["comparison"][0]["d_force_rmse"] == pytest.approx(-2.0, abs=1e-9)
    by_case = {c["case"]: c for c in saved["cases"]}
    assert by_case[cases[0].name]["jacobian"] == "JR" and by_case[cases[1].name]["jacobian"] == "JR_prime"
    assert [e["force_rmse"] for e in by_case[cases[0].name]["per_seed"]] == pytest.approx(
        [1.0 + offsets[s] for s in seeds], abs=1e-9
    )


# -- the agent table (dualarm-eval --agent) -----------------------------------------------------

AGENT_ENV = {"jacobian": "JR", "gains": "tuned", "control_hz": 125, "episode_seconds": 2.0}


def _constant_agent(folder: Path, name: str, jacobian: str) -> Path:
    """A saved constant residual (:func:`dualarm_gym.agents.constant.load_constant`'s file): an agent
    of the agent table that needs no torch."""
    path = folder / f"{name}.json"
    doc = {
        "constant_action": [0.0] * 6,
        "env_id": "DualArmTable-v0",
        "env_kwargs": {**AGENT_ENV, "jacobian": jacobian},
    }
    path.write_text(json.dumps(doc))
    return path


def test_the_agent_table_reads_the_reduction_the_gap_closed_and_the_verdict(tmp_path, episodes):
    """Two agents (J_R and J'_R) beside the analytic rows, on synthetic episodes with the seed's
    offset c_s in every row: analytic J_R 6 N + c_s, analytic J'_R 10 N + c_s, the J_R agent
    0.6 (6 N + c_s) (40 % lower on every seed), the J'_R agent 8 N + c_s. Known: the J_R agent's
    reduction is 40 % [40, 40] and it meets the 30 % target; the J'_R agent's is 20 % and it
    does not, and it closes 50 % [50, 50] of the 4 N gap. The rows' means and t-intervals are
    the ones written out here."""
    agents = [_constant_agent(tmp_path, "jr", "JR"), _constant_agent(tmp_path, "prime", "JR_prime")]
    (group,) = agent_comparison.agent_contenders(agents)
    assert [c.label for c in group] == [
        "analytic JR", "analytic JR_prime", "residual JR (jr.json)", "residual JR_prime (prime.json)"
    ]  # fmt: skip
    rmse = {
        "analytic JR": lambda c: 6.0 + c,
        "analytic JR_prime": lambda c: 10.0 + c,
        "residual JR (jr.json)": lambda c: 0.6 * (6.0 + c),
        "residual JR_prime (prime.json)": lambda c: 8.0 + c,
    }
    offset = dict(zip(AGENT_SEEDS, SPREAD, strict=True))
    episodes(
        lambda c, seed: {
            "force_error": rmse[c.label](offset[seed]), "err_x": 0.002, "err_z": 0.004, "out_of_contact": 0.05
        }
    )  # fmt: skip
    out = tmp_path / "eval"
    report = agent_comparison.evaluate_agents(
        out, agents, AGENT_SEEDS, workers=1, n_resamples=2000, progress=False
    )
    assert report["seeds"] == AGENT_SEEDS
    rows = {a["label"]: a for a in report["agents"]}
    for label, a in rows.items():
        assert [e["seed"] for e in a["episodes"]] == AGENT_SEEDS
        s = a["summary"]["force_rmse"]
        values = [rmse[label](c) for c in SPREAD]
        half = T975_4 * np.std(values, ddof=1) / math.sqrt(len(values))
        assert s["n"] == len(SPREAD) and s["mean"] == pytest.approx(np.mean(values), abs=1e-9)
        assert s["ci95"] == pytest.approx([np.mean(values) - half, np.mean(values) + half], abs=1e-9)
    jr, prime = report["comparisons"]
    assert (jr["agent"], jr["baseline"]) == ("residual JR (jr.json)", "analytic JR")
    assert (prime["agent"], prime["baseline"]) == ("residual JR_prime (prime.json)", "analytic JR_prime")
    red = jr["force_rmse_reduction"]
    assert [red["estimate"], *red["ci95"]] == pytest.approx([0.4, 0.4, 0.4], abs=1e-9)
    assert jr["target_met"] and jr["position_error_worse_on"] == [] and "jr_gap_closed" not in jr
    assert (
        prime["force_rmse_reduction"]["estimate"] == pytest.approx(0.2, abs=1e-9) and not prime["target_met"]
    )
    gap = prime["jr_gap_closed"]
    assert [gap["estimate"], *gap["ci95"]] == pytest.approx([0.5, 0.5, 0.5], abs=1e-9)
    assert gap["gap_N"] == pytest.approx(4.0, abs=1e-9)
    # what the user reads: table.md (units: N, % of samples, mm), summary.csv (SI), report.json
    table = (out / "table.md").read_text()
    assert table == format_table(report) + "\n"
    half = T975_4 * np.std(SPREAD, ddof=1) / math.sqrt(len(SPREAD))
    (jr_line,) = [ln for ln in table.splitlines() if ln.startswith("| analytic JR ")]
    cells = [c.strip() for c in jr_line.strip("|").split("|")]
    assert cells[1] == f"6.00 [{6 - half:.2f}, {6 + half:.2f}]"
    assert (
        cells[3] == "5.0 [5.0, 5.0]" and cells[4] == "2.00 [2.00, 2.00]" and cells[5] == "4.00 [4.00, 4.00]"
    )
    assert cells[-1] == "0/5"
    assert (
        "- residual JR (jr.json) vs analytic JR: force RMSE reduction 40.0% [40.0%, 40.0%]; "
        "|e_x| change +0.00 mm [+0.00, +0.00]; |e_z| change +0.00 mm [+0.00, +0.00]; target met"
    ) in table
    assert "- residual JR_prime (prime.json) vs analytic JR_prime: force RMSE reduction 20.0%" in table
    assert table.count("target NOT met") == 1
    assert (
        "- residual JR_prime (prime.json) closes 50.0% [50.0%, 50.0%] of the JR_prime-vs-JR "
        "force-RMSE gap (4.00 N)"
    ) in table
    with open(out / "summary.csv") as f:
        by_label = {r["agent"]: r for r in csv.DictReader(f)}
    assert float(by_label["analytic JR"]["force_rmse_mean"]) == pytest.approx(6.0, abs=1e-9)
    assert float(by_label["analytic JR"]["out_of_contact_mean"]) == pytest.approx(0.05, abs=1e-12)
    assert float(by_label["analytic JR"]["err_x_mean"]) == pytest.approx(0.002, abs=1e-12)
    assert by_label["analytic JR"]["n_seeds"] == "5"
    saved = json.loads((out / "report.json").read_text())
    assert saved["comparisons"][1]["jr_gap_closed"]["estimate"] == pytest.approx(0.5, abs=1e-9)


def _episodes(rmse, err_x=0.002, err_z=0.004, out_of_contact=0.0, diverged=()):
    """Per-seed metrics as :func:`evaluate.load_metrics` gives them, from :func:`_log`."""
    out = []
    for k, (s, r) in enumerate(zip(AGENT_SEEDS, rmse, strict=True)):
        if k in diverged:
            m = metrics.episode_metrics(np.zeros((0, 8)), diverged=True)
        else:
            m = metrics.episode_metrics(_log(r, err_x, err_z, out_of_contact), False)
        out.append({"seed": s, **m})
    return out


AGENT_VIOLATIONS = {
    "none": ({}, True),
    "force only 20 % lower": ({"scale": 0.8}, False),
    "larger |e_x|": ({"err_x": 0.0021}, False),
    "larger |e_z|": ({"err_z": 0.0041}, False),
}


@pytest.mark.parametrize(("change", "met"), AGENT_VIOLATIONS.values(), ids=AGENT_VIOLATIONS.keys())
def test_the_agent_target_is_met_only_with_30_percent_less_force_error_and_no_larger_x_or_z_error(
    change, met
):
    base = runner.Contender("a", "analytic JR", "analytic", "DualArmTable-v0", dict(AGENT_ENV))
    prime = runner.Contender(
        "b", "analytic JR_prime", "analytic", "DualArmTable-v0", {**AGENT_ENV, "jacobian": "JR_prime"}
    )
    agent = runner.Contender("c", "residual JR (x)", "residual", "DualArmTable-v0", dict(AGENT_ENV), "x")
    rmse = 6.0 + SPREAD
    err_x, err_z = change.get("err_x", 0.002), change.get("err_z", 0.004)
    per_seed = {
        "a": _episodes(rmse),
        "b": _episodes(rmse + 4.0),
        "c": _episodes(change.get("scale", 0.6) * rmse, err_x, err_z),
    }
    (entry,) = agent_comparison.compare_agents([base, prime, agent], per_seed, 500)
    assert entry["target_met"] is met
    worse = [axis for axis in ("err_x", "err_z") if axis in change]
    assert entry["position_error_worse_on"] == worse


def test_a_diverged_episode_is_counted_and_left_out_of_the_means():
    """The agent table's mean of a row with one diverged seed is over the other four, its
    interval a t-interval of four values, and its diverged column reads 1/5."""
    eps = _episodes(6.0 + SPREAD, diverged=(4,))
    s = metrics.metric_summary(eps)
    kept = 6.0 + SPREAD[:4]
    half = 3.182 * np.std(kept, ddof=1) / 2
    assert s["diverged"] == 1 and s["force_rmse"]["n"] == 4
    assert s["force_rmse"]["mean"] == pytest.approx(kept.mean(), abs=1e-9)
    assert s["force_rmse"]["ci95"] == pytest.approx([kept.mean() - half, kept.mean() + half], abs=1e-9)
    report = {"seeds": AGENT_SEEDS, "agents": [{"label": "x", "summary": s}], "comparisons": []}
    cells = [c.strip() for c in format_table(report).splitlines()[2].strip("|").split("|")]
    assert cells[1] == f"{kept.mean():.2f} [{kept.mean() - half:.2f}, {kept.mean() + half:.2f}]"
    assert cells[-1] == "1/5"


# -- the held-out table ---------------------------------------------------------------------------

HELD = {"paper": 5.0, "tuned": 4.0, "constant": 4.5}  # force RMSE [N] + c_s: tuned is the best fixed


def _rows(scale=0.6, out_of_contact=0.0, err_x=0.002, err_z=0.004, diverged=(), flagged=()):
    """The rows of one held-out case: the fixed rows at :data:`HELD`, the oracle below them all,
    and a learned row at ``scale`` times the tuned row's force RMSE; ``flagged``: seeds of the
    learned row marked diverged while their metrics stay finite (the count alone)."""
    rows = {r: _episodes(v + SPREAD) for r, v in HELD.items()}
    rows["oracle"] = _episodes(0.5 * (HELD["tuned"] + SPREAD))  # lower than any: no candidate
    learned = _episodes(scale * (HELD["tuned"] + SPREAD), err_x, err_z, out_of_contact, diverged=diverged)
    rows["residual"] = [{**e, "diverged": 1.0} if k in flagged else e for k, e in enumerate(learned)]
    return rows


HELDOUT_VIOLATIONS = {  # name: (the learned row's change, met, worse_on)
    "none": ({}, True, []),
    "force only 20 % lower": ({"scale": 0.8}, False, []),
    "more contact loss": ({"out_of_contact": 0.01}, False, ["out_of_contact"]),
    "larger |e_x|": ({"err_x": 0.0021}, False, ["err_x"]),
    "larger |e_z|": ({"err_z": 0.0041}, False, ["err_z"]),
    "a diverged episode": ({"diverged": (4,)}, False, []),
    "the diverged count alone": ({"flagged": (4,)}, False, []),
}


@pytest.mark.parametrize(
    ("change", "met", "worse"), HELDOUT_VIOLATIONS.values(), ids=HELDOUT_VIOLATIONS.keys()
)
def test_the_heldout_verdict_needs_every_condition(change, met, worse):
    """docs/heldout.md: "met" is a learned row at least 25 % below the best fixed row in force
    RMSE with no more contact loss, no larger mean |e_x| or |e_z| and no diverged episode. A row
    40 % below meets it; each condition broken alone (the others held) does not. The best fixed
    row is the lowest of paper, tuned and constant (not the oracle, lower still); the oracle and
    the fixed rows get no verdict."""
    case = heldout.compare(_rows(**change), None, 500)
    assert case["best_fixed"] == "tuned"
    entry = case["against_best_fixed"]["residual"]
    assert entry["target_met"] is met
    assert entry["worse_on"] == worse
    assert "target_met" not in case["against_best_fixed"]["oracle"]
    assert "target_met" not in case["against_best_fixed"]["paper"]
    if not change or "flagged" in change:
        red = entry["force_rmse_reduction"]
        assert [red["estimate"], *red["ci95"]] == pytest.approx([0.4, 0.4, 0.4], abs=1e-9)


def _fake_policy(folder: Path, jacobian: str, seconds: float) -> None:
    """A learned row's folder as training leaves it (the evaluation only hashes its files here)."""
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"not read")
    (folder / "vecnormalize.pkl").write_bytes(b"not read")
    kwargs = {
        **heldout.HELDOUT_ENV,
        "jacobian": jacobian,
        "split": "train",
        "reward_weights": {"force": 50.0},
    }
    meta = {"env_id": "DualArmTable-v0", "env_kwargs": kwargs, "num_timesteps": 401408, "seed": 0}
    (folder / "agent.json").write_text(json.dumps(meta))
    (folder / "config.json").write_text(json.dumps({"sessions": [{"seconds": seconds / 2}] * 2}))


def test_the_heldout_table_reads_each_rows_verdict_change_and_gap_closed(tmp_path, episodes):
    """The held-out comparison on synthetic episodes (seed offset c_s in every row): J_R tuned
    6 N + c_s, J'_R tuned 10 N + c_s; per Jacobian a constant residual and a learned row. Known:
    on J_R the learned row (0.6 of tuned) is 40 % below the best fixed row: change -40 %, met; on
    J'_R the constant (9 N + c_s) is the best fixed row and the learned row (8 N + c_s) is 11.1 %
    below it: not met; it closes 50 % [50, 50] of the tuned J'_R-J_R gap, the constant 25 %."""
    pytest.importorskip("stable_baselines3")  # a learned row's fingerprint names sb3 and torch
    d = tmp_path / "rows"
    (d / "baselines").mkdir(parents=True)
    for jac in heldout.JACOBIANS:
        kwargs = {**heldout.HELDOUT_ENV, "jacobian": jac, "split": "train"}
        const = {
            "constant_action": [0.0] * 6,
            "env_id": "DualArmTable-v0",
            "env_kwargs": kwargs,
            "steps_used": 405000,
        }
        (d / "baselines" / f"constant_table_{jac}.json").write_text(json.dumps(const))
        _fake_policy(d / f"table_{jac}", jac, 59.0)
    rows, missing = heldout.contenders(d, ["table"])
    assert {(c.jacobian, c.kind) for c in rows} == {
        (j, r) for j in heldout.JACOBIANS for r in (*heldout.ANALYTIC, "constant", "residual")
    }
    rmse = {
        ("JR", "paper"): lambda c: 8.0 + c,
        ("JR", "tuned"): lambda c: 6.0 + c,
        ("JR", "constant"): lambda c: 7.0 + c,
        ("JR", "tare"): lambda c: 6.5 + c,
        ("JR", "adaptive"): lambda c: 7.5 + c,
        ("JR", "indirect"): lambda c: 50.0 + c,
        ("JR", "residual"): lambda c: 0.6 * (6.0 + c),
        ("JR_prime", "paper"): lambda c: 12.0 + c,
        ("JR_prime", "tuned"): lambda c: 10.0 + c,
        ("JR_prime", "constant"): lambda c: 9.0 + c,
        ("JR_prime", "tare"): lambda c: 9.5 + c,
        ("JR_prime", "adaptive"): lambda c: 11.0 + c,
        ("JR_prime", "indirect"): lambda c: 60.0 + c,
        ("JR_prime", "residual"): lambda c: 8.0 + c,
    }
    offset = dict(zip(AGENT_SEEDS, SPREAD, strict=True))
    episodes(
        lambda c, seed: {
            "force_error": rmse[c.jacobian, c.kind](offset[seed]),
            "err_x": 0.002,
            "err_z": 0.004,
        }
    )
    out = tmp_path / "out"
    report = heldout.heldout(out, d, AGENT_SEEDS, ["table"], workers=1, n_resamples=2000, progress=False)
    jr, prime = report["cases"]["table JR"], report["cases"]["table JR_prime"]
    assert (jr["best_fixed"], prime["best_fixed"]) == ("tuned", "constant")
    for case in (jr, prime):
        for r, eps in case["per_seed"].items():
            assert [e["seed"] for e in eps] == AGENT_SEEDS, r
    red = jr["against_best_fixed"]["residual"]["force_rmse_reduction"]
    assert [red["estimate"], *red["ci95"]] == pytest.approx([0.4, 0.4, 0.4], abs=1e-9)
    assert jr["against_best_fixed"]["residual"]["target_met"] is True
    assert prime["against_best_fixed"]["residual"]["force_rmse_reduction"]["estimate"] == pytest.approx(1 / 9)
    assert prime["against_best_fixed"]["residual"]["target_met"] is False
    assert prime["tuned_gap_N"] == pytest.approx(4.0, abs=1e-9) and "gap_closed" not in jr
    for r, share in (("residual", 0.5), ("constant", 0.25)):
        g = prime["gap_closed"][r]
        assert [g["estimate"], *g["ci95"]] == pytest.approx([share] * 3, abs=1e-9)
    table = (out / "table.md").read_text()
    assert table == heldout.format_report(report)
    assert (
        "| table | J_R | analytic tuned | residual PPO (gains) | -40.0 % [-40.0 %, -40.0 %] | +0.0 | "
        "+0.0 / +0.0 | **met** | - | - |"
    ) in table  # no oracle here: no share of its room
    # 8 N + c_s against 9 N + c_s: a constant difference, not a constant ratio, so an interval
    assert re.search(
        r"\| table \| J'_R \| best constant residual \| residual PPO \(gains\) \| "
        r"-11\.1 % \[-\S+ %, -\S+ %\] \| \+0\.0 \| \+0\.0 / \+0\.0 \| not met \| - \| "
        r"\+50\.0 % \[\+50\.0 %, \+50\.0 %\] \|",
        table,
    )
    assert "| table | J'_R | best constant residual | analytic tuned | +11.1 % [+" in table
    # the rows' own table: mean [t-interval] over the requested seeds, and what made each row
    half = T975_4 * np.std(SPREAD, ddof=1) / math.sqrt(len(SPREAD))
    assert f"| table | J_R | analytic tuned | 6.00 [{6 - half:.2f}, {6 + half:.2f}] |" in table
    assert table.count("| 401k (59 s) |") == 2 and table.count("| 405k |") == 2


# -- the seeds: --agent's defaults lie outside every seed training uses -----------------------------


def _default_seeds(monkeypatch, argv, target, name) -> list[int]:
    """The seeds ``dualarm-eval argv`` hands to ``target.name`` (not run)."""
    got = {}

    class Called(Exception):
        pass

    def fake(*args, **kwargs):
        got["seeds"] = [int(s) for s in (kwargs.get("seeds") if "seeds" in kwargs else args[2])]
        raise Called

    monkeypatch.setattr(target, name, fake)
    with pytest.raises(Called):
        cli.main(argv)
    return got["seeds"]


def _training_seeds(seed: int, n_envs: int, session_starts) -> set[int]:
    """docs/training.md's rule: env ``rank`` of the first session resets with ``seed + rank``, of a
    resumed session that starts at ``num_timesteps`` T with ``seed + 1000000 + T + rank``; the
    evaluation env with ``seed + 10000``."""
    return {seed + (1_000_000 + t if t else 0) + rank for t in session_starts for rank in range(n_envs)} | {
        seed + 10_000
    }


def test_training_seeds_its_envs_as_documented(tmp_path, monkeypatch):
    """What a real (tiny) run and its resume pass to ``reset(seed=...)``, recorded at the env:
    exactly the documented rule, the evaluation env included."""
    pytest.importorskip("stable_baselines3")
    import yaml

    from dualarm_gym.agents import training
    from dualarm_gym.envs import DualArmEnv

    seen = []
    original = DualArmEnv.reset

    def recording(self, *, seed=None, options=None):
        if seed is not None:
            seen.append(int(seed))
        return original(self, seed=seed, options=options)

    monkeypatch.setattr(DualArmEnv, "reset", recording)
    table = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())
    entry = table["DualArmTable-v0"]
    entry.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=128, eval_every=64)
    entry["env_kwargs"]["episode_seconds"] = 0.3
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    config = training.make_config("DualArmTable-v0", seed=3, timesteps=128, hyperparams=path)
    training.train(config, tmp_path / "run", progress=False)
    assert set(seen) == _training_seeds(3, 2, [0])
    seen.clear()
    training.resume(tmp_path / "run", timesteps=256, progress=False)
    assert set(seen) == _training_seeds(3, 2, [128])


def _resumed_seed_span(config) -> range:
    """Every seed a resumed session of ``config`` can give its envs on the checkpoint schedule:
    ``seed + 1000000 + T + rank`` for T from the first scheduled checkpoint (or the end of the run, if
    earlier) to the end of the last rollout past the total (a superset: T is any multiple of
    ``n_envs`` in between, as a checkpoint saved on a signal is)."""
    rollout = config.n_envs * config.ppo.n_steps
    first = min(config.ppo.checkpoint_every, config.total_timesteps)
    last = -(-config.total_timesteps // rollout) * rollout
    return range(config.seed + 1_000_000 + first, config.seed + 1_000_000 + last + config.n_envs)


def test_the_agent_evaluations_default_seeds_are_none_that_training_used(monkeypatch):
    """``dualarm-eval --agent`` with no ``--seed-start`` scores seeds 1000-1019, ``--heldout``
    1000-1029. Under the rule above none of them is a training env's seed, for every env of
    every shipped hyperparameter file (sweep seeds 0-9, sessions starting at 0 or on the
    checkpoint schedule) and for every shipped policy's recorded sessions; nor a seed a shipped
    constant residual was searched on."""
    import yaml

    from dualarm_gym.agents import PRETRAINED_DIR, training

    agent_seeds = _default_seeds(monkeypatch, ["--agent", "x"], agent_comparison, "evaluate_agents")
    assert agent_seeds == list(range(1000, 1020))
    held = _default_seeds(monkeypatch, ["--heldout"], heldout, "heldout")
    assert held == list(heldout.SEEDS) == list(range(1000, 1030))
    scored = set(agent_seeds) | set(held) | set(heldout.INDIST_SEEDS)  # --heldout's second table
    checked = 0
    for path in sorted(training.DEFAULT_HYPERPARAMS.parent.glob("*.yml")):
        if path.name.startswith("zoo"):  # RL Zoo's file: rl_zoo3 seeds those runs, not training.py
            continue
        for env_id in yaml.safe_load(path.read_text()):
            config = training.make_config(env_id, hyperparams=path)
            for seed in range(10):
                run = dataclasses.replace(config, seed=seed)
                assert not scored & _training_seeds(seed, run.n_envs, [0]), (path.name, env_id, seed)
                span = _resumed_seed_span(run)
                assert not any(s in span for s in scored), (path.name, env_id, seed, span)
                checked += 1
    assert checked >= 4 * 10
    for meta_path in PRETRAINED_DIR.rglob("agent.json"):
        meta = json.loads(meta_path.read_text())
        config_path = meta_path.parent / "config.json"
        if meta.get("algo") == "RMA":  # a student: its own rollouts' seeds, then its teacher's run
            record = json.loads(config_path.read_text())
            first = record["seed"] + 50_000  # adaptation.train_student's rollout seeds
            rollouts = set(range(first, first + record["n_envs"] * len(record["rollouts"])))
            assert not scored & rollouts, meta_path
            config_path = meta_path.parent / "teacher_config.json"
        if config_path.is_file():
            run = json.loads(config_path.read_text())
            n_envs, starts = run["n_envs"], [s["from_timesteps"] for s in run["sessions"]]
        else:  # the first shipped pair records no config: at most 32 envs, one session
            n_envs, starts = 32, [0]
        assert not scored & _training_seeds(meta["seed"], n_envs, starts), meta_path
    for const in (PRETRAINED_DIR / "heldout").rglob("constant_*.json"):
        assert not scored & set(json.loads(const.read_text())["seeds"]), const


# -- the held-out episodes' conditions --------------------------------------------------------------


def _in_parts(cond, values, split) -> bool:
    parts = cond.parts(cond.documented, split, CONDITION_PRESETS["all"].heldout_fraction)
    if cond.scale == "integer":
        return all(v in parts for v in values)
    return all(any(a <= v <= b for a, b in parts) for v in values)


def _reported(info, cond) -> np.ndarray:
    values = np.ravel(info["conditions"][cond.name]).astype(float)
    if cond.name == "ft_bias":  # the moments are reported as applied: 0.05 m times the draw
        values = values / np.array([1, 1, 1, 0.05, 0.05, 0.05])
    return values


@pytest.mark.parametrize("task", list(heldout.TASK_IDS))
def test_every_heldout_row_draws_the_same_heldout_conditions_per_seed(task, tmp_path):
    """The held-out table's episodes, made from its own rows' env kwargs (paper and tuned, both
    Jacobians, and the learned rows' action modes): on every seed of the table each condition's
    value lies in the held-out part of its range and outside the training part, both ends of
    each scalar range occur over the seeds, and every row of a seed gets the same conditions and
    the same friction (the rows are paired by seed)."""
    rows, _ = heldout.contenders(tmp_path, [task])  # no files: the analytic rows
    kwargs = [c.env_kwargs for c in rows] + [
        {**rows[-1].env_kwargs, "action_mode": m} for m in ("impedance", "delta_pose")
    ]
    assert {k["conditions"] for k in kwargs} == {"all"}  # CONDITION_PRESETS["all"]'s fraction
    assert {k["split"] for k in kwargs} == {"heldout"} and {k["jacobian"] for k in kwargs} == {
        "JR",
        "JR_prime",
    }
    envs = [gym.make(heldout.TASK_IDS[task], **k) for k in kwargs]
    drawn = [c for c in CONDITIONS if c.name in CONDITION_PRESETS["all"].enabled]  # the held-out study's
    sides = {c.name: set() for c in drawn}
    for seed in heldout.SEEDS:
        infos = [env.reset(seed=seed)[1] for env in envs]
        first = infos[0]
        for cond in drawn:
            values = _reported(first, cond)
            assert _in_parts(cond, values, "heldout"), (seed, cond.name, values)
            assert not any(_in_parts(cond, [v], "train") for v in values), (seed, cond.name, values)
            if cond.size == 1 and cond.scale != "integer":
                lo, hi = cond.documented
                sides[cond.name].add(bool(values[0] > 0.5 * (lo + hi)) if cond.scale == "linear"
                                     else bool(values[0] > math.sqrt(lo * hi)))  # fmt: skip
            elif cond.scale == "integer":
                sides[cond.name].add(int(values[0]))
        for info in infos[1:]:
            assert info["friction"] == first["friction"]
            for name, value in first["conditions"].items():
                np.testing.assert_array_equal(info["conditions"][name], value, err_msg=f"{seed} {name}")
    for env in envs:
        env.close()
    for cond in drawn:
        if cond.size == 1:
            assert len(sides[cond.name]) == 2, (cond.name, sides[cond.name])  # both ends drawn
