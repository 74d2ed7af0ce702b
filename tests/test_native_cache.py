"""The compiled step's cache: nothing unchecked enters it, nothing bad in it is loaded, and every
failure of a build is a clear :class:`NativeUnavailable` (``backend="native"``) or the numpy path
(``backend="auto"``).

Fake compilers are shell scripts named by ``$CC``. Whatever might ``dlopen`` a bad file runs in a
subprocess, where a crash of the loader shows as an exit code instead of ending the test run.
"""

import os
import shutil
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_gym import native
from dualarm_gym.envs import DualArmEnv

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="fake compilers are shell scripts")

FALLS_BACK = """
    import warnings
    from dualarm_gym import native
    from dualarm_gym.envs import DualArmEnv
    try:
        DualArmEnv(backend="native")
        print("native: built")
    except native.NativeUnavailable as exc:
        print("native: NativeUnavailable:", exc)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = DualArmEnv(backend="auto")
    env.reset(seed=0)
    env.step([0.0] * 6)
    print("auto:", env.backend, [str(w.message) for w in caught])
"""


def _fake_compiler(tmp_path: Path, body: str) -> str:
    path = tmp_path / "fake-cc"
    path.write_text("#!/bin/sh\n" + textwrap.dedent(body))
    path.chmod(0o755)
    return str(path)


def _run(code: str, cache: Path, timeout: float = 120, **env) -> subprocess.CompletedProcess:
    environ = dict(os.environ, DUALARM_GYM_CACHE_DIR=str(cache), TMPDIR=str(cache.parent), **env)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=environ,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _libraries(cache: Path) -> list[Path]:
    return sorted(p for p in cache.glob("*.so") if p.stat().st_size > 0) if cache.exists() else []


@pytest.fixture(autouse=True)
def _fresh_load():
    native.load.cache_clear()
    yield
    native.load.cache_clear()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A good cache, built once with the real compiler, that tests copy."""
    cache = tmp_path_factory.mktemp("good-cache")
    result = _run("from dualarm_gym import native; print(native.build())", cache)
    assert result.returncode == 0, result.stderr
    return cache


def test_a_compiler_that_writes_nothing_puts_nothing_in_the_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cc = _fake_compiler(tmp_path, "exit 0\n")
    result = _run(FALLS_BACK, cache, CC=cc)
    assert result.returncode == 0, result.stderr
    assert "native: NativeUnavailable:" in result.stdout and "no library" in result.stdout
    assert "auto: numpy" in result.stdout
    assert not list(cache.glob("*.so"))  # not even an empty file, to be trusted next time


def test_a_compiler_that_writes_garbage_puts_nothing_in_the_cache(tmp_path):
    cache = tmp_path / "cache"
    cc = _fake_compiler(
        tmp_path,
        """
        while [ "$1" != "-o" ]; do shift; done
        head -c 20000 /dev/urandom > "$2"
        """,
    )
    result = _run(FALLS_BACK, cache, CC=cc)
    assert result.returncode == 0, result.stderr
    assert "native: NativeUnavailable:" in result.stdout and "does not load" in result.stdout
    assert "auto: numpy" in result.stdout
    assert not list(cache.glob("*.so"))


def test_a_compiler_that_never_returns_times_out(tmp_path):
    cache = tmp_path / "cache"
    # the shell's child keeps the output pipes open: the whole process group must go
    cc = _fake_compiler(tmp_path, "sleep 300\n")
    start = time.monotonic()
    result = _run(FALLS_BACK, cache, timeout=90, CC=cc, DUALARM_GYM_CC_TIMEOUT="1")
    assert result.returncode == 0, result.stderr
    assert "native: NativeUnavailable:" in result.stdout and "DUALARM_GYM_CC_TIMEOUT" in result.stdout
    assert "auto: numpy" in result.stdout
    assert time.monotonic() - start < 30  # once per process: the auto env does not wait again
    assert not list(cache.glob("*.so"))


def test_a_bad_compiler_timeout_setting_is_named(tmp_path):
    result = _run(FALLS_BACK, tmp_path / "cache", DUALARM_GYM_CC_TIMEOUT="soon")
    assert result.returncode == 0, result.stderr
    assert "DUALARM_GYM_CC_TIMEOUT" in result.stdout and "'soon'" in result.stdout


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "other library"])
def test_a_damaged_cached_library_is_detected_and_rebuilt(built, tmp_path, damage):
    cache = tmp_path / "cache"
    shutil.copytree(built, cache)
    (library,) = _libraries(cache)
    good = library.read_bytes()
    if damage == "truncated":
        library.write_bytes(good[: len(good) // 2])
    elif damage == "garbage":
        library.write_bytes(np.random.default_rng(0).bytes(len(good)))
    elif damage == "empty":
        library.write_bytes(b"")
    else:  # a valid ELF file that is not ours, under our name
        library.write_bytes(Path(sys.executable).resolve().read_bytes()[: 1 << 20])
    result = _run(FALLS_BACK, cache)
    assert result.returncode == 0, f"exit {result.returncode}: {result.stderr}"
    assert "native: built" in result.stdout and "auto: native []" in result.stdout
    assert library.read_bytes() != b"" and len(library.read_bytes()) == len(good)


def test_a_library_without_its_checksum_is_rebuilt_before_it_is_loaded(built, tmp_path):
    cache = tmp_path / "cache"
    shutil.copytree(built, cache)
    (library,) = _libraries(cache)
    for sidecar in cache.glob("*.sha256"):
        sidecar.unlink()
    library.write_bytes(b"\x7fELF" + b"\0" * 100)
    result = _run(FALLS_BACK, cache)
    assert result.returncode == 0, f"exit {result.returncode}: {result.stderr}"
    assert "native: built" in result.stdout


def _read_only(path: Path, monkeypatch) -> None:
    """``path`` cannot be written: by its mode, and (root writes anyway) by ``mkstemp``'s refusal."""
    path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    real = native.library.tempfile.mkstemp

    def mkstemp(*args, dir=None, **kwargs):
        if dir is not None and Path(dir) == path:
            raise PermissionError(13, "Permission denied", str(path))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(native.library.tempfile, "mkstemp", mkstemp)


def test_a_read_only_cache_folder_builds_in_the_temporary_directory(tmp_path, monkeypatch):
    cache = tmp_path / "read-only"
    cache.mkdir()
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(cache))
    monkeypatch.setattr(native.library.tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    _read_only(cache, monkeypatch)
    try:
        path = native.build()
        assert path.parent != cache and path.is_relative_to(tmp_path / "tmp")
        env = DualArmEnv(backend="native")
        env.reset(seed=0)
        env.step(np.zeros(6, np.float32))
    finally:
        cache.chmod(0o755)


def test_a_read_only_cache_with_a_good_library_is_used_as_it_is(built, tmp_path, monkeypatch):
    cache = tmp_path / "read-only"
    shutil.copytree(built, cache)
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(cache))
    _read_only(cache, monkeypatch)
    try:
        assert native.build().parent == cache
    finally:
        cache.chmod(0o755)
