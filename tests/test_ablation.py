"""The robot-side ablation: its findings logic against constructed metrics, and a short run."""

import json
import math

import pytest

from dualarm_gym.experiments import ablation


def _episodes(force_rmse, p5, out_of_contact, err_z, n=3):
    metrics = {"force_p5": p5, "force_p95": p5 / 2, "out_of_contact": out_of_contact, "err_z": err_z}
    return [{"force_rmse": force_rmse + 0.01 * k, **metrics, "diverged": 0.0} for k in range(n)]


def test_the_papers_three_findings_as_stated():
    paper_like = {
        "table_JR": _episodes(5.0, -12.0, 0.0, 0.22),
        "table_JR_prime": _episodes(7.0, -10.0, 0.0, 0.18),
        "cabinet_JR": _episodes(15.0, -11.0, 0.0, 0.1),
        "cabinet_JR_prime": _episodes(25.0, -5.0, 0.3, 0.1),
    }
    f = ablation.findings(paper_like, (0, 1, 2))
    assert f["a"]["held"] and f["b"]["held"] and f["c"]["held"]
    assert f["b"]["peak_ratio"] == pytest.approx(11 / 5)
    assert f["a"]["d_force_rmse"][0] == pytest.approx(-2.0)
    # each finding fails on its own condition
    worse = {**paper_like, "table_JR": _episodes(9.0, -12.0, 0.0, 0.22)}
    assert not ablation.findings(worse, (0, 1, 2))["a"]["held"]
    in_contact = {**paper_like, "cabinet_JR_prime": _episodes(25.0, -5.0, 0.05, 0.1)}
    assert not ablation.findings(in_contact, (0, 1, 2))["b"]["held"]
    far = {**paper_like, "cabinet_JR": _episodes(15.0, -20.0, 0.0, 0.1)}  # ×4 the peak
    assert not ablation.findings(far, (0, 1, 2))["b"]["held"]
    clean = {**paper_like, "table_JR": _episodes(5.0, -12.0, 0.0, 0.02)}
    assert not ablation.findings(clean, (0, 1, 2))["c"]["held"]


def test_every_row_is_a_valid_robot_setting():
    from dualarm_gym.robot import RobotConfig

    labels = [label for label, _, _ in ablation.ROWS]
    assert len(set(labels)) == len(labels)
    for _, robot, hz in ablation.ROWS:
        RobotConfig.parse(robot)
        assert hz in (125, 1000)
    cases = ablation.contenders(30.0)
    assert len(cases) == len(ablation.ROWS) * 2 * 2 * 2  # tasks x projectors x Jacobians
    assert len({c.name for *_, c in cases}) == len(cases)


def test_a_short_ablation_writes_its_table(tmp_path):
    rows = [0, next(i for i, (label, *_) in enumerate(ablation.ROWS) if label.startswith("fri ("))]
    report = ablation.run(tmp_path, seeds=(0,), duration=1.5, workers=1, progress=False, rows=rows)
    assert [r["row"] for r in report["rows"]] == [ablation.ROWS[i][0] for i in rows for _ in (0, 1)]
    assert [r["null_space"] for r in report["rows"]] == ["dynamic", "static"] * 2
    text = (tmp_path / "ablation.md").read_text()
    assert text.startswith("| robot side") and text.count("\n| ") == 4  # one line per row and projector
    stored = json.loads((tmp_path / "ablation.json").read_text())
    assert all(math.isfinite(r["a"]["force_rmse"][0]) for r in stored["rows"])
    # resumable: a second run computes nothing new and gives the same numbers
    again = ablation.run(tmp_path, seeds=(0,), duration=1.5, workers=1, progress=False, rows=rows)
    assert again["rows"] == report["rows"]
