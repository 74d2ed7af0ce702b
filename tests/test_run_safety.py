"""Nothing lost, nothing wrong in silence (issue 31, items 3 and 5), on the user's path: no job
deletes a run folder another holds, a crashed session is marked so, a full disk or a read-only
run folder is a named error, a resumed run keeps its best; the smaller inputs of the robot
registry, the vector env, ``dualarm-info`` and the F/T tare, each refused with a named error."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from dualarm_gym.agents import sweep, training  # noqa: E402
from dualarm_gym.errors import DualArmError, FolderInUse  # noqa: E402
from dualarm_gym.storage import atomic_write_json  # noqa: E402
from dualarm_gym.train import sweep as sweep_cli  # noqa: E402
from dualarm_gym.train import train as train_cli  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

# Another process holding a folder's lock (argv: folder, lock file, what) until its stdin closes:
# a live session, as far as every other job can tell (the kernel's flock is the only sign).
_HOLD = """
import sys
from pathlib import Path
from dualarm_gym.storage import folder_lock
with folder_lock(Path(sys.argv[1]), sys.argv[2], sys.argv[3]):
    print("held", flush=True)
    sys.stdin.read()
"""


class _Holder:
    def __init__(self, folder: Path, lock: str, what: str):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _HOLD, str(folder), lock, what],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.proc.stdout is not None and self.proc.stdout.readline() == "held\n"
        self.pid = self.proc.pid

    def crash(self) -> None:
        """Ends as a killed session does: no chance to record anything."""
        self.proc.kill()
        self.proc.wait(timeout=30)


@pytest.fixture
def holders():
    started: list[_Holder] = []
    yield lambda *args: started.append(_Holder(*args)) or started[-1]
    for h in started:
        if h.proc.poll() is None:
            h.crash()


def _cli_error(capsys, main, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _sessions(run: Path) -> list[dict]:
    return json.loads((run / training.CONFIG_FILE).read_text())["sessions"]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# -- D11: no job deletes what another holds ----------------------------------------------------


def test_a_live_session_before_its_first_checkpoint_is_neither_deleted_nor_clobbered(
    tmp_path, tiny_hyperparams, holders, capsys
):
    """A trial folder that a live trainer holds, with its config and TensorBoard log but no
    checkpoint yet: a sweep's trial and a plain ``dualarm-train`` into it are refused, naming
    the trainer's pid, and touch nothing. Once the trainer is gone (killed: its session still
    says "running"), the next look marks the session "crashed", and the sweep cleans the folder
    and trains it."""
    [trial] = sweep.trials("DualArmTable-v0", tmp_path / "sweep", timesteps=256, hyperparams=tiny_hyperparams)
    run = trial.run_dir
    (run / "tb" / "PPO_1").mkdir(parents=True)
    (run / "tb" / "PPO_1" / "events.out.tfevents.1").write_bytes(b"live")
    (run / training.COMMAND_FILE).write_text("dualarm-train (the live one)\n")
    session = {"session": 1, "status": "running", "from_timesteps": 0, "started": "2024-05-01T12:00:00"}
    atomic_write_json(run / training.CONFIG_FILE, {**trial.config.to_dict(), "sessions": [session]})
    live = holders(run, training.RUN_LOCK_FILE, "training session")
    before = _files(run)

    with pytest.raises(FolderInUse, match=rf"in use by another training session \(pid {live.pid} "):
        sweep.run_trial(trial.config, run)
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "256",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    err = _cli_error(capsys, train_cli.main, argv)
    assert f"in use by another training session (pid {live.pid} " in err, err
    assert _files(run) == before and live.proc.poll() is None

    live.crash()
    err = _cli_error(capsys, train_cli.main, argv)
    assert "already holds a run" in err and "crashed" in err and f"--resume {run}" in err, err
    assert [s["status"] for s in _sessions(run)] == ["crashed"]
    result = sweep.run_trial(trial.config, run)
    assert result["status"] == "done" and result["num_timesteps"] >= 256
    assert [s["status"] for s in _sessions(run)] == ["done"]
    assert not (run / "tb" / "PPO_1" / "events.out.tfevents.1").exists()


def test_a_second_sweep_on_a_root_in_use_is_refused_before_it_starts(
    tmp_path, tiny_hyperparams, holders, capsys, monkeypatch
):
    """Tune's state and sweep.json under a root are one sweep's: a second one on the same root
    is refused, naming the first's pid, before Ray or any trial starts."""
    root = tmp_path / "sweep"
    first = holders(root, sweep.SWEEP_LOCK_FILE, "sweep")
    started = []
    monkeypatch.setattr(sweep, "_sweep", lambda *a: started.append(a) or [])
    argv = ["DualArmTable-v0", "--seeds", "0", "--root", str(root), "--timesteps", "256",
            "--hyperparams", str(tiny_hyperparams), "--cpus-per-trial", "1"]  # fmt: skip
    err = _cli_error(capsys, sweep_cli.main, argv)
    assert f"in use by another sweep (pid {first.pid} " in err, err
    assert not started
    first.crash()
    assert sweep_cli.main(argv) == 0 and len(started) == 1  # a dead sweep holds nothing


