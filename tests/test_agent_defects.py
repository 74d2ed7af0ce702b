"""Loading agents and starting training from files that are not what they should be: each error
is a DualArmError naming the file and what was expected; evaluation caches follow the files'
content; training records the threads it uses and removes its own stale temporary files."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import (
    constant,  # noqa: E402
    training,  # noqa: E402
)
from dualarm_gym.cli import evaluate as cli  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation import runner  # noqa: E402
from dualarm_gym.storage import atomic_write_json  # noqa: E402
from dualarm_gym.train import train as train_cli  # noqa: E402

PRETRAINED = agents.PRETRAINED_DIR


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@pytest.fixture
def agent_copy(tmp_path) -> Path:
    folder = tmp_path / "agent"
    shutil.copytree(PRETRAINED / "table_JR", folder)
    return folder


def _train_cli_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        train_cli.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def _constant_doc(**changes) -> dict:
    doc = {"env_id": "DualArmTable-v0", "env_kwargs": {"episode_seconds": 1}, "constant_action": [0.0] * 6}
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


# -- agents.load: the model and normaliser against the env of agent.json ---------------------


def test_load_refuses_a_normaliser_of_another_observation_shape(agent_copy):
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("DualArmMobileTable-v0", episode_seconds=1)]))
    (agent_copy / "vecnormalize.pkl").write_bytes(pickle.dumps(vec))
    vec.close()
    with pytest.raises(DualArmError) as exc:
        agents.load(agent_copy)
    message = str(exc.value)
    assert str(agent_copy / "vecnormalize.pkl") in message
    assert "(62,)" in message and "(50,)" in message


@pytest.mark.parametrize(
    "env_id, env_kwargs, space, shapes",
    [
        ("DualArmMobileTable-v0", {}, "observation", ("(50,)", "(62,)")),
        ("DualArmTable-v0", {"action_mode": "impedance"}, "action", ("(6,)", "(19,)")),
    ],
    ids=["obs", "action"],
)
def test_load_refuses_a_model_of_another_env_than_agent_json_records(
    agent_copy, env_id, env_kwargs, space, shapes
):
    meta_path = agent_copy / "agent.json"
    meta = json.loads(meta_path.read_text())
    meta["env_id"] = env_id
    meta["env_kwargs"].update(env_kwargs)
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DualArmError) as exc:
        agents.load(agent_copy)
    message = str(exc.value)
    assert str(agent_copy / "model.zip") in message and space in message
    assert all(s in message for s in shapes), message


def test_load_refuses_agent_json_of_an_env_that_cannot_be_made(agent_copy):
    meta_path = agent_copy / "agent.json"
    meta = json.loads(meta_path.read_text())
    meta["env_id"] = "DualArmTabel-v0"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DualArmError, match=r"agent\.json") as exc:
        agents.load(agent_copy)
    assert "DualArmTabel-v0" in str(exc.value)


# -- a constant residual file (dualarm-eval --agent FILE.json) --------------------------------


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"{not json", "JSON"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)), "UTF-8"),
        (b"[1, 2, 3]", "object"),
        (json.dumps(_constant_doc(env_id=None)).encode(), "env_id"),
        (json.dumps(_constant_doc(env_kwargs=[1])).encode(), "env_kwargs"),
        (json.dumps(_constant_doc(constant_action="abc")).encode(), "constant_action"),
        (json.dumps(_constant_doc(constant_action=[0, "x", 0, 0, 0, 0])).encode(), "constant_action"),
        (json.dumps(_constant_doc(constant_action=[0.0] * 3)).encode(), "(6,)"),
        (json.dumps(_constant_doc(constant_action=None, actions_by_seed=[1])).encode(), "actions_by_seed"),
        (
            json.dumps(_constant_doc(constant_action=None, actions_by_seed={"a": [0.0] * 6})).encode(),
            "actions_by_seed",
        ),
        (json.dumps(_constant_doc(env_id="DualArmTabel-v0")).encode(), "DualArmTabel-v0"),
    ],
    ids=[
        "not-json",
        "binary",
        "list",
        "no-env_id",
        "env_kwargs-list",
        "action-text",
        "action-mixed",
        "action-length",
        "by-seed-list",
        "by-seed-key",
        "unknown-env",
    ],  # fmt: skip
)
def test_a_malformed_constant_file_is_an_error_naming_it(tmp_path, content, expected):
    path = tmp_path / "constant.json"
    path.write_bytes(content)
    with pytest.raises(DualArmError) as exc:
        constant.load_constant(path)
    message = str(exc.value)
    assert str(path) in message and expected in message, message


def test_dualarm_eval_with_a_binary_agent_json_exits_2_naming_it(tmp_path, capsys):
    path = tmp_path / "constant.json"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(SystemExit) as exc:
        cli.main(["--agent", str(path), "--seeds", "1", "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert str(path) in capsys.readouterr().err


# -- predict on the observation of another env -------------------------------------------------


def test_a_policy_run_on_another_env_names_itself_and_the_shapes():
    agent = agents.load(PRETRAINED / "table_JR")
    env = gym.make("DualArmMobileTable-v0", episode_seconds=0.1)
    with pytest.raises(DualArmError) as exc:
        runner.run_episode(agent, env, 0)
    env.close()
    message = str(exc.value)
    assert str(PRETRAINED / "table_JR") in message
    assert "(62,)" in message and "50" in message


def test_a_constant_run_on_another_env_names_its_file_and_the_shapes(tmp_path):
    path = tmp_path / "constant.json"
    path.write_text(json.dumps(_constant_doc()))
    agent, _, _ = constant.load_constant(path)
    with pytest.raises(DualArmError) as exc:
        agent.predict(np.zeros(62))
    message = str(exc.value)
    assert str(path) in message and "(62,)" in message and "50" in message
    action, _ = agent.predict(np.zeros(50))
    assert action.shape == (6,)


# -- dualarm-train: the run folder and the hyperparameter file ---------------------------------


def _analytic_results_folder(folder: Path) -> Path:
    """What ``dualarm-eval`` (the J_R/J'_R comparison) leaves in its output folder."""
    (folder / "episodes").mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"tasks": ["table"], "seeds": [0], "duration": 2.0}))
    (folder / "summary.csv").write_text("case,force_rmse\n")
    return folder


