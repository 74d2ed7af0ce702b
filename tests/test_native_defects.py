"""Faults a hostile user found: the compiled step's cache and compiler, the vector env's thread
count, gains given as a mapping, and rendering without an OpenGL library.

Whatever builds uses a temporary ``$DUALARM_GYM_CACHE_DIR`` and a temporary directory of its own,
so the user's cache and ``/tmp/dualarm_gym-<uid>`` are neither read nor written.
"""

import dataclasses
import gc
import os
import shutil
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import native
from dualarm_gym.controller import GAIN_PRESETS
from dualarm_gym.envs import vector
from dualarm_gym.envs.vector import DualArmVectorEnv
from dualarm_gym.errors import ConfigError, DualArmError

POSIX_ONLY = pytest.mark.skipif(sys.platform == "win32", reason="fake compilers are shell scripts")


def _run(code: str, env: dict[str, str], timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=dict(os.environ, **env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A cache holding one good library, built once with the real compiler, that tests copy."""
    cache = tmp_path_factory.mktemp("good-cache")
    tmp = tmp_path_factory.mktemp("tmp")
    result = _run("from dualarm_gym import native; print(native.build())",
                  {"DUALARM_GYM_CACHE_DIR": str(cache), "TMPDIR": str(tmp)})  # fmt: skip
    assert result.returncode == 0, result.stderr
    return cache


@pytest.fixture
def private_tmp(tmp_path, monkeypatch) -> Path:
    """A temporary directory of this test's own (the fallback cache folder lies in it)."""
    path = tmp_path / "tmp"
    path.mkdir()
    monkeypatch.setattr(native.library.tempfile, "tempdir", str(path))
    native.load.cache_clear()
    yield path
    native.load.cache_clear()


@pytest.fixture
def native_cache(built, tmp_path, private_tmp, monkeypatch) -> Path:
    """A copy of the good cache as ``$DUALARM_GYM_CACHE_DIR``, for in-process native envs."""
    cache = tmp_path / "cache"
    shutil.copytree(built, cache)
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(cache))
    return cache


# -- the cache folder ----------------------------------------------------------------------------
def test_a_writable_cache_folder_gets_the_library_that_the_fallback_folder_holds(
    built, tmp_path, private_tmp, monkeypatch
):
    fallback = native.library._temporary_cache_dir()
    shutil.copytree(built, fallback)
    fallback.chmod(0o700)
    cache = tmp_path / "new" / "dir"  # the prebuilt-cache recipe: a folder that does not exist yet
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(cache))
    path = native.build()
    assert path.parent == cache
    assert native.library._verified(path) and path.with_name(path.name + ".sha256").is_file()
    assert path.read_bytes() == (fallback / path.name).read_bytes()
    assert not list(cache.glob("*.tmp*"))
    assert native.build() == path  # and it is used from there


def test_stale_temporary_files_of_a_killed_build_are_removed_and_live_ones_kept(native_cache, monkeypatch):
    monkeypatch.setenv(native.library.CC_TIMEOUT_ENV, "10")
    name = native.library_path().name
    old = time.time() - 3600
    stale = [native_cache / f"{name}.k1ll3d.tmp", native_cache / f"{name}.k1ll3d.tmp.sha256"]
    live = native_cache / f"{name}.l1ve.tmp"  # a concurrent build is writing it
    other = native_cache / "dualarm_step-0.0.0-0000000000000000.so.0ther.tmp"  # another library's
    for path in [*stale, live, other]:
        path.write_bytes(b"partial")
    for path in [*stale, other]:
        os.utime(path, (old, old))
    native.build()
    assert [p.exists() for p in stale] == [False, False]
    assert live.exists() and other.exists()


# -- $CC -----------------------------------------------------------------------------------------
@POSIX_ONLY
def test_a_compiler_command_of_several_words_is_split_as_make_does(tmp_path, private_tmp, monkeypatch):
    folder = tmp_path / "a folder"  # a quoted word with a space in it
    folder.mkdir()
    wrapper = folder / "wrap"
    marker = tmp_path / "called"
    wrapper.write_text(f'#!/bin/sh\necho "$@" > "{marker}"\nexec "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", f"'{wrapper}' cc")
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(tmp_path / "cache"))
    path = native.build()
    assert path.parent == tmp_path / "cache" and native.library._verified(path)
    assert marker.read_text().split()[0] == "cc"


@POSIX_ONLY
def test_a_compiler_command_whose_first_word_is_missing_is_named(tmp_path, private_tmp, monkeypatch):
    monkeypatch.setenv("CC", "no-such-ccache gcc")
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(native.NativeUnavailable, match="'no-such-ccache' is not on PATH"):
        native.build()


# -- n_threads -----------------------------------------------------------------------------------
def _cpus(monkeypatch, n: int) -> None:
    monkeypatch.setattr(vector.os, "sched_getaffinity", lambda pid: set(range(n)), raising=False)
    monkeypatch.setattr(vector.os, "cpu_count", lambda: n)


