"""Building, caching and loading the compiled step's library, ``dualarm_step.c``, against the
installed MuJoCo (:class:`dualarm_gym.native.NativeStep` runs it).

The numpy code (:mod:`dualarm_gym.controller`, :mod:`dualarm_gym.robot`, the env's reference step) is
the reference: readable, and verified against finite
differences and MuJoCo's own contact forces. An environment step through it costs about 20 numpy
and MuJoCo calls from Python (≈ 1 µs each) per control update, several times a 1 kHz contact physics
step. ``dualarm_step.c`` runs the same equations, physics substeps included, in one call; the tests
check it against the reference, update by update and over whole episodes.

The library is compiled on first use with the system's C compiler (``$CC``, split into words as a
shell does, so ``CC="ccache gcc"`` works; else ``cc``) against the headers and the shared library
that ship inside the ``mujoco`` wheel, and cached under ``$DUALARM_GYM_CACHE_DIR`` (default
``~/.cache/dualarm_gym``), keyed by the source, the MuJoCo version and the compiler command
(``$DUALARM_GYM_CFLAGS`` adds flags). Nothing unchecked enters the cache: a build is loaded in a
child process first (a bad file can crash the loader), and its SHA-256 is kept beside it
(``<library>.sha256``) and compared before every load, so a truncated or overwritten library is
rebuilt, never loaded. The compiler gets ``$DUALARM_GYM_CC_TIMEOUT`` seconds (default 120).

A cache folder that can be written always gets the library: built there, or copied there with its
checksum from the private fallback folder in the temporary directory. A cache folder that cannot be
written is read where it holds a good library, else the build goes to that fallback folder.
Building is atomic, so parallel workers can race safely; a later build removes the temporary files
of a killed one once they are older than twice the compiler timeout (:func:`_stale_age`).
Every failure (no compiler, a compiler that fails, hangs or writes no library) makes :func:`load`
raise :class:`NativeUnavailable`, once per process, and the environments fall back to the numpy
path (``backend="auto"``).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco

from dualarm_gym import layout
from dualarm_gym.errors import DualArmError

SOURCE = Path(__file__).with_name("dualarm_step.c")
HEADER_NAME = "dualarm_layout.h"  # written from dualarm_gym.layout at build time
ABI = 7
CC_TIMEOUT_ENV = "DUALARM_GYM_CC_TIMEOUT"
# extra compiler flags, after the defaults (so ``-O0`` overrides ``-O2``): the cross-CPU drift check
# builds the step at another optimisation level with it (docs/testing.md)
CFLAGS_ENV = "DUALARM_GYM_CFLAGS"
DEFAULT_CC_TIMEOUT = 120.0  # [s]; a cold build takes about 1 s
# loads a freshly built library in a child process and reports what it is
_PROBE = "import ctypes, sys; lib = ctypes.CDLL(sys.argv[1]); print(lib.dag_abi(), lib.dag_mj_version())"

_CTYPES = {"P": ctypes.c_void_p, "I": ctypes.c_int, "D": ctypes.c_double, "F": ctypes.c_float}


class NativeUnavailable(DualArmError):
    """The compiled step cannot be built or loaded here (the message says why)."""


def cache_dir() -> Path:
    """Where built libraries are kept: ``$DUALARM_GYM_CACHE_DIR``, else ``~/.cache/dualarm_gym``
    (``$XDG_CACHE_HOME`` honoured), else, where that cannot be written, the temporary directory."""
    if os.environ.get("DUALARM_GYM_CACHE_DIR"):
        return Path(os.environ["DUALARM_GYM_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = Path(base) / "dualarm_gym"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    return _temporary_cache_dir()


def _temporary_cache_dir() -> Path:
    return Path(tempfile.gettempdir()) / f"dualarm_gym-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def _private(path: Path) -> bool:
    """Whether ``path`` is a folder that only this user can write (created so where missing): a
    library in a shared temporary directory is trusted only there."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = path.stat()
    except OSError:
        return False
    if not hasattr(os, "getuid"):
        return True
    return info.st_uid == os.getuid() and not info.st_mode & 0o022


def _mujoco_library() -> Path:
    """The MuJoCo shared library inside the ``mujoco`` package (the one Python has loaded)."""
    pkg = Path(mujoco.__file__).parent
    found = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib"))
    if not found:
        raise NativeUnavailable(f"no libmujoco shared library in {pkg} (platform {sys.platform})")
    return found[0]