def _agent_results_folder(folder: Path) -> Path:
    """What ``dualarm-eval --agent`` leaves in its output folder: no config.json."""
    (folder / "episodes").mkdir(parents=True)
    for name in ("summary.csv", "report.json", "table.md"):
        (folder / name).write_text("{}")
    return folder


@pytest.mark.parametrize(
    "results", [_analytic_results_folder, _agent_results_folder], ids=["eval", "agent-eval"]
)
def test_train_into_an_evaluation_folder_says_it_is_no_run_folder(
    tmp_path, capsys, monkeypatch, fast_hyperparams, results
):
    def no_training(*args, **kwargs):
        raise AssertionError("training started in an evaluation results folder")

    monkeypatch.setattr(training, "_new_model", no_training)
    folder = results(tmp_path / "results")
    argv = ["DualArmTable-v0", "--timesteps", "256", "--hyperparams", str(fast_hyperparams)]
    err = _train_cli_error(capsys, [*argv, "--run-dir", str(folder), "--no-progress"])
    error = err.split("error: ", 1)[1]  # past the usage lines, which list --resume
    assert "not a training run folder" in error and str(folder) in error and "--resume" not in error, err
    err = _train_cli_error(capsys, ["--resume", str(folder), "--no-progress"])
    assert "not a training run folder" in err and str(folder) in err, err


@pytest.mark.parametrize(
    "content",
    [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)), np.random.default_rng(0).bytes(512)],
    ids=["png", "random"],
)
def test_a_binary_hyperparameter_file_is_an_error_naming_it(tmp_path, capsys, content):
    path = tmp_path / "ppo.yml"
    path.write_bytes(content)
    with pytest.raises(DualArmError, match="YAML") as exc:
        training.load_hyperparams("DualArmTable-v0", path)
    assert str(path) in str(exc.value)
    err = _train_cli_error(capsys, ["DualArmTable-v0", "--hyperparams", str(path), "--no-progress"])
    assert str(path) in err


# -- dualarm-train: threads --------------------------------------------------------------------


def test_make_config_caps_threads_at_the_cpus_and_envs_and_warns(fast_hyperparams):
    used = min(_usable_cpus(), 2)
    with pytest.warns(UserWarning, match=rf"n_threads=1000 exceeds .*; using n_threads={used}"):
        config = training.make_config(
            "DualArmTable-v0", n_envs=2, n_threads=1000, hyperparams=fast_hyperparams
        )
    assert config.n_threads == used and config.to_dict()["n_threads"] == used
    with pytest.warns(UserWarning, match=r"n_threads=2 exceeds n_envs=1.*; using n_threads=1"):
        config = training.make_config("DualArmTable-v0", n_envs=1, n_threads=2, hyperparams=fast_hyperparams)
    assert config.n_threads == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert (
            training.make_config("DualArmTable-v0", n_threads=1, hyperparams=fast_hyperparams).n_threads == 1
        )
        assert training.make_config("DualArmTable-v0", hyperparams=fast_hyperparams).n_threads is None


def test_train_cli_threads_64_records_the_threads_used(tmp_path, monkeypatch, fast_hyperparams):
    seen = []

    def record(config, run_dir, **kwargs):
        seen.append(config)
        return training.TrainResult(Path(run_dir), 0, None, 0.0, 0.0)

    monkeypatch.setattr(training, "train", record)
    argv = ["DualArmTable-v0", "--threads", "64", "--n-envs", "2", "--hyperparams", str(fast_hyperparams)]
    with pytest.warns(UserWarning, match="n_threads=64 exceeds"):
        assert train_cli.main([*argv, "--run-dir", str(tmp_path / "run"), "--no-progress"]) == 0
    assert seen[0].n_threads == min(_usable_cpus(), 2)


