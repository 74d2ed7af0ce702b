"""Training entry point: argument errors, short runs, interruption and resume."""

from __future__ import annotations

import datetime
import io
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.console import stop_signals_recorded  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.storage import atomic_write_json  # noqa: E402
from dualarm_gym.train import train as train_cli  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _train(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "dualarm_gym.train.train", *args, "--no-progress"]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _cli_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        train_cli.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# -- argument errors -----------------------------------------------------------------------


def test_unknown_env_id_suggests_close_match(capsys):
    with pytest.raises(DualArmError, match=r"did you mean 'DualArmTable-v0'"):
        training.make_config("DualArmTabel-v0")
    err = _cli_error(capsys, ["DualArmTable-v1", "--timesteps", "10"])
    assert "unknown env id 'DualArmTable-v1'" in err and "did you mean 'DualArmTable-v0'" in err


@pytest.mark.parametrize("steps", ["-5", "0"])
def test_non_positive_timesteps_is_an_error(capsys, steps):
    err = _cli_error(capsys, ["DualArmTable-v0", "--timesteps", steps])
    assert f"timesteps must be a positive int, got {steps}" in err


def test_bad_env_kwarg_lists_choices(capsys):
    err = _cli_error(capsys, ["DualArmTable-v0", "--jacobian", "JRx", "--timesteps", "10"])
    assert "'JRx'" in err and "JR_prime" in err


def test_unknown_hyperparameter_is_an_error(tmp_path, fast_hyperparams):
    table = yaml.safe_load(fast_hyperparams.read_text())
    table["DualArmTable-v0"]["n_step"] = 64  # a typo must not be swallowed
    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump(table))
    with pytest.raises(DualArmError, match=r"unknown hyperparameter\(s\) \['n_step'\]"):
        training.make_config("DualArmTable-v0", hyperparams=bad)
    with pytest.raises(DualArmError, match="has no hyperparameters for 'DualArmCabinet-v0'"):
        training.make_config("DualArmCabinet-v0", hyperparams=fast_hyperparams)


def test_vec_env_choice_and_old_run_folders(capsys, fast_hyperparams):
    err = _cli_error(capsys, ["DualArmTable-v0", "--vec-env", "ray", "--timesteps", "10"])
    assert "invalid choice: 'ray'" in err
    with pytest.raises(DualArmError, match=r"unknown vec_env 'threads'; valid choices: \['batch', 'dummy'"):
        training.make_config("DualArmTable-v0", hyperparams=fast_hyperparams, vec_env="threads")
    with pytest.raises(DualArmError, match="n_threads must be an int >= 1, got 0"):
        training.make_config("DualArmTable-v0", hyperparams=fast_hyperparams, n_threads=0)
    config = training.make_config("DualArmTable-v0", hyperparams=fast_hyperparams)
    assert (config.vec_env, config.n_envs) == ("batch", config.ppo.n_envs)
    assert training.RunConfig.from_dict(config.to_dict()) == config
    # a config.json written before the batched env: it ran on SubprocVecEnv, one torch thread
    old = config.to_dict()
    del old["vec_env"], old["n_threads"], old["ppo"]["n_envs"], old["ppo"]["torch_threads"]
    old["n_envs"] = 2
    legacy = training.RunConfig.from_dict(old)
    assert (legacy.vec_env, legacy.ppo.n_envs, legacy.ppo.torch_threads) == ("subproc", 2, 1)


def test_resume_missing_run_folder(capsys, tmp_path):
    err = _cli_error(capsys, ["--resume", str(tmp_path / "nope")])
    assert "does not exist" in err
    (tmp_path / "empty").mkdir()
    with pytest.raises(DualArmError, match="has no config.json"):
        training.resume(tmp_path / "empty")


def test_resume_refuses_changed_settings(capsys, tmp_path):
    err = _cli_error(capsys, ["--resume", str(tmp_path), "--jacobian", "JR_prime"])
    assert "--resume continues" in err and "--jacobian" in err


def _fake_run(tmp_path, fast_hyperparams) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    config = training.make_config("DualArmTable-v0", timesteps=1024, hyperparams=fast_hyperparams)
    atomic_write_json(run / "config.json", config.to_dict())
    return run


