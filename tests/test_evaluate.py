"""The evaluation job: metrics, resumability, parallel == serial, outputs."""

import json

import numpy as np
import pytest
from helpers import TINY_SWEEP

from dualarm_gym import DualArmError
from dualarm_gym.cli import evaluate as cli
from dualarm_gym.evaluation import metrics, runner, stats
from dualarm_gym.experiments import comparison


def test_episode_metrics_from_a_known_log():
    t = np.arange(0, 3, 0.008)
    force = np.where(t < 2, -18.0, -22.0)
    log = np.column_stack(
        [
            t,
            force,
            np.full_like(t, -20.0),
            force,
            (t < 2.5).astype(float),
            np.full_like(t, 0.01),
            np.full_like(t, -0.02),
            np.full_like(t, 0.03),
        ]
    )
    m = metrics.episode_metrics(log, diverged=False)
    assert m["force_rmse"] == pytest.approx(2.0)
    # forces are scored on MuJoCo's contact force (column 3), the F/T reading (column 1) beside it
    biased = log.copy()
    biased[:, 1] += 3.0  # a reading 3 N off the truth
    b = metrics.episode_metrics(biased, diverged=False)
    assert b["force_rmse"] == pytest.approx(2.0) and b["force_mean"] == pytest.approx(m["force_mean"])
    assert b["reading_rmse"] == pytest.approx(np.sqrt(np.mean((force[t > 1] + 3.0 + 20.0) ** 2)))
    kept = t > metrics.SETTLE_SECONDS
    assert m["out_of_contact"] == pytest.approx(1 - (t[kept] < 2.5).mean())
    assert (m["err_x"], m["err_y"], m["err_z"]) == pytest.approx((0.01, 0.02, 0.03))
    assert np.isnan(metrics.episode_metrics(log, diverged=True)["force_rmse"])


def test_the_sample_at_the_settle_time_is_left_out():
    """One settle rule for every table: the samples after ``settle_seconds``, not at it."""
    t = np.array([0.992, 1.0, 1.008, 1.016])
    force = [-25.0, -30.0, -20.0, -20.0]
    log = np.column_stack([t, force, np.full(4, -20.0), force, np.zeros((4, 4))])
    after = metrics.episode_metrics(log, diverged=False, settle_seconds=1.0)
    assert after["force_rmse"] == 0.0 and after["force_mean"] == -20.0


def test_one_runner_for_every_agent_on_a_short_episode():
    import gymnasium as gym

    from dualarm_gym.agents import AnalyticAgent

    class Recorder(AnalyticAgent):
        def __init__(self):
            super().__init__(6)
            self.starts = []

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.starts.append(bool(episode_start[0]))
            return super().predict(obs, state, episode_start, deterministic)

    env = gym.make("DualArmTable-v0", control_hz=1000, episode_seconds=0.5)
    agent = Recorder()
    ep = runner.run_episode(agent, env, seed=3)
    assert ep.steps == 500 and not ep.diverged
    assert agent.starts == [True] + [False] * 499 and all(isinstance(s, bool) for s in agent.starts)
    assert ep.log.shape == (63, len(metrics.LOG_COLUMNS))  # 125 Hz of 1 kHz: steps 0, 8, ..., 496
    np.testing.assert_allclose(np.diff(ep.log[:, 0]), 0.008)
    # the same episode by hand: the same friction, return and logged values
    _, info = env.reset(seed=3)
    assert ep.friction == info["friction"]
    rewards, rows = [], []
    for k in range(500):
        _, r, _, _, info = env.step(np.zeros(6, np.float32))
        rewards.append(r)
        if k % 8 == 0:
            rows.append([info["time"], info["normal_force"], *info["rel_pos_error"]])
    env.close()
    assert ep.episode_return == pytest.approx(sum(rewards), rel=1e-12)
    np.testing.assert_array_equal(ep.log[:, [0, 1, 5, 6, 7]], rows)


def test_fewer_than_two_seeds_have_no_interval():
    m, lo, hi = stats.mean_ci([2.5])
    assert m == 2.5 and np.isnan(lo) and np.isnan(hi)
    m, lo, hi = stats.mean_ci([2.5, float("nan")])  # a diverged episode does not make a second value
    assert m == 2.5 and np.isnan(lo) and np.isnan(hi)
    assert all(np.isnan(stats.mean_ci([])))


def test_mean_ci_skips_diverged_episodes():
    m, lo, hi = stats.mean_ci([1.0, 2.0, float("nan"), 3.0])
    assert (
        m == 2.0
        and lo == pytest.approx(2 - 4.303 / np.sqrt(3))
        and hi == pytest.approx(2 + 4.303 / np.sqrt(3))
    )


def test_evaluation_runs_resumes_and_parallel_equals_serial(tmp_path, capsys):
    kwargs = TINY_SWEEP
    serial = comparison.evaluate(tmp_path / "serial", workers=1, **kwargs)
    parallel = comparison.evaluate(tmp_path / "parallel", workers=2, **kwargs)
    for name, row in serial["cases"].items():
        assert row["per_seed"] == parallel["cases"][name]["per_seed"]
    out = tmp_path / "serial"
    for f in (
        "summary.csv",
        "summary.json",
        "comparison.csv",
        "summary.md",
        "fig_force_table_paper_250hz.png",
        "fig_error_table_paper_250hz.png",
    ):
        assert (out / f).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert {c["jacobian"] for c in summary["cases"]} == {"JR", "JR_prime"}
    assert "J_R − J'_R" in capsys.readouterr().out
    # resume: finished episodes are not rerun
    stamp = {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    comparison.evaluate(out, workers=1, **kwargs)
    assert stamp == {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    # ... but an episode made by other code or settings (another fingerprint) or cut short is
    stale = out / "episodes" / "table_paper_JR_250hz_s0.npz"
    with np.load(stale) as z:
        arrays = dict(z)
    np.savez(stale, **{**arrays, "fingerprint": np.array("other code")})
    cut = out / "episodes" / "table_paper_JR_250hz_s1.npz"
    cut.write_bytes(cut.read_bytes()[:100])
    with pytest.warns(RuntimeWarning, match=rf"{cut.name} is damaged"):  # the stale one is no news
        again = comparison.evaluate(out, workers=1, **kwargs)
    rerun = {p.name for p in (out / "episodes").glob("*.npz") if p.stat().st_mtime_ns != stamp[p.name]}
    assert rerun == {stale.name, cut.name}
    assert again["cases"] == serial["cases"]


def test_bad_arguments(tmp_path):
    with pytest.raises(DualArmError, match="unknown task 'x'"):
        comparison.evaluate(tmp_path, tasks=("x",))
    with pytest.raises(DualArmError, match="unknown jacobian"):
        comparison.evaluate(tmp_path, jacobians=("JX",))
    with pytest.raises(DualArmError, match="duration"):
        comparison.evaluate(tmp_path, duration=0.5)
    with pytest.raises(SystemExit):
        cli.main(["--seeds", "0", "--out", str(tmp_path)])


@pytest.mark.slow
def test_video_of_one_episode_is_rendered_headless(tmp_path):
    import gymnasium as gym

    from dualarm_gym.agents import AnalyticAgent

    path = tmp_path / "episode.mp4"
    env = gym.make("DualArmTable-v0", episode_seconds=1.2, render_mode="rgb_array")
    episode = runner.run_episode(AnalyticAgent(), env, seed=0, video=path)
    env.close()
    assert path.stat().st_size > 1000
    assert len(episode.log) == 150
