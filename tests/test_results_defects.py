"""What a careless or hostile user does to a results folder, and what the evaluation must do then:
never overwrite a file it did not write, never count one seed's episode as another's, refuse
arguments outside their range with a message, write files that colleagues can read, and clean up
after a killed write; and a sweep given a larger budget trains on to it."""

from __future__ import annotations

import dataclasses
import json
import os
import pkgutil
import re
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from dualarm_gym import envs_assets, storage
from dualarm_gym.cli import evaluate as cli
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import runner, store
from dualarm_gym.experiments import ablation, comparison, heldout
from dualarm_gym.experiments import agents as agent_comparison

PRETRAINED = Path(__file__).resolve().parent.parent / "agents" / "pretrained"
TINY = dict(
    tasks=("table",), jacobians=("JR",), rates=(250,), gains=("paper",), seeds=(0, 1), duration=1.2,
    progress=False, workers=1,
)  # fmt: skip
CLI = ["--tasks", "table", "--jacobians", "JR", "--rates", "250", "--gains", "paper", "--seeds", "1",
       "--episode-seconds", "1.2", "--workers", "1"]  # fmt: skip
AGENT_CLI = ["--agent", str(PRETRAINED / "table_JR"), "--seeds", "1", "--episode-seconds", "1.2",
             "--workers", "1"]  # fmt: skip
EPISODE = "table_paper_JR_250hz_s{}.npz"


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _training_run_folder(path: Path) -> Path:
    """A folder as ``dualarm-train`` leaves it (the evaluation must not touch any of it)."""
    path.mkdir(parents=True)
    config = {"env_id": "DualArmTable-v0", "n_envs": 8, "seed": 0, "total_timesteps": 400_000,
              "sessions": [{"status": "done", "to_timesteps": 400_000}]}  # fmt: skip
    (path / "config.json").write_text(json.dumps(config))
    (path / "command.txt").write_text("dualarm-train DualArmTable-v0\n")
    (path / "model.zip").write_bytes(b"PK\x03\x04 a model")
    (path / "checkpoints" / "step_400000").mkdir(parents=True)
    (path / "checkpoints" / "step_400000" / "model.zip").write_bytes(b"PK\x03\x04 a checkpoint")
    return path


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    return capsys.readouterr().err


# -- D1: --out never overwrites a file it did not write ---------------------------------------


@pytest.mark.parametrize("mode", ["comparison", "agent", "ablation", "heldout"])
def test_an_evaluation_into_a_training_run_folder_is_refused_and_leaves_it_as_it_was(tmp_path, capsys, mode):
    run = _training_run_folder(tmp_path / "run")
    before = _snapshot(run)
    argv = {
        "comparison": CLI,
        "agent": AGENT_CLI,
        "ablation": ["--ablation", "--seeds", "1", "--episode-seconds", "1.2", "--workers", "1"],
        "heldout": ["--heldout", "--seeds", "2", "--tasks", "table", "--workers", "1"],
    }[mode]
    err = _refused([*argv, "--out", str(run)], capsys)
    assert str(run) in err and "config.json" in err and "empty or new folder" in err, err
    assert _snapshot(run) == before  # byte for byte, and nothing added


def test_a_users_own_files_in_out_survive(tmp_path, capsys, monkeypatch):
    """``--out .`` in a folder of one's own: the user's summary.csv is not replaced."""
    monkeypatch.chdir(tmp_path)
    Path("summary.csv").write_text("my,own\n1,2\n")
    Path("notes.md").write_text("# my notes\n")
    before = _snapshot(tmp_path)
    err = _refused([*CLI, "--out", "."], capsys)
    assert "summary.csv" in err and "notes.md" in err and "empty or new folder" in err, err
    assert _snapshot(tmp_path) == before


def test_a_comparison_into_an_agent_results_folder_is_refused_and_each_kind_resumes(tmp_path, capsys):
    out = tmp_path / "agent_eval"
    assert cli.main([*AGENT_CLI, "--out", str(out)]) == 0
    capsys.readouterr()
    before = _snapshot(out)
    err = _refused([*CLI, "--out", str(out)], capsys)
    assert str(out) in err and "agent_eval" in err, err
    assert _snapshot(out) == before
    # an agent evaluation again resumes: no episode is computed again, the report is the same
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    assert cli.main([*AGENT_CLI, "--out", str(out)]) == 0
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    assert json.loads((out / "report.json").read_text()) == json.loads(before["report.json"])
    # and the other way round: an agent evaluation into a comparison's folder
    other = tmp_path / "eval"
    assert cli.main([*CLI, "--out", str(other)]) == 0
    capsys.readouterr()
    err = _refused([*AGENT_CLI, "--out", str(other)], capsys)
    assert str(other) in err and "eval" in err, err


