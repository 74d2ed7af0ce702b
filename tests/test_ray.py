"""Ray: the evaluation grid as Ray tasks equals the local process pool; a killed Tune sweep
resumes its trials from their run folders' checkpoints. On an embedded local Ray, 2 CPUs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

# no usage report from the tests' Ray instances (the machines reach no outside network anyway)
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
ray = pytest.importorskip("ray")
pytest.importorskip("ray.tune")

from helpers import TINY_SWEEP  # noqa: E402

from dualarm_gym.agents import sweep, training  # noqa: E402
from dualarm_gym.cli import evaluate as cli  # noqa: E402
from dualarm_gym.experiments import comparison  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_evaluation_equals_the_local_one(tmp_path, local_ray):
    kwargs = {**TINY_SWEEP, "tasks": ("table", "cabinet"), "duration": 1.2}
    local = comparison.evaluate(tmp_path / "local", workers=2, **kwargs)
    on_ray = comparison.evaluate(tmp_path / "ray", ray_address="", **kwargs)
    assert on_ray["cases"] == local["cases"] and on_ray["comparison"] == local["comparison"]
    for f in (tmp_path / "local" / "episodes").glob("*.npz"):
        with np.load(f) as a, np.load(tmp_path / "ray" / "episodes" / f.name) as b:
            assert a.files == b.files
            for k in a.files:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{f.name} {k}")
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert len(summary["cases"]) == 4


def test_ray_evaluation_from_the_command_line(tmp_path, local_ray):
    out = tmp_path / "cli"
    argv = ["--tasks", "table", "--jacobians", "JR", "--rates", "250", "--gains", "paper", "--seeds", "1"]
    assert cli.main([*argv, "--episode-seconds", "1.2", "--out", str(out), "--ray"]) == 0
    assert (out / "episodes" / "table_paper_JR_250hz_s0.npz").is_file()


@pytest.mark.slow
def test_sweep_trials_are_run_folders_and_a_rerun_keeps_them(tmp_path, tiny_hyperparams, local_ray):
    trials = sweep.trials(
        "DualArmTable-v0", tmp_path / "sweep", seeds=(0, 1), grid={"learning_rate": [3e-4, 1e-3]},
        timesteps=256, hyperparams=tiny_hyperparams,
    )  # fmt: skip
    assert [t.name for t in trials] == [
        "DualArmTable-v0_s0_learning_rate=0.0003",
        "DualArmTable-v0_s0_learning_rate=0.001",
        "DualArmTable-v0_s1_learning_rate=0.0003",
        "DualArmTable-v0_s1_learning_rate=0.001",
    ]
    results = sweep.sweep(trials, tmp_path / "sweep", cpus_per_trial=1)
    assert [r["status"] for r in results] == ["done"] * 4
    for t in trials:
        config = training.read_config(t.run_dir)
        assert config.ppo.learning_rate == t.overrides["learning_rate"] and config.seed == t.config.seed
        assert (t.run_dir / "model.zip").is_file() and training.checkpoint_dirs(t.run_dir)
    again = sweep.sweep(trials, tmp_path / "sweep", cpus_per_trial=1)  # finished trials stay as they are
    assert [r["sessions"] for r in again] == [1] * 4
    with pytest.raises(training.DualArmError, match=r"unknown hyperparameter\(s\) \['lr'\]"):
        sweep.trials("DualArmTable-v0", tmp_path, grid={"lr": [1e-3]}, hyperparams=tiny_hyperparams)


def _process_tree(pid: int) -> set[int]:
    """``pid`` and its descendants now (Linux's /proc; elsewhere ``pid`` alone)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):  # gone meanwhile
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    tree, todo = {pid}, [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in tree:
                tree.add(child)
                todo.append(child)
    return tree


def _kill_tree(pid: int) -> None:
    """SIGKILL ``pid``'s process group and every descendant of ``pid``, as a power cut would: Ray
    starts some of its processes in sessions of their own, and a trial worker that outlives the
    group can finish its trial before it notices (measured: under a loaded CI run, one did, in
    2.7 s). Stopped first, so that none spawns another between the look and the kill."""

    def signal_all(tree: set[int], sig: int) -> None:
        for p in sorted(tree):
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass

    tree = _process_tree(pid)
    signal_all(tree, signal.SIGSTOP)
    tree |= _process_tree(pid)  # any spawned between the look and the stop
    signal_all(tree, signal.SIGKILL)
    os.killpg(pid, signal.SIGKILL)  # the group this test started
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in tree) and time.monotonic() < deadline:
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie that its parent has not reaped does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.slow
def test_a_killed_sweep_resumes_from_the_trials_checkpoints(tmp_path, tiny_hyperparams):
    """dualarm-sweep is SIGKILLed (its whole process group: driver, Ray and trial workers) once a
    trial has a checkpoint; the same command again finishes every trial, the cut one resumed from
    its checkpoint (a second training session that starts past 0)."""
    root = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "dualarm_gym.train.sweep", "DualArmTable-v0", "--seeds", "0", "1",
           "--root", str(root), "--timesteps", "4096", "--hyperparams", str(tiny_hyperparams),
           "--cpus-per-trial", "1", "--num-cpus", "2"]  # fmt: skip
    env = {**os.environ, "RAY_DEDUP_LOGS": "0"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 240
    try:
        while not any(training.checkpoint_dirs(d) for d in root.glob("DualArmTable-v0_s*")):
            assert proc.poll() is None, proc.stdout.read().decode()[-3000:] if proc.stdout else ""
            assert time.monotonic() < deadline, "no checkpoint within 240 s"
            time.sleep(0.2)
    finally:
        _kill_tree(proc.pid)
        proc.wait(timeout=60)
    cut = [d for d in root.glob("DualArmTable-v0_s*") if training.checkpoint_dirs(d)]
    assert cut and not any((d / "model.zip").is_file() for d in cut)
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    results = json.loads((root / sweep.SWEEP_FILE).read_text())["trials"]
    assert [r["status"] for r in results] == ["done", "done"]
    assert all(r["num_timesteps"] >= 4096 for r in results)
    for d in cut:
        sessions = json.loads((d / training.CONFIG_FILE).read_text())["sessions"]
        assert len(sessions) == 2 and sessions[1]["from_timesteps"] > 0 and sessions[1]["status"] == "done"