def _compiler() -> list[str]:
    """``$CC`` split into words as make and a shell split it (``"ccache gcc"``), else ``["cc"]``."""
    value = os.environ.get("CC", "")
    try:
        words = shlex.split(value)
    except ValueError as exc:
        raise NativeUnavailable(f"$CC={value!r} is not a valid command line: {exc}") from None
    return words or ["cc"]


def _compiler_name() -> str:
    """The compiler command as messages name it."""
    return os.environ.get("CC", "").strip() or "cc"


def _compile_command(output: Path, include_dir: Path) -> list[str]:
    compiler = _compiler()
    if shutil.which(compiler[0]) is None:
        given = f"$CC is {os.environ['CC']!r}; " if os.environ.get("CC", "").strip() else ""
        raise NativeUnavailable(f"no C compiler: {compiler[0]!r} is not on PATH ({given}set $CC to one)")
    lib = _mujoco_library()
    include = Path(mujoco.__file__).parent / "include"
    if not (include / "mujoco" / "mujoco.h").is_file():
        raise NativeUnavailable(f"the mujoco package has no C headers at {include}")
    return [
        *compiler,
        "-O2",
        "-std=c11",  # ISO C: no contraction of a*b+c into FMA, so results do not depend on the CPU
        "-fPIC",
        "-shared",
        "-I",
        str(include),
        "-I",
        str(include_dir),
        str(SOURCE),
        str(lib),
        f"-Wl,-rpath,{lib.parent}",
        "-lm",
        "-pthread",  # the batched step's threads (dag_step_batch, dag_pool_*)
        *shlex.split(os.environ.get(CFLAGS_ENV, "")),
        "-o",
        str(output),
    ]


def library_path() -> Path:
    """The cached library's path for this source, MuJoCo and compiler (it may not exist yet)."""
    key = hashlib.sha256()
    key.update(SOURCE.read_bytes())
    key.update(layout.c_header().encode())
    key.update(f"{ABI} {mujoco.__version__} {sys.platform}".encode())
    key.update(" ".join(_compile_command(Path("OUT"), Path("INCLUDE"))).encode())
    return cache_dir() / f"dualarm_step-{mujoco.__version__}-{key.hexdigest()[:16]}.so"


def _sidecar(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _verified(path: Path) -> bool:
    """Whether ``path`` holds the bytes its checksum recorded when it was built and checked."""
    try:
        return _sidecar(path).read_text().strip() == _digest(path)
    except OSError:
        return False


def compiler_timeout() -> float:
    """Seconds the compiler may take: ``$DUALARM_GYM_CC_TIMEOUT``, else 120."""
    value = os.environ.get(CC_TIMEOUT_ENV)
    if value is None:
        return DEFAULT_CC_TIMEOUT
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not seconds > 0:
        raise NativeUnavailable(f"${CC_TIMEOUT_ENV} must be a positive number of seconds, got {value!r}")
    return seconds


def _run(command: list[str], timeout: float, what: str) -> subprocess.CompletedProcess:
    """``command``'s result; past ``timeout`` [s] its whole process group is killed (a compiler
    driver's children hold the output pipes open)."""
    posix = os.name == "posix"
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=posix
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        if posix:
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
        proc.communicate()
        raise NativeUnavailable(
            f"{what} did not finish in {timeout:g} s; it was stopped. Set ${CC_TIMEOUT_ENV} "
            "(seconds) to wait longer, or $CC to another compiler."
        ) from None
    return subprocess.CompletedProcess(command, proc.returncode, out, err)


def _check(library: Path, timeout: float) -> None:
    """Raise :class:`NativeUnavailable` unless ``library`` loads, in a child process, as this
    package's step for the loaded MuJoCo."""
    if library.stat().st_size == 0:
        raise NativeUnavailable(f"the compiler ({_compiler_name()}) exited with success but wrote no library")
    result = _run([sys.executable, "-c", _PROBE, str(library)], timeout, "loading the built library")
    if result.returncode != 0:
        raise NativeUnavailable(
            f"the library the compiler ({_compiler_name()}) wrote does not load "
            f"(exit {result.returncode}):\n{result.stderr.strip()[-2000:]}"
        )
    if result.stdout.split() != [str(ABI), str(mujoco.mj_version())]:
        raise NativeUnavailable(
            f"the built library reports ABI and MuJoCo version {result.stdout.strip()!r}, "
            f"this package expects '{ABI} {mujoco.mj_version()}'"
        )


def build(force: bool = False) -> Path:
    """Compile ``dualarm_step.c`` into the cache unless a checked build is there; returns its path.

    A cached library is used only if its bytes match the checksum kept beside it; otherwise it is
    rebuilt. A cache folder that can be written always gets the library: a checked build in the
    private temporary folder is copied there (with its checksum), else it is built there. Where the
    cache folder cannot be written, the build goes to a private folder in the temporary directory.

    Raises:
        NativeUnavailable: no compiler, no MuJoCo headers, the compiler failed, timed out or
            wrote no loadable library, or no folder to build in can be written.
    """
    path = library_path()
    fallback = _temporary_cache_dir() / path.name
    folders = [path.parent] + ([fallback.parent] if fallback != path else [])
    stale_age = _stale_age()
    for folder in folders:
        if folder == path.parent or (folder.is_dir() and _private(folder)):
            _remove_stale_temporaries(folder, path.name, stale_age)
    if not force and _verified(path):
        return path
    unwritable = []
    for folder in folders:
        target = folder / path.name
        if target != path:  # the cache folder cannot be written
            if not _private(folder):
                unwritable.append(f"{folder}: not a folder only this user can write")
                continue
            if not force and _verified(target):
                return target
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=folder)
        except OSError as exc:
            unwritable.append(f"{folder}: {exc.strerror or exc}")
            continue
        os.close(fd)
        from_fallback = target == path and fallback != path and not force
        if from_fallback and _verified(fallback) and _private(fallback.parent):
            if _copy_verified(fallback, path, Path(tmp)):
                return path
        return _build_into(target, Path(tmp))
    raise NativeUnavailable("no folder to build the compiled step in: " + "; ".join(unwritable))