def test_a_results_folder_without_a_manifest_is_refused_with_what_to_do(tmp_path, capsys):
    """A folder an evaluation wrote that has no manifest (its lock file says so) is not taken for
    this kind's: its summaries would be replaced. The message says what to do."""
    out = tmp_path / "older"
    (out / "episodes").mkdir(parents=True)
    (out / store.LOCK_FILE).write_text("")
    (out / "summary.csv").write_text("case\n")
    (out / "episodes" / EPISODE.format(0)).write_bytes(b"an episode")
    err = _refused([*CLI, "--out", str(out)], capsys)
    assert "summary.csv" in err and EPISODE.format(0) not in err and "delete it" in err, err


def test_heldout_takes_no_settle_seconds(capsys):
    err = _refused(["--heldout", "--settle-seconds", "2"], capsys)
    assert "--settle-seconds" in err and "2" in err, err


def test_heldout_takes_no_episode_seconds(capsys):
    """The held-out rows run their policies' own episode length; a given one was ignored."""
    err = _refused(["--heldout", "--episode-seconds", "3"], capsys)
    assert "--episode-seconds" in err and "3" in err, err


def test_a_same_kind_rerun_resumes(tmp_path):
    out = tmp_path / "out"
    first = comparison.evaluate(out, **TINY)
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    again = comparison.evaluate(out, **TINY)
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    assert again["cases"] == first["cases"]
    # a comparison of other cases into the same folder is the same kind: it goes on
    comparison.evaluate(out, **{**TINY, "jacobians": ("JR_prime",)})


def test_an_ablation_into_a_folder_of_other_files_is_refused(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "ablation.md").write_text("my own table\n")
    before = _snapshot(out)
    with pytest.raises(DualArmError, match=r"ablation\.md.*empty or new folder"):
        ablation.run(out, seeds=(0,), duration=1.2, workers=1, progress=False, rows=[0])
    assert _snapshot(out) == before


def test_a_heldout_comparison_into_a_folder_of_other_files_is_refused(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "table.md").write_text("my own table\n")
    before = _snapshot(out)
    env = {**heldout.HELDOUT_ENV, "episode_seconds": 1.2}
    (tmp_path / "rows").mkdir()  # no policies: the analytic rows alone
    with pytest.raises(DualArmError, match=r"table\.md.*empty or new folder"):
        heldout.heldout(out, tmp_path / "rows", [1000, 1001], ["table"], workers=1, n_resamples=50, env=env)
    assert _snapshot(out) == before


# -- D6: --settle-seconds ---------------------------------------------------------------------


@pytest.mark.parametrize("value", ["nan", "-1", "inf", "1.2", "5"])
def test_settle_seconds_outside_its_range_is_an_error(tmp_path, capsys, value):
    out = tmp_path / "out"
    err = _refused([*CLI, "--settle-seconds", value, "--out", str(out)], capsys)
    assert "--settle-seconds" in err and value in err, err
    assert ">= 0" in err and "shorter than the episode" in err, err
    assert not out.exists()


@pytest.mark.parametrize("value", ["nan", "-1", "5"])
def test_settle_seconds_outside_its_range_is_an_error_with_agents(tmp_path, capsys, value):
    out = tmp_path / "out"
    err = _refused([*AGENT_CLI, "--settle-seconds", value, "--out", str(out)], capsys)
    assert "--settle-seconds" in err and value in err and "shorter than the episode" in err, err
    assert not out.exists()


# -- D7: an episode file records its seed and contender ---------------------------------------


def test_an_episode_file_copied_over_another_seeds_is_named_and_computed_again(tmp_path):
    out = tmp_path / "out"
    first = comparison.evaluate(out, **TINY)
    s0, s1 = (out / "episodes" / EPISODE.format(s) for s in (0, 1))
    shutil.copyfile(s0, s1)
    case = comparison.Case("table", "JR", 250, "paper")
    with pytest.raises(DualArmError, match=rf"{s1.name}.*seed 0.*not.*seed 1.*rerun"):
        comparison.summarize(out, [case], (0, 1), 1.2)
    with pytest.warns(RuntimeWarning, match=rf"{s1.name}.*seed 0.*again"):
        again = comparison.evaluate(out, **TINY)
    assert again["cases"] == first["cases"]
    with np.load(s1) as z:
        assert int(z["seed"]) == 1 and str(z["contender"]) == "table_paper_JR_250hz"