def test_resume_without_checkpoint_starts_the_run_again(tmp_path, fast_hyperparams, capsys):
    run = _fake_run(tmp_path, fast_hyperparams)  # a run killed before its first checkpoint
    with pytest.raises(DualArmError, match="no checkpoint to resume from"):
        training.latest_checkpoint(run)
    result = training.resume(run, 256, progress=False)
    assert "training it again from step 0" in capsys.readouterr().out
    assert result.interrupted is None and result.num_timesteps == 256
    assert agents.load(run).num_timesteps == 256


@pytest.mark.parametrize("broken", ["vecnormalize.pkl", "model.zip"])
def test_resume_corrupt_checkpoint(tmp_path, fast_hyperparams, broken):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    run = _fake_run(tmp_path, fast_hyperparams)
    ckpt = run / "checkpoints" / "step_000000512"
    ckpt.mkdir(parents=True)
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("DualArmTable-v0", episode_seconds=1)]))
    (ckpt / "vecnormalize.pkl").write_bytes(pickle.dumps(vec))
    vec.close()
    (ckpt / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    (ckpt / "agent.json").write_text("{}")
    if broken == "vecnormalize.pkl":
        (ckpt / "vecnormalize.pkl").write_bytes(b"\x80\x04garbage")
    with pytest.raises(DualArmError, match=rf"step_000000512.* is corrupt: cannot (read|load) {broken}"):
        training.resume(run)


# -- runs ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_short_run_loads_and_resumes_to_total(tmp_path, fast_hyperparams):
    run = tmp_path / "run"
    args = ["DualArmTable-v0", "--jacobian", "JR_prime", "--seed", "3", "--n-envs", "1"]
    done = _train(*args, "--timesteps", "1024", "--hyperparams", str(fast_hyperparams), "--run-dir", str(run))
    assert done.returncode == 0, done.stderr
    for name in ("config.json", "command.txt", "model.zip", "vecnormalize.pkl", "agent.json"):
        assert (run / name).is_file(), name
    assert (run / "best" / "model.zip").is_file() and (run / "best" / "vecnormalize.pkl").is_file()
    assert list((run / "tb").iterdir()), "no TensorBoard log"
    config = json.loads((run / "config.json").read_text())
    assert config["env_kwargs"] == {
        "jacobian": "JR_prime",
        "gains": "paper",
        "control_hz": 125,
        "episode_seconds": 1,
        "reward_weights": {"force": 1.0, "motion": 4.0, "action": 0.01},
    }
    assert config["ppo"]["n_steps"] == 256 and config["seed"] == 3
    assert "--timesteps 1024" in (run / "command.txt").read_text()

    agent = agents.load(run)
    assert agent.env_id == "DualArmTable-v0" and agent.env_kwargs["jacobian"] == "JR_prime"
    assert agent.num_timesteps == 1024
    action, _ = agent.predict(agent.vec_normalize.observation_space.sample())
    assert action.shape == (6,)

    more = _train("--resume", str(run), "--timesteps", "2048")
    assert more.returncode == 0, more.stderr
    assert agents.load(run).num_timesteps >= 2048
    assert len((run / "command.txt").read_text().splitlines()) == 2
    sessions = json.loads((run / "config.json").read_text())["sessions"]
    assert [s["status"] for s in sessions] == ["done", "done"]
    assert sessions[1]["from_timesteps"] == 1024


class _FrozenClock(datetime.datetime):
    """``datetime.datetime`` whose ``now()`` is always the same second."""

    @classmethod
    def now(cls, tz=None):
        return cls(2024, 5, 1, 12, 0, 0)


def test_a_resume_started_in_the_same_second_keeps_the_previous_session(
    tmp_path, fast_hyperparams, monkeypatch
):
    """Sessions were told apart by their start time in whole seconds, so a resume started in the
    second its previous session started replaced that session's record."""
    monkeypatch.setattr(training, "datetime", types.SimpleNamespace(datetime=_FrozenClock))
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=fast_hyperparams)
    run = tmp_path / "run"
    training.train(config, run, progress=False, command="first")
    training.resume(run, 512, progress=False, command="second")
    sessions = json.loads((run / "config.json").read_text())["sessions"]
    assert [(s["command"], s["status"], s["from_timesteps"]) for s in sessions] == [
        ("first", "done", 0),
        ("second", "done", 256),
    ]
    assert sessions[0]["started"] == sessions[1]["started"]
    assert [s["session"] for s in sessions] == [1, 2]  # the id the record tells them apart by
    assert (run / "command.txt").read_text() == "first\nsecond\n"


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGHUP], ids=["SIGINT", "SIGHUP"])
def test_a_stop_signal_saves_checkpoint_and_resume_reaches_total(tmp_path, fast_hyperparams, signum):
    """Ctrl-C, and the hang-up of a closed terminal, save a checkpoint that resumes."""
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "dualarm_gym.train.train", "DualArmTable-v0", "--timesteps", "1000000",
           "--no-progress", "--hyperparams", str(fast_hyperparams), "--run-dir", str(run)]  # fmt: skip
    # the run's own disposition of the signal starts at the default, even where this test runs
    # under nohup (whose ignored SIGHUP the run would inherit and, by design, keep)
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signum, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 90
        while not training.checkpoint_dirs(run):
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.2)
        os.kill(proc.pid, signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and "--resume" in out
    assert out.count(f"{signal.Signals(signum).name}: saving a checkpoint after this step") == 1, out
    assert not (run / "model.zip").exists(), "an interrupted run must not look finished"
    latest = training.latest_checkpoint(run)
    stopped_at = agents.load(latest).num_timesteps
    assert stopped_at >= 512 and latest.name == f"step_{stopped_at:09d}"
    assert json.loads((run / "config.json").read_text())["sessions"][-1]["status"] == (
        f"interrupted ({signal.Signals(signum).name})"
    )

    target = stopped_at + 300
    more = _train("--resume", str(run), "--timesteps", str(target))
    assert more.returncode == 0, more.stderr
    assert agents.load(run).num_timesteps >= target


@pytest.mark.slow
def test_resume_past_a_damaged_best_agent_json_names_it_and_goes_on(tmp_path, fast_hyperparams):
    config = training.make_config("DualArmTable-v0", timesteps=512, hyperparams=fast_hyperparams)
    run = tmp_path / "run"
    training.train(config, run, progress=False)
    meta = run / "best" / "agent.json"
    assert meta.is_file()
    meta.write_text('{"eval_mean_reward": ')  # cut short
    with pytest.warns(RuntimeWarning, match=r"best/agent.json.*(damaged|cannot)"):
        result = training.resume(run, 1024, progress=False)
    assert result.num_timesteps >= 1024
    assert "eval_mean_reward" in json.loads(meta.read_text())  # the next best replaced it


class _OneWriterStream(io.StringIO):
    """A stream that fails, as Python's buffered writers do, when a write starts inside another
    (a signal handler's print landing in the main thread's), and that sends this process SIGTERM
    from inside its first write."""

    def __init__(self):
        super().__init__()
        self.writing = self.signalled = False

    def write(self, text):
        if self.writing:
            raise RuntimeError("reentrant call inside the stream")
        self.writing = True
        try:
            if not self.signalled:
                self.signalled = True
                signal.raise_signal(signal.SIGTERM)  # its handler runs here, inside this write
            return super().write(text)
        finally:
            self.writing = False


def test_a_stop_signal_inside_a_print_stops_the_run_and_says_so_once(tmp_path, fast_hyperparams, monkeypatch):
    """The user's path, in this process: a SIGTERM that arrives while the run is printing (its
    progress bar) is recorded by the handler, which prints nothing; the run then saves a checkpoint,
    says why once, and returns interrupted, rather than fail with ``reentrant call``."""
    stream = _OneWriterStream()
    monkeypatch.setattr(sys, "stdout", stream)
    monkeypatch.setattr(sys, "stderr", stream)
    config = training.make_config("DualArmTable-v0", timesteps=4096, hyperparams=fast_hyperparams)
    result = training.train(config, tmp_path / "run", progress=True)
    assert stream.signalled
    assert result.interrupted == signal.SIGTERM and result.num_timesteps < 4096
    assert stream.getvalue().count("SIGTERM: saving a checkpoint after this step") == 1
    assert training.latest_checkpoint(tmp_path / "run") is not None


def test_a_run_started_under_nohup_keeps_ignoring_sighup():
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with stop_signals_recorded():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL  # the others are caught
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