def _stale_age() -> float:
    """Seconds after its last write that a build's temporary file is a killed build's leftover:
    twice the compiler timeout (the compile, then the load check, get one timeout each), and
    never less than twice the default, for workers racing with different timeouts."""
    try:
        timeout = compiler_timeout()
    except NativeUnavailable:  # named by the build that reads it
        timeout = DEFAULT_CC_TIMEOUT
    return 2 * max(timeout, DEFAULT_CC_TIMEOUT)


def _remove_stale_temporaries(folder: Path, name: str, age: float) -> None:
    """Delete the temporary files of builds of library ``name`` in ``folder`` that were last
    written more than ``age`` [s] ago (:func:`_stale_age`): a killed build's leftovers, never a
    file that a live build is still writing."""
    now = time.time()
    for pattern in (f"{name}.*.tmp", f"{name}.*.tmp.sha256"):
        for leftover in folder.glob(pattern):
            try:
                if now - leftover.lstat().st_mtime > age:
                    leftover.unlink()
            except OSError:  # gone already (another worker), or not ours to remove
                pass


def _copy_verified(source: Path, path: Path, tmp: Path) -> bool:
    """Copy the checked library ``source`` and its checksum to ``path`` through ``tmp``, atomically
    as :func:`_build_into` installs a build; ``False`` where the copy does not match the checksum
    recorded beside ``source`` (nothing installed; ``tmp`` is left for the build)."""
    sidecar_tmp = tmp.with_name(tmp.name + ".sha256")
    try:
        expected = _sidecar(source).read_text().strip()
        shutil.copyfile(source, tmp)
        if _digest(tmp) != expected:
            return False
        os.chmod(tmp, source.stat().st_mode & 0o777)
        sidecar_tmp.write_text(expected + "\n")
        os.replace(sidecar_tmp, _sidecar(path))
        os.replace(tmp, path)
        return True
    except OSError:
        return False
    finally:
        if sidecar_tmp.exists():
            sidecar_tmp.unlink()


def _build_into(path: Path, tmp: Path) -> Path:
    include_dir = Path(tempfile.mkdtemp(prefix="dualarm_layout-"))
    sidecar_tmp = tmp.with_name(tmp.name + ".sha256")
    try:
        (include_dir / HEADER_NAME).write_text(layout.c_header())
        timeout = compiler_timeout()
        result = _run(_compile_command(tmp, include_dir), timeout, f"compiling {SOURCE.name}")
        if result.returncode != 0:
            raise NativeUnavailable(
                f"compiling {SOURCE.name} failed (exit {result.returncode}):\n{result.stderr.strip()}"
            )
        _check(tmp, timeout)
        sidecar_tmp.write_text(_digest(tmp) + "\n")
        # atomic, each: a reader sees an old or a new file, never a partial one; a reader that
        # pairs one build's library with another's checksum rebuilds
        os.replace(sidecar_tmp, _sidecar(path))
        os.replace(tmp, path)
    finally:
        for leftover in (tmp, sidecar_tmp):
            if leftover.exists():
                leftover.unlink()
        shutil.rmtree(include_dir, ignore_errors=True)
    return path