def test_an_episode_file_copied_over_another_contenders_is_named_and_computed_again(tmp_path):
    """The twin of the seed's case: one constant residual scored under two names has one
    fingerprint (the same env settings and action), so only the contender its file records tells
    the copy apart. (The agent table makes one row of one agent given twice: the two names are
    given to the runner here.)"""
    doc = {"env_id": "DualArmTable-v0", "env_kwargs": {"episode_seconds": 1.2}, "constant_action": [0.1] * 6}
    path = tmp_path / "a.json"
    path.write_text(json.dumps(doc))
    (group,) = agent_comparison.agent_contenders([path, path])
    a = group[2]
    b = dataclasses.replace(a, name=a.name + "_twin", label=a.label + " twin")
    assert runner.contender_settings(a) == runner.contender_settings(b) and a.name != b.name
    out = tmp_path / "out"
    runner.run_all(out, [a, b], (0,), workers=1, progress=False)
    first = runner.load_metrics(out, b, 0)
    to = store.episode_path(out, b.name, 0)
    shutil.copyfile(store.episode_path(out, a.name, 0), to)
    copied = rf"{to.name}.*seed 0 of '{re.escape(a.name)}', not of seed 0 of '{re.escape(b.name)}'"
    with pytest.raises(DualArmError, match=rf"{copied}.*rerun"):
        runner.load_metrics(out, b, 0)
    with pytest.warns(RuntimeWarning, match=rf"{copied}.*again"):
        runner.run_all(out, [a, b], (0,), workers=1, progress=False)
    assert runner.load_metrics(out, b, 0) == first
    with np.load(to) as z:
        assert int(z["seed"]) == 0 and str(z["contender"]) == b.name


def test_the_fingerprint_covers_every_module_of_the_agents(tmp_path, monkeypatch):
    """A learned or constant contender runs through ``dualarm_gym.agents`` (loading, normalising,
    acting), which lives outside the package folder in a checkout: every one of its modules is
    among the fingerprint's code files (as are the scenes' model files), and editing one (here in
    a copy of the package) changes the fingerprint, so that the stored episodes are computed again."""
    from dualarm_gym import agents

    folder = Path(agents.__file__).parent
    modules = {m.name: m.ispkg for m in pkgutil.iter_modules([str(folder)])}
    assert "policies" in modules and not any(modules.values())  # modules only, no subpackage
    code = {f.resolve() for f in store._code_files()}
    missing = sorted(name for name in ["__init__", *modules] if (folder / f"{name}.py").resolve() not in code)
    assert not missing, f"agents modules left out of the fingerprint: {missing}"
    models = {f.resolve() for f in Path(envs_assets.__file__).parent.glob("*.xml")}
    assert models and models <= code  # and the scenes the episodes run in

    copy = tmp_path / "agents"
    copy.mkdir()
    for name in ["__init__", *modules]:
        shutil.copyfile(folder / f"{name}.py", copy / f"{name}.py")
    monkeypatch.setattr(agents, "__file__", str(copy / "__init__.py"))
    settings = '{"env_id": "DualArmTable-v0", "env_kwargs": {}} constant {"constant_action": [0.1]}'
    before = store.fingerprint(settings)
    assert store.fingerprint(settings) == before
    policies = copy / "policies.py"
    policies.write_text(policies.read_text() + "\n# an edit\n")
    assert store.fingerprint(settings) != before


def test_an_episode_file_that_records_no_seed_is_stale(tmp_path):
    """A file of code that recorded no seed is computed again (like one of other code), silently."""
    out = tmp_path / "out"
    comparison.evaluate(out, **TINY)
    path = out / "episodes" / EPISODE.format(0)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k not in ("seed", "contender")}
    assert arrays  # the file held a seed and a contender before
    with zipfile.ZipFile(path) as z:
        assert {"seed.npy", "contender.npy"} <= set(z.namelist())
    np.savez(path, **arrays)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "damaged" warning: it is stale, not damaged
        comparison.evaluate(out, **TINY)
    with np.load(path) as z:
        assert int(z["seed"]) == 0


# -- minor: a folder that cannot be written, ranges, modes, temporary files ------------------


@pytest.mark.parametrize("how", ["below a file", "read-only"])
def test_an_out_folder_that_cannot_be_written_is_a_clear_error(tmp_path, capsys, how):
    if how == "below a file":
        (tmp_path / "a_file").write_text("x")
        out = tmp_path / "a_file" / "results"
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only folder")
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        out = locked / "results"
    try:
        err = _refused([*CLI, "--out", str(out)], capsys)
    finally:
        (tmp_path / "locked").exists() and (tmp_path / "locked").chmod(0o755)
    assert str(out) in err and "cannot write" in err, err


@pytest.mark.parametrize(
    ("option", "value"), [("--workers", "-3"), ("--workers", "0"), ("--seed-start", "-5"), ("--seeds", "0")]
)
def test_counts_out_of_range_are_argument_errors(tmp_path, capsys, option, value):
    err = _refused([*CLI, option, value, "--out", str(tmp_path / "out")], capsys)
    assert f"argument {option}" in err and value in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("option", "value"), [("--workers", "-3"), ("--seed-start", "-5"), ("--seeds", "1")])
