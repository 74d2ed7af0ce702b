"""The evaluation's results folder neither mixes nor stalls: a damaged episode file is named and
computed again, never counted as done; a second evaluation writing the same folder is refused
while the first runs, and a lock left by a dead one does not block."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import TINY_SWEEP

from dualarm_gym.cli import evaluate as cli
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import store
from dualarm_gym.experiments import comparison

ROOT = Path(__file__).resolve().parent.parent
TINY = {**TINY_SWEEP, "workers": 1}
VICTIM = "table_paper_JR_250hz_s1.npz"


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, dict]:
    """A finished tiny evaluation: its folder and its summary."""
    out = tmp_path_factory.mktemp("eval") / "out"
    return out, comparison.evaluate(out, **TINY)


def _copy(finished, tmp_path) -> Path:
    import shutil

    out = tmp_path / "out"
    shutil.copytree(finished[0], out)
    return out


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def _write_members(path: Path, members: dict[str, bytes]) -> None:
    """A valid zip (right CRCs) holding ``members``: damage inside, not in the container."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    path.write_bytes(buffer.getvalue())


def _npy(array) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _damage(path: Path, how: str) -> None:
    members = _members(path)
    if how == "garbage log bytes":
        members["log.npy"] = os.urandom(len(members["log.npy"]))
    elif how == "log cut short":
        members["log.npy"] = members["log.npy"][: len(members["log.npy"]) // 2]
    elif how == "log of the wrong shape":
        members["log.npy"] = _npy(np.zeros((10, 3)))
    elif how == "nan in the log":
        with np.load(path) as z:
            log = z["log"].copy()
        log[5, 1] = np.nan
        members["log.npy"] = _npy(log)
    elif how == "text for a number":
        members["steps.npy"] = _npy(np.array("many"))
    elif how == "a missing array":
        del members["friction.npy"]
    else:
        raise AssertionError(how)
    _write_members(path, members)


DAMAGES = [
    "garbage log bytes",
    "log cut short",
    "log of the wrong shape",
    "nan in the log",
    "text for a number",
    "a missing array",
]


@pytest.mark.parametrize("how", DAMAGES)
def test_a_damaged_episode_file_is_named_and_computed_again(finished, tmp_path, how):
    out = _copy(finished, tmp_path)
    victim = out / "episodes" / VICTIM
    _damage(victim, how)
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.npz")}
    with pytest.warns(RuntimeWarning, match=rf"{VICTIM}.*(unreadable|damaged).*again"):
        again = comparison.evaluate(out, **TINY)
    rerun = {p.name for p in (out / "episodes").glob("*.npz") if p.stat().st_mtime_ns != stamps[p.name]}
    assert rerun == {VICTIM}
    assert again["cases"] == finished[1]["cases"]


@pytest.mark.parametrize("how", DAMAGES)
def test_reading_a_damaged_episode_file_is_an_error_that_names_it(finished, tmp_path, how):
    out = _copy(finished, tmp_path)
    _damage(out / "episodes" / VICTIM, how)
    case = comparison.Case("table", "JR", 250, "paper")
    with pytest.raises(DualArmError, match=rf"{VICTIM}.*rerun"):
        comparison.summarize(out, [case], (0, 1), 1.5)


def test_an_episode_another_evaluation_overwrote_is_not_summarised(finished, tmp_path):
    """Two writers with different settings: the summary of one must not take the other's file."""
    out = _copy(finished, tmp_path)
    other = comparison.evaluate(tmp_path / "other", **{**TINY, "duration": 2.0})
    assert other["cases"] != finished[1]["cases"]
    # the other evaluation's episode lands in this folder after this one's run finished
    (out / "episodes" / VICTIM).write_bytes((tmp_path / "other" / "episodes" / VICTIM).read_bytes())
    case = comparison.Case("table", "JR", 250, "paper")
    with pytest.raises(DualArmError, match=rf"{VICTIM}.*other code or settings"):
        comparison.summarize(out, [case], (0, 1), 1.5)


# -- one writer at a time ------------------------------------------------------------------


def _eval_cmd(out: Path, seconds: str) -> list[str]:
    return [
        sys.executable, "-m", "dualarm_gym.cli.evaluate", "--out", str(out), "--tasks", "table",
        "--jacobians", "JR", "JR_prime", "--rates", "125", "--gains", "paper", "--seeds", "40",
        "--episode-seconds", seconds, "--workers", "1",
    ]  # fmt: skip


@pytest.mark.slow
def test_a_second_evaluation_of_the_same_folder_is_refused_and_a_dead_ones_lock_is_not(tmp_path, capsys):
    out = tmp_path / "out"
    with open(tmp_path / "first.err", "w") as err:
        first = subprocess.Popen(
            _eval_cmd(out, "20"), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True
        )
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("episodes/*.npz")):
            assert first.poll() is None, (tmp_path / "first.err").read_text()
            assert time.monotonic() < deadline, "the first evaluation wrote no episode"
            time.sleep(0.1)
        with pytest.raises(SystemExit) as refused:
            cli.main(["--out", str(out), "--tasks", "table", "--rates", "250", "--gains", "paper",
                     "--seeds", "2", "--episode-seconds", "1.5", "--workers", "1"])  # fmt: skip
        assert refused.value.code == 2
        message = capsys.readouterr().err
        assert f"pid {first.pid}" in message and "in use" in message, message
        assert first.poll() is None, "the refused evaluation must not disturb the running one"
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # dies holding the folder: its lock file stays
        first.wait(timeout=30)
    assert (out / store.LOCK_FILE).exists()
    summary = comparison.evaluate(out, **TINY)  # a dead owner's lock does not block
    assert summary["cases"].keys() == {"table_paper_JR_250hz", "table_paper_JR_prime_250hz"}