def test_more_threads_than_envs_are_capped_with_a_warning(native_cache, monkeypatch):
    _cpus(monkeypatch, 64)
    with pytest.warns(
        UserWarning, match=r"n_threads=1000 exceeds num_envs=2 and the usable CPUs \(64\); using n_threads=2$"
    ):
        vec = gym.make_vec("DualArmTable-v0", num_envs=2, vectorization_mode="vector_entry_point",
                           n_threads=1000, backend="native", episode_seconds=0.1)  # fmt: skip
    assert vec.unwrapped.n_threads == 2
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6), np.float32))
    vec.close()


def test_more_threads_than_usable_cpus_are_capped_with_a_warning(native_cache, monkeypatch):
    _cpus(monkeypatch, 1)
    with pytest.warns(UserWarning, match=r"n_threads=3 exceeds the usable CPUs \(1\); using n_threads=1"):
        vec = DualArmVectorEnv(4, n_threads=3, backend="native", episode_seconds=0.1)
    assert vec.n_threads == 1
    vec.close()


def test_a_thread_count_within_the_envs_and_cpus_is_used_as_given(native_cache):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vec = DualArmVectorEnv(2, n_threads=1, backend="native", episode_seconds=0.1)
    assert vec.n_threads == 1
    vec.close()


@pytest.mark.parametrize("bad", ["2", 2.0, True, 0, -1])
def test_a_thread_count_that_is_not_a_positive_int_is_a_config_error(bad):
    kind = type(bad).__name__
    with pytest.raises(ConfigError, match=rf"n_threads must be an int >= 1, got {bad!r} \({kind}\)"):
        DualArmVectorEnv(2, n_threads=bad, backend="numpy")


def test_a_thread_count_given_as_a_string_prints_no_ignored_exception(built, tmp_path):
    result = _run(
        """
        import gymnasium as gym, dualarm_gym
        from dualarm_gym.errors import ConfigError
        try:
            gym.make_vec("DualArmTable-v0", num_envs=2, vectorization_mode="vector_entry_point",
                         n_threads="2", backend="native")
        except ConfigError as exc:
            print("ConfigError:", exc)
        """,
        {"DUALARM_GYM_CACHE_DIR": str(built), "TMPDIR": str(tmp_path)},
    )
    assert result.returncode == 0, result.stderr
    assert "ConfigError: n_threads must be an int >= 1, got '2' (str)" in result.stdout
    assert "Exception ignored" not in result.stderr, result.stderr


def test_a_batch_step_that_fails_to_start_deletes_cleanly(monkeypatch):
    caught = []
    monkeypatch.setattr(sys, "unraisablehook", caught.append)
    with pytest.raises(DualArmError, match="n_threads"):
        native.BatchStep([], "2")  # type: ignore[arg-type]
    gc.collect()
    assert caught == []


# -- gains ---------------------------------------------------------------------------------------
def test_gains_given_as_a_mapping_of_fields_replace_the_default_presets():
    env = gym.make("DualArmTable-v0", gains={"kf": 0.3, "kp": [300] * 6}, backend="numpy")
    assert env.unwrapped.gains == dataclasses.replace(GAIN_PRESETS["paper"], kf=0.3, kp=(300.0,) * 6)
    env.reset(seed=0)
    env.step(np.zeros(6, np.float32))
    env.close()


@pytest.mark.parametrize(
    "gains, message",
    [
        ({"kq": 1.0}, r"unknown gains \['kq'\]; valid names: \['kp', 'kd', 'kf',"),
        ({"kf": "high"}, r"Gains.kf must be a finite non-negative number, got 'high'"),
        ({"kf": float("nan")}, r"Gains.kf must be a finite non-negative number, got nan"),
        ({"kf": True}, r"Gains.kf must be a finite non-negative number, got True"),
        ({"kp": (1.0, 2.0)}, r"Gains.kp must be 6 finite non-negative numbers, got \(1.0, 2.0\)"),
        ({"kp": ["a"] * 6}, r"Gains.kp must be 6 finite non-negative numbers, got \['a'"),
        ({"inertia_shaping": "yes"}, r"Gains.inertia_shaping must be True or False, got 'yes'"),
        (
            ["paper"],
            r"gains must be one of \['adaptive', 'indirect', 'paper', 'tuned'\], a Gains or a mapping "
            r"of its fields",
        ),
        ("fast", r"unknown gains preset 'fast'; valid choices: \['adaptive', 'indirect', 'paper', 'tuned'\]"),
    ],
)
def test_bad_gains_are_a_config_error_that_names_what_is_allowed(gains, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("DualArmTable-v0", gains=gains, backend="numpy")


# -- rendering -----------------------------------------------------------------------------------