def test_counts_out_of_range_are_argument_errors_of_the_heldout_command(tmp_path, capsys, option, value):
    argv = ["--seeds", "2", "--tasks", "table", "--workers", "1", "--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as exit_:
        heldout.main([*argv, option, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and value in err, err
    assert not (tmp_path / "out").exists()


def test_results_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        storage.atomic_write_text(tmp_path / "plain.txt", "x")
        comparison.evaluate(tmp_path / "out", **{**TINY, "seeds": (0,)})
    finally:
        os.umask(old)
    assert (tmp_path / "plain.txt").stat().st_mode & 0o777 == 0o644
    for name in ("summary.csv", "config.json", f"episodes/{EPISODE.format(0)}"):
        assert (tmp_path / "out" / name).stat().st_mode & 0o777 == 0o644, name


def test_a_resume_removes_the_temporary_files_of_killed_writes(tmp_path):
    out = tmp_path / "out"
    comparison.evaluate(out, **TINY)
    left = [out / ".summary.csv.k3j2h1g0.tmp", out / "episodes" / f".{EPISODE.format(0)}.abcd_123.tmp"]
    for tmp in left:
        tmp.write_bytes(b"half a file")
    comparison.evaluate(out, **TINY)
    assert not [p for p in left if p.exists()]
    assert not list(out.rglob("*.tmp"))


def test_a_write_that_fails_half_way_leaves_the_old_file_whole(tmp_path, monkeypatch):
    """A write that dies before it is on disk (a full disk, a lost mount: ``fsync`` raises) leaves
    the file it was to replace as it was, and no temporary file beside it."""
    path = tmp_path / "results" / "summary.csv"
    old = b"contender,force_rmse\n" + b"table_paper_JR_250hz,1.0\n" * 100
    storage.atomic_write_bytes(path, old)

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError, match="No space left"):
        storage.atomic_write_bytes(path, b"contender,force_rmse\n" + b"table_paper_JR_250hz,2.0\n" * 200)
    monkeypatch.undo()
    assert path.read_bytes() == old
    assert [p.name for p in path.parent.iterdir()] == [path.name]


# -- D3: a sweep given a larger budget ------------------------------------------------------


def test_a_finished_trial_given_a_larger_budget_trains_on_to_it(tmp_path, tiny_hyperparams):
    from dualarm_gym.agents import sweep, training

    def config(steps):
        return training.make_config("DualArmTable-v0", timesteps=steps, hyperparams=tiny_hyperparams)

    run = tmp_path / "trial"
    first = sweep.run_trial(config(128), run)
    assert (first["status"], first["num_timesteps"]) == ("done", 128)
    more = sweep.run_trial(config(256), run)
    assert more["status"] == "done" and more["num_timesteps"] >= 256
    last = json.loads((run / training.CONFIG_FILE).read_text())["sessions"][-1]
    assert (last["from_timesteps"], last["status"]) == (128, "done")  # on from where it finished
    # a smaller budget than the run has: done as it is, nothing trained
    before = (run / training.CONFIG_FILE).read_bytes()
    assert sweep.run_trial(config(128), run)["status"] == "done"
    assert (run / training.CONFIG_FILE).read_bytes() == before


@pytest.mark.slow
def test_a_rerun_sweep_with_a_larger_budget_trains_on(tmp_path, tiny_hyperparams):
    """``dualarm-sweep`` again with a larger ``--timesteps``: Tune's stored experiment holds the
    first budget, and the rerun must train on rather than report the old run as done. (Run as
    commands: Ray's threads in this process would not survive the fork of later tests' pools.)"""
    pytest.importorskip("ray.tune")
    import subprocess
    import sys

    root = tmp_path / "sweep"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}

    def run(steps: int) -> list[dict]:
        cmd = [sys.executable, "-m", "dualarm_gym.train.sweep", "DualArmTable-v0", "--seeds", "0",
               "--root", str(root), "--timesteps", str(steps), "--hyperparams", str(tiny_hyperparams),
               "--cpus-per-trial", "1", "--num-cpus", "1"]  # fmt: skip
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
        return json.loads((root / "sweep.json").read_text())["trials"]

    assert [(r["status"], r["num_timesteps"]) for r in run(128)] == [("done", 128)]
    (result,) = run(256)
    assert result["status"] == "done" and result["num_timesteps"] >= 256
    last = json.loads((root / result["trial"] / "config.json").read_text())["sessions"][-1]
    assert last["from_timesteps"] == 128