# -- a full disk, a read-only run folder ---------------------------------------------------------


def _refuse_writes(monkeypatch, under: Path, code: int) -> None:
    """Every file or folder made below ``under`` fails as the system fails it with ``code``."""
    prefix = os.path.join(os.path.abspath(under), "")
    real_open, real_mkdir = os.open, os.mkdir

    def refused(path) -> bool:
        return os.path.join(os.path.abspath(os.fsdecode(path)), "").startswith(prefix)

    def fake_open(path, flags, *args, **kwargs):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and refused(path):
            raise OSError(code, os.strerror(code), os.fsdecode(path))
        return real_open(path, flags, *args, **kwargs)

    def fake_mkdir(path, *args, **kwargs):
        if refused(path):
            raise OSError(code, os.strerror(code), os.fsdecode(path))
        return real_mkdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)


def test_a_full_disk_is_a_named_error_the_session_is_failed_and_resume_works(
    tmp_path, tiny_hyperparams, monkeypatch, capsys
):
    """The disk fills up at the first checkpoint: ``dualarm-train`` exits 2 naming the folder and
    the system's error (no OSError traceback), the session is recorded "failed", not "running",
    and ``--resume`` trains the run once there is space again."""
    run = tmp_path / "run"
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "512",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    with monkeypatch.context() as m:
        _refuse_writes(m, run / "checkpoints", errno.ENOSPC)
        err = _cli_error(capsys, train_cli.main, argv)
    assert f"cannot write the run folder {str(run)!r}: No space left on device" in err, err
    assert f"--resume {run}" in err
    [failed] = _sessions(run)
    assert failed["status"].startswith("failed (OSError: [Errno 28]"), failed
    assert train_cli.main(["--resume", str(run), "--no-progress"]) == 0
    assert [s["status"] for s in _sessions(run)] == [failed["status"], "done"]
    assert training.checkpoint_dirs(run) and (run / "model.zip").is_file()


def test_a_read_only_run_dir_is_a_named_error(tmp_path, tiny_hyperparams, monkeypatch, capsys):
    shelf = tmp_path / "read_only"
    shelf.mkdir()
    _refuse_writes(monkeypatch, shelf, errno.EROFS)
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "256",
            "--run-dir", str(shelf / "run"), "--no-progress"]  # fmt: skip
    err = _cli_error(capsys, train_cli.main, argv)
    assert f"cannot write the run folder {str(shelf / 'run')!r}: Read-only file system" in err, err


# -- a resumed run keeps its best ----------------------------------------------------------------


def test_a_resumed_run_keeps_its_best_against_worse_evaluations(tmp_path, tiny_hyperparams, monkeypatch):
    """Evaluations score -12 then -10 (best/ replaced by the better), then, in the resumed
    session, -15 and -11: worse than the best so far, so best/ is the first session's."""
    import stable_baselines3.common.callbacks as callbacks

    scores = [-12.0, -10.0, -15.0, -11.0]
    calls = []

    def scripted(model, env, n_eval_episodes, **kwargs):
        calls.append(int(model.num_timesteps))
        score = scores[len(calls) - 1] if len(calls) <= len(scores) else -1e9
        return [score] * n_eval_episodes, [1] * n_eval_episodes

    monkeypatch.setattr(callbacks, "evaluate_policy", scripted)
    every = tmp_path / "ppo_eval.yml"
    every.write_text(tiny_hyperparams.read_text().replace("eval_every: 1000000", "eval_every: 128"))
    run = tmp_path / "run"
    argv = ["DualArmTable-v0", "--hyperparams", str(every), "--timesteps", "256", "--run-dir", str(run),
            "--no-progress"]  # fmt: skip
    assert train_cli.main(argv) == 0
    assert len(calls) == 2
    best = _files(run / "best")
    assert json.loads(best["agent.json"])["eval_mean_reward"] == -10.0
    assert train_cli.main(["--resume", str(run), "--timesteps", "512", "--no-progress"]) == 0
    assert len(calls) == 4  # both of the resumed session's evaluations ran
    assert _files(run / "best") == best