def _fake_run(tmp_path, fast_hyperparams, **changes) -> Path:
    """A run killed before its first checkpoint (its config.json written as given)."""
    import dataclasses

    run = tmp_path / "run"
    run.mkdir()
    config = training.make_config("DualArmTable-v0", timesteps=1024, hyperparams=fast_hyperparams)
    atomic_write_json(run / "config.json", dataclasses.replace(config, **changes).to_dict())
    return run


def test_resume_caps_recorded_threads_and_records_the_threads_used(tmp_path, fast_hyperparams):
    run = _fake_run(tmp_path, fast_hyperparams, n_threads=1000)
    with pytest.warns(UserWarning, match=r"n_threads=1000 exceeds n_envs=1.*; using n_threads=1"):
        training.resume(run, 256, progress=False)
    assert json.loads((run / "config.json").read_text())["n_threads"] == 1


# -- dualarm-train: temporary files of a killed run --------------------------------------------


def test_resume_removes_the_stale_temporary_files_of_a_killed_session(tmp_path, fast_hyperparams):
    run = _fake_run(tmp_path, fast_hyperparams)
    stale_files = [run / ".model.zip.k1l2e3.tmp", run / ".config.json.a8b9c0.tmp", run / ".agent.json.x.tmp"]
    stale_dirs = [run / ".best.q9w8e7.tmp", run / "checkpoints" / ".step_000000256.z1x2c3.tmp"]
    for d in stale_dirs:
        d.mkdir(parents=True)
        (d / "model.zip").write_bytes(b"PK half a model")
        (d / ".vecnormalize.pkl.r5t6.tmp").write_bytes(b"half")
    for f in stale_files:
        f.write_bytes(b"half a file")
    foreign = [run / ".notes.tmp", run / "checkpoints" / "notes.tmp"]
    for f in foreign:
        f.write_text("not the run's")
    training.resume(run, 256, progress=False)
    left = [p for p in stale_files + stale_dirs if p.exists()]
    assert not left, left
    assert all(f.is_file() for f in foreign)
    assert agents.load(run).num_timesteps == 256


# -- dualarm-eval: the agent cache follows the files' content ---------------------------------


def test_load_agent_reloads_a_policy_whose_files_changed(agent_copy):
    first = runner.load_agent(str(agent_copy))
    assert first.env_kwargs["jacobian"] == "JR"
    assert runner.load_agent(str(agent_copy)) is first  # unchanged files: the cached agent
    for f in (PRETRAINED / "table_JR_prime").iterdir():
        shutil.copy(f, agent_copy / f.name)
    second = runner.load_agent(str(agent_copy))
    assert second.env_kwargs["jacobian"] == "JR_prime"
    assert runner.load_agent(str(agent_copy)) is second


def test_load_agent_reloads_a_constant_whose_file_changed(tmp_path):
    path = tmp_path / "constant.json"
    path.write_text(json.dumps(_constant_doc(constant_action=[0.1] * 6)))
    np.testing.assert_allclose(runner.load_agent(str(path)).action, [0.1] * 6)
    stat = path.stat()
    path.write_text(json.dumps(_constant_doc(constant_action=[0.2] * 6)))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # same size and mtime: content decides
    np.testing.assert_allclose(runner.load_agent(str(path)).action, [0.2] * 6)


def test_a_run_whose_seeds_reach_the_evaluation_seeds_is_warned():
    """Training seeds its envs with ``seed + rank``; a run of seed 999 with 2 envs would train on
    seed 1000, the first one ``dualarm-eval --agent`` and ``--heldout`` score."""
    from dualarm_gym.agents import training

    config = training.make_config("DualArmTable-v0", seed=999, n_envs=2)
    with pytest.warns(UserWarning, match=r"trains on seeds 999-1000, which the evaluation scores"):
        with pytest.raises(OSError):  # stop right after the check: an unwritable run folder
            training.train(config, "/proc/no_such_run_dir", progress=False)


def test_a_saved_agent_folder_follows_the_umask(tmp_path, monkeypatch):
    """An agent folder is built aside in a ``mkdtemp`` folder (mode 0700) and renamed into place;
    it must end as ``mkdir`` would make it, so that colleagues can read a shared one."""
    from dualarm_gym.agents import agent_files

    # the folder's mode is the question here, not the files' contents
    def write_meta(folder, model, vec_normalize, meta):
        atomic_write_json(folder / "agent.json", meta)

    monkeypatch.setattr(agent_files, "write_agent_files", write_meta)
    old = os.umask(0o022)
    try:
        agent_files.write_agent_folder(tmp_path / "agent", None, None, {"env_id": "x"})
    finally:
        os.umask(old)
    assert (tmp_path / "agent").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "agent" / "agent.json").stat().st_mode & 0o777 == 0o644