def load() -> ctypes.CDLL:
    """Build if needed and load the library, with its functions' signatures set; once per process
    (a failure too: a compiler that timed out is not waited for again by the next env).

    Raises:
        NativeUnavailable: it cannot be built, or the loaded library does not match this package.
    """
    lib, failure = _load_once()
    if lib is None:
        raise NativeUnavailable(failure or "the compiled step did not load")
    return lib


@functools.cache
def _load_once() -> tuple[ctypes.CDLL | None, str | None]:
    try:
        return _load(), None
    except NativeUnavailable as exc:
        return None, str(exc)


load.cache_clear = _load_once.cache_clear  # type: ignore[attr-defined]


def _load() -> ctypes.CDLL:
    path = build()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"cannot load {path}: {exc}") from exc
    if lib.dag_abi() != ABI:
        raise NativeUnavailable(f"{path} has ABI {lib.dag_abi()}, this package expects {ABI}")
    if lib.dag_mj_version() != mujoco.mj_version():
        raise NativeUnavailable(
            f"{path} was built for MuJoCo {lib.dag_mj_version()}, the loaded one is {mujoco.mj_version()}"
        )
    ptr = [ctypes.c_void_p]
    for name in ("dag_step", "dag_init"):
        getattr(lib, name).restype = ctypes.c_int
        getattr(lib, name).argtypes = ptr
    for name in ("dag_free", "dag_reset", "dag_relative_state", "dag_torque", "dag_noop"):
        getattr(lib, name).restype = None
        getattr(lib, name).argtypes = ptr
    lib.dag_target.restype = None
    lib.dag_target.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.dag_measure_wrench.restype = None
    lib.dag_measure_wrench.argtypes = [ctypes.c_void_p, ctypes.c_int]
    _set_batch_signatures(lib)
    lib.dag_sizeof.restype = ctypes.c_size_t
    lib.dag_field.restype = ctypes.c_long
    lib.dag_field.argtypes = [
        ctypes.c_int,
        ctypes.POINTER(ctypes.c_char_p),
        ctypes.POINTER(ctypes.c_char_p),
        ctypes.POINTER(ctypes.c_int),
    ]
    setattr(lib, "Context", _context_type(lib, path))  # noqa: B010 (a CDLL takes new attributes)
    return lib


def _set_batch_signatures(lib: ctypes.CDLL) -> None:
    """The batched step's functions (:class:`BatchStep`); every pointer is passed as an address."""
    vp, i = ctypes.c_void_p, ctypes.c_int
    # ctxs, n, actions, obs, obs_stride, out, status
    block: list[Any] = [vp, i, vp, vp, i, vp, vp]
    lib.dag_step_batch.restype = i
    lib.dag_step_batch.argtypes = [*block, i]
    lib.dag_pool_new.restype = vp
    lib.dag_pool_new.argtypes = [i, ctypes.c_double]
    lib.dag_pool_threads.restype = i
    lib.dag_pool_threads.argtypes = [vp]
    lib.dag_pool_step.restype = i
    lib.dag_pool_step.argtypes = [vp, *block]
    lib.dag_pool_free.restype = None
    lib.dag_pool_free.argtypes = [vp]


def _context_type(lib: ctypes.CDLL, path: Path) -> type:
    """The ctypes mirror of ``dag_ctx``, built from the library's own field table."""
    fields, offsets, kinds = [], [], []
    name, kind, count = ctypes.c_char_p(), ctypes.c_char_p(), ctypes.c_int()
    for i in range(lib.dag_nfields()):
        offsets.append(lib.dag_field(i, ctypes.byref(name), ctypes.byref(kind), ctypes.byref(count)))
        kinds.append((kind.value or b"").decode())
        fields.append(((name.value or b"").decode(), _CTYPES[kinds[-1]] * count.value))

    class Context(ctypes.Structure):
        _fields_ = fields
        _kinds_ = tuple(zip([f for f, _ in fields], kinds, strict=True))

    for (field, _), offset in zip(fields, offsets, strict=True):
        if getattr(Context, field).offset != offset:
            raise NativeUnavailable(f"{path}: field {field} is at {offset} in C, ctypes puts it elsewhere")
    if ctypes.sizeof(Context) != lib.dag_sizeof():
        size = ctypes.sizeof(Context)
        raise NativeUnavailable(f"{path}: context size {lib.dag_sizeof()} in C, {size} here")
    return Context


def available() -> tuple[bool, str]:
    """``(True, library path)`` if the compiled step loads here, else ``(False, why not)``."""
    try:
        lib = load()
    except NativeUnavailable as exc:
        return False, str(exc)
    return True, lib._name
