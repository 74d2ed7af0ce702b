"""The benchmark script runs end to end and reports; it never checks the timing targets."""

import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def test_benchmarks_tiny_run_prints_ratios_and_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.run", "--sizes", "tiny", "--skip-robosuite", "--out", str(out)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    text = proc.stdout
    for label in ("125 Hz  unwrapped", "125 Hz  wrapped", "1 kHz   unwrapped", "1 kHz   wrapped"):
        line = next(ln for ln in text.splitlines() if label in ln)
        assert "x   target <=" in line
    assert "controller update, compiled step" in text and "numpy reference" in text
    assert "gymnasium AsyncVectorEnv" in text and "SB3 SubprocVecEnv" in text and "PPO MlpPolicy" in text
    assert "no-op env" in text
    assert "memory growth" in text
    assert "2 threads vs 1:" in text and "batched vs SubprocVecEnv:" in text and "PPO learn() with" in text
    assert "machine:" in text and "command:" in text

    doc = json.loads(out.read_text())
    assert doc["failed_sections"] == []
    assert "-m benchmarks.run" in doc["command"]
    assert doc["machine"]["cpu_count"] >= 1 and doc["machine"]["mujoco"]
    res = doc["results"]
    for hz in ("125", "1000"):
        for variant in ("unwrapped", "wrapped"):
            assert res["overhead"][hz][variant]["ratio"] > 0
    assert res["overhead"]["125"]["physics_steps_per_env_step"] == 8
    assert res["overhead"]["1000"]["physics_steps_per_env_step"] == 1
    assert (
        res["overhead"]["125_fri"]["robot"] == "fri" and res["overhead"]["125_fri"]["unwrapped"]["ratio"] > 0
    )
    # the denominator replays the env's own trajectory
    assert res["overhead"]["125"]["replay_max_qpos_deviation"] < 1e-4
    assert res["controller"]["total_us"] > 0
    assert res["controller_native"]["total_us"] > 0
    assert "eq. 14 (mj_solveM, Lambda, hybrid law, null space)" in res["controller_native"]["stages_us"]
    assert res["overhead"]["125"]["backend"] == "native"
    assert res["controller"]["relative_state_us"] > 0
    for key in ("gym_async", "sb3_subproc", "sb3_subproc_noop", "ppo"):
        assert res["vector"][key]["ratio_2_over_1"] > 0
    assert res["robosuite"]["skipped"] is True
    assert len(res["memory"]["rss_kib"]) == 3
    assert all(isinstance(c["met"], (bool, type(None))) for c in doc["targets"])
    batch = res["batch"]
    assert batch["threads"]["ratio_2_over_1"] > 0 and batch["subproc"]["ratio_batched_over_subproc"] > 0
    assert batch["process_ceiling"]["ratio"] > 0 and batch["ppo_fast"]["steps_per_s"] > 0
    keys = {c["key"] for c in doc["targets"]}
    assert {"batch_2_over_1", "batch_over_subproc", "ppo_fast_steps_per_s"} <= keys


def test_benchmarks_script_path_entry_point():
    proc = subprocess.run(
        [sys.executable, "benchmarks/run.py", "--help"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "--quick" in proc.stdout and "--out" in proc.stdout


def test_backends_benchmark_prints_both_rates():
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.backends", "--steps", "20", "--repeats", "1"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [ln for ln in proc.stdout.splitlines() if "numpy reference" in ln and "compiled step" in ln]
    assert [ln.split()[0] for ln in lines] == ["125", "1000"] and all(ln.endswith("x") for ln in lines)


def test_learners_benchmark_prints_both_ratios_and_ppos_breakdown(tmp_path):
    """One PPO rollout and one search generation: both learners' ratios, PPO's without its
    evaluations and its time split, written as JSON (whose parts add up to its wall time)."""
    import pytest

    pytest.importorskip("stable_baselines3")
    pytest.importorskip("cma")
    out = tmp_path / "learners.json"
    args = ["--env-steps", "64", "--ppo-steps", "2048", "--generations", "1", "--out", str(out),
            "--ppo-set", "n_envs=16", "--search-repeats", "2", "--ppo-hold-steps", "1024",
            "--ppo-repeats", "2"]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.learners", *args],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    named = [ln.split(":")[0] for ln in proc.stdout.splitlines() if "target >=" in ln]
    assert named == ["ppo", "ppo_hold", "search"]
    assert "without its evaluations" in proc.stdout
    doc = json.loads(out.read_text())
    ppo = doc["ppo"]
    assert ppo["timesteps"] == 2048
    assert ppo["num_envs"] == 16 and ppo["score_yml_changed"] == {"n_envs": 16}  # --ppo-set reached the run
    assert ppo["ratio"] == pytest.approx(ppo["steps_per_s"] / ppo["env_steps_per_s"], rel=1e-3)
    assert ppo["ratio_without_evaluations"] > ppo["ratio"] > 0
    assert ppo["ratio_in_run_without_evaluations"] > ppo["ratio_in_run"] > 0
    t = ppo["seconds"]
    parts = t["collection"] + t["updates"] + t["evaluations"] + t["other"]
    assert abs(parts - ppo["wall_s"]) < 0.2 and t["evaluations"] > 0
    held = doc["ppo_hold"]  # the slower residual: 1024 decisions of 5 env steps
    assert held["timesteps"] == 1024 and held["env_steps"] == 5 * 1024 and held["num_envs"] == 16
    assert held["env_in_run_per_s"] == pytest.approx(held["env_steps"] / held["native_s"], rel=1e-3)
    for r in (ppo, held, doc["search"]):  # two measurements each, the lower median's kept
        assert len(r["ratios"]) == 2 and round(r["ratio_in_run"], 3) == min(r["ratios"])
    search = doc["search"]
    for r in (ppo, held, search):  # the env's native steps take a share of the loop's own time
        assert 0 < r["ratio_in_run"] <= 1  # (wall_s is rounded to 0.1 s)
        assert r["ratio_in_run"] == pytest.approx(r["native_s"] / r["wall_s"], rel=0.15)


def test_learners_benchmark_names_a_bad_ppo_setting():
    """``--ppo-set`` without ``=``, or with a setting score.yml does not have: an error naming it."""
    for bad, named in (("n_envs", "KEY=VALUE"), ("n_env=128", "unknown hyperparameter(s) ['n_env']")):
        proc = subprocess.run(
            [sys.executable, "-m", "benchmarks.learners", "--ppo-set", bad],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode != 0 and named in proc.stderr, proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr
