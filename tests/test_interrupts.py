"""Interrupting a long job loses nothing it finished, and leaves no process behind.

The real commands run in their own session (``start_new_session=True``), so that a signal can go
to the whole process group, as a job scheduler's and a terminal's do (``os.killpg``); every wait
is bounded, and whatever is left of the group is killed at the end.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PROC = Path("/proc")
pytestmark = pytest.mark.skipif(
    not PROC.is_dir() or not hasattr(os, "killpg"), reason="needs POSIX process groups and /proc"
)


def _group(pgid: int) -> list[int]:
    """The live (not zombie) processes of process group ``pgid``."""
    pids = []
    for stat in PROC.glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # it ended while we looked
            continue
        if fields[0] != "Z" and int(fields[2]) == pgid:
            pids.append(int(stat.parent.name))
    return pids


def _wait_until(condition, timeout: float, what: str, job: _Job | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if job is not None and job.proc.poll() is not None:
            status, _, err = job.wait(0)
            raise AssertionError(f"the command ended (status {status}) before {what}:\n{err}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(0.1)


class _Job:
    """A command in a session of its own; its output goes to files (a pipe would stay open as
    long as any child holds it, so reading one could itself wait forever)."""

    def __init__(self, cmd: list[str], logs: Path):
        self.out, self.err = logs.with_suffix(".out"), logs.with_suffix(".err")
        with open(self.out, "w") as out, open(self.err, "w") as err:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=out, stderr=err, start_new_session=True)
        self.pid = self.proc.pid

    def wait(self, timeout: float) -> tuple[int, str, str]:
        """Status, stdout and stderr of the main process once it has ended."""
        status = self.proc.wait(timeout=timeout)
        return status, self.out.read_text(), self.err.read_text()

    def kill_group(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=30)


# -- training ------------------------------------------------------------------------------


@pytest.fixture
def slow_checkpoints(tmp_path) -> Path:
    """The shipped YAML with a tiny rollout, 1 s episodes and no checkpoint before step 10^6."""
    table = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())
    entry = table["DualArmTable-v0"]
    entry.update(n_steps=128, batch_size=128, n_epochs=1, checkpoint_every=10**6, eval_every=10**6)
    entry.update(n_eval_episodes=1, keep_checkpoints=2)
    entry["env_kwargs"]["episode_seconds"] = 1
    path = tmp_path / "ppo_slow_checkpoints.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    return path


def _train_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "dualarm_gym.train.train", *args, "--no-progress"]


def _learning(run: Path) -> bool:
    """The run's ``learn`` has begun: its TensorBoard folder exists (SB3 makes it in learn)."""
    return (run / "tb").is_dir() and any((run / "tb").iterdir())


@pytest.mark.slow
def test_sigterm_to_the_process_group_of_a_two_env_run_saves_a_checkpoint(tmp_path, slow_checkpoints):
    """SIGTERM to every process of a ``--n-envs 2`` run (its SubprocVecEnv workers too), before its
    first scheduled checkpoint: it saves one, exits with 128 + 15, leaves no process, resumes."""
    run = tmp_path / "run"
    cmd = _train_cmd(
        "DualArmTable-v0", "--n-envs", "2", "--vec-env", "subproc", "--timesteps", "1000000",
        "--hyperparams", str(slow_checkpoints), "--run-dir", str(run),
    )  # fmt: skip
    job = _Job(cmd, tmp_path / "train")
    try:
        _wait_until(lambda: _learning(run), 120, "training started", job)
        _wait_until(lambda: len(_group(job.pid)) >= 3, 30, "two env workers run", job)
        time.sleep(1.0)  # some env steps
        os.killpg(job.pid, signal.SIGTERM)
        status, out, err = job.wait(60)
        _wait_until(lambda: not _group(job.pid), 30, "every process of the group ended")
    finally:
        job.kill_group()
    assert status == 128 + signal.SIGTERM, err
    assert "Traceback" not in err, err
    assert f"--resume {run}" in out
    latest = training.latest_checkpoint(run)
    stopped_at = agents.load(latest).num_timesteps
    assert stopped_at > 0 and latest.name == f"step_{stopped_at:09d}"
    sessions = json.loads((run / "config.json").read_text())["sessions"]
    assert sessions[-1]["status"] == "interrupted (SIGTERM)"
    more = subprocess.run(
        _train_cmd("--resume", str(run), "--timesteps", str(stopped_at + 256)),
        cwd=ROOT, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert more.returncode == 0, more.stderr
    assert agents.load(run).num_timesteps >= stopped_at + 256


@pytest.mark.slow
def test_a_run_killed_before_its_first_checkpoint_restarts_without_deleting_anything(
    tmp_path, slow_checkpoints
):
    """SIGKILL (nothing can be saved) after the run folder was made, before any checkpoint: the
    same command says to resume, and ``--resume`` starts the run again from step 0."""
    run = tmp_path / "run"
    args = ["DualArmTable-v0", "--hyperparams", str(slow_checkpoints), "--run-dir", str(run)]
    job = _Job(_train_cmd(*args, "--timesteps", "1000000"), tmp_path / "train")
    try:
        _wait_until(lambda: _learning(run), 120, "training started", job)
        os.killpg(job.pid, signal.SIGKILL)
        job.wait(30)
    finally:
        job.kill_group()
    assert (run / "config.json").is_file() and not training.checkpoint_dirs(run)

    again = subprocess.run(_train_cmd(*args, "--timesteps", "256"), cwd=ROOT, capture_output=True,
                           text=True, timeout=120)  # fmt: skip
    assert again.returncode == 2 and f"--resume {run}" in again.stderr, again.stderr
    resumed = subprocess.run(_train_cmd("--resume", str(run), "--timesteps", "256"), cwd=ROOT,
                             capture_output=True, text=True, timeout=180)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert "no checkpoint" in resumed.stdout and "step 0" in resumed.stdout
    assert agents.load(run).num_timesteps >= 256
    sessions = json.loads((run / "config.json").read_text())["sessions"]
    assert [s["status"] for s in sessions] == ["crashed", "done"]  # the killed one, as next seen
    assert sessions[-1]["from_timesteps"] == 0


@pytest.mark.slow
def test_a_second_training_session_of_a_running_run_is_refused(tmp_path, slow_checkpoints):
    """``--resume`` of a run folder that a live session is training would write its checkpoints
    and config.json beside the other's: it is refused, naming the first session's pid."""
    run = tmp_path / "run"
    job = _Job(
        _train_cmd("DualArmTable-v0", "--timesteps", "1000000", "--hyperparams", str(slow_checkpoints),
                   "--run-dir", str(run)),
        tmp_path / "train",
    )  # fmt: skip
    try:
        _wait_until(lambda: _learning(run), 120, "training started", job)
        second = subprocess.run(_train_cmd("--resume", str(run), "--timesteps", "256"), cwd=ROOT,
                                capture_output=True, text=True, timeout=180)  # fmt: skip
        assert job.proc.poll() is None, "the refused session must not disturb the running one"
    finally:
        job.kill_group()
    assert second.returncode == 2, second.stdout + second.stderr
    assert f"in use by another training session (pid {job.pid}" in second.stderr, second.stderr


# -- evaluation ----------------------------------------------------------------------------


def _eval_cmd(out: Path, *args: str) -> list[str]:
    return [
        sys.executable, "-m", "dualarm_gym.cli.evaluate", "--out", str(out), "--tasks", "table",
        "--jacobians", "JR", "JR_prime", "--rates", "125", "--gains", "paper", "--seeds", "40",
        "--episode-seconds", "20", *args,
    ]  # fmt: skip


def _episodes(out: Path) -> list[Path]:
    return sorted((out / "episodes").glob("*.npz")) if (out / "episodes").is_dir() else []


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_the_evaluations_main_process_ends_its_workers(tmp_path, signum):
    """Only the main process is killed: its worker processes must not wait for work forever."""
    out = tmp_path / "eval"
    job = _Job(_eval_cmd(out, "--workers", "2"), tmp_path / "eval")
    try:
        _wait_until(lambda: _episodes(out), 120, "a first episode file", job)
        workers = [p for p in _group(job.pid) if p != job.pid]
        assert len(workers) >= 2, workers
        os.kill(job.pid, signum)
        job.wait(30)
        _wait_until(lambda: not _group(job.pid), 20, "the workers ended after their main process")
    finally:
        job.kill_group()
    assert 0 < len(_episodes(out)) < 80


@pytest.mark.slow
def test_sigterm_to_the_evaluations_process_group_keeps_finished_episodes_and_resumes(tmp_path):
    """SIGTERM to the main process and its workers: it exits with 128 + 15, every finished
    episode stays, and the same command resumes from them to the end."""
    out = tmp_path / "eval"
    cmd = _eval_cmd(out, "--workers", "2", "--seeds", "6")
    job = _Job(cmd, tmp_path / "eval")
    try:
        _wait_until(lambda: _episodes(out), 120, "a first episode file", job)
        os.killpg(job.pid, signal.SIGTERM)
        status, _, err = job.wait(60)
        _wait_until(lambda: not _group(job.pid), 20, "every process of the group ended")
    finally:
        job.kill_group()
    assert status == 128 + signal.SIGTERM, err
    assert "rerun" in err and "Traceback" not in err, err
    kept = {p.name: p.stat().st_mtime_ns for p in _episodes(out)}
    assert 0 < len(kept) < 12
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    after = {p.name: p.stat().st_mtime_ns for p in _episodes(out)}
    assert len(after) == 12
    assert all(after[name] == stamp for name, stamp in kept.items()), "a finished episode was rerun"


@pytest.mark.slow
def test_a_run_whose_output_pipe_is_gone_still_saves_its_checkpoint(tmp_path, slow_checkpoints):
    """``dualarm-train ... | tee log`` and a Ctrl-C that ends ``tee`` too: the run's notes go to a
    closed pipe, and must not stop it from saving its checkpoint and exiting with 128 + signal."""
    run = tmp_path / "run"
    cmd = _train_cmd("DualArmTable-v0", "--timesteps", "1000000", "--hyperparams", str(slow_checkpoints),
                     "--run-dir", str(run))  # fmt: skip
    err_path = tmp_path / "train.err"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=err, start_new_session=True)
    try:
        _wait_until(lambda: _learning(run) or proc.poll() is not None, 120, "training started")
        proc.stdout.close()  # the reader is gone: every later write to stdout fails
        os.killpg(proc.pid, signal.SIGTERM)
        status = proc.wait(timeout=60)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)
    assert status == 128 + signal.SIGTERM, err_path.read_text()
    assert agents.load(training.latest_checkpoint(run)).num_timesteps > 0


# -- the pool itself -----------------------------------------------------------------------

_POOL_SCRIPT = """
import os, signal, sys, time
from dualarm_gym.evaluation.workers import worker_pool
signals = [getattr(signal, name) for name in sys.argv[1:]]
try:
    with worker_pool(2, "kept.") as pool:
        print(sorted(pool.imap_unordered(abs, [-1, -2])), flush=True)
        if os.environ.get("HOLD_LOCK") == "1":  # what an exception raised just after
            pool.executor.submit(time.sleep, 1)._condition.acquire()  # Condition.__enter__ leaves
        for signum in signals:
            os.kill(os.getpid(), signum)
        time.sleep(0.3)  # a handler that raised would end the block here
        print("the block went on to its next poll", flush=True)
        if os.environ.get("POLL_AGAIN", "1") == "1":
            for _ in pool.imap_unordered(abs, range(-4, 0)):
                print("a result after the signal", flush=True)
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(130)
"""


def _default_stop_signals() -> None:
    """The child's stop signals start at their default action, even where the tests run under
    ``nohup`` (whose ignored SIGHUP the child would inherit and, by design, keep ignoring)."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_DFL)


def _pool_script(*signals: str, **popen) -> subprocess.CompletedProcess:
    popen.setdefault("preexec_fn", _default_stop_signals)
    return subprocess.run([sys.executable, "-c", _POOL_SCRIPT, *signals], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, **popen)  # fmt: skip


@pytest.mark.parametrize(("name", "status"), [("SIGTERM", 143), ("SIGINT", 130), ("SIGHUP", 129)])
def test_a_stop_signal_in_the_pool_is_raised_at_its_next_poll_not_in_the_handler(name, status):
    """The handler only records the signal: an exception raised in it could land just after the
    main thread took one of the pool's locks, and the pool's manager thread would then wait for
    that lock forever (a hang at exit). The pool raises it where it waits, holding no lock."""
    done = _pool_script(name)
    assert done.returncode == status, done.stdout + done.stderr
    assert done.stdout.splitlines() == ["[1, 2]", "the block went on to its next poll"] + (
        ["KeyboardInterrupt"] if name == "SIGINT" else []
    ), done.stdout
    stopped = "Ctrl-C" if name == "SIGINT" else name
    assert f"{stopped}: stopped the workers. kept." in done.stderr and "Traceback" not in done.stderr


def test_a_stop_signal_after_the_last_result_still_stops_the_job():
    """No poll after the signal: leaving the pool's block raises it."""
    done = _pool_script("SIGTERM", env={**os.environ, "POLL_AGAIN": "0"})
    assert done.returncode == 143, done.stdout + done.stderr
    assert done.stdout.splitlines() == ["[1, 2]", "the block went on to its next poll"], done.stdout


def test_a_lock_left_taken_in_the_main_thread_does_not_hang_the_exit():
    """A future's condition left taken (as an exception from a caller's own signal handler can
    leave it): the pool's manager thread waits for it forever, and Python's exit would wait for
    that thread. The pool exits with the stop's status once the thread has had its time."""
    env = {**os.environ, "HOLD_LOCK": "1"}
    started = time.monotonic()
    done = _pool_script("SIGTERM", env=env)
    assert done.returncode == 143, done.stdout + done.stderr
    assert "manager thread did not end within 5 s; exiting without it" in done.stderr, done.stderr
    assert time.monotonic() - started < 30


def test_a_second_stop_signal_acts_at_once():
    """Two SIGTERMs: the second one takes Python's default action, as a stuck job needs."""
    done = _pool_script("SIGTERM", "SIGTERM")
    assert done.returncode == -signal.SIGTERM, done.stdout + done.stderr
    assert done.stdout.splitlines() == ["[1, 2]"], done.stdout


def test_a_signal_the_process_ignores_stays_ignored():
    """``nohup``: SIGHUP ignored from the start is not taken over by the pool."""
    done = _pool_script("SIGHUP", preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.splitlines()[-1] == "a result after the signal", done.stdout
