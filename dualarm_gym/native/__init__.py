"""The compiled environment step: ``dualarm_step.c``, built once against the installed MuJoCo.

The numpy code in :mod:`dualarm_gym.control` is the reference: readable, and verified against finite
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
import numpy as np

from dualarm_gym import layout
from dualarm_gym.control import LWR_FRICTION
from dualarm_gym.errors import DualArmError, StateError

SOURCE = Path(__file__).with_name("dualarm_step.c")
HEADER_NAME = "dualarm_layout.h"  # written from dualarm_gym.layout at build time
ABI = 3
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
    lib.dag_target.argtypes = [ctypes.c_void_p, ctypes.c_double]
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


def _closed() -> int:
    raise StateError("the environment is closed; make a new one")


class NativeStep:
    """One environment's compiled step: the C context, its numpy views and its scratch memory.

    Args:
        model, data: the env's model and data (``data`` must stay the same object).
        cols: the env's :class:`dualarm_gym.control.Columns`.
        gains: the :class:`dualarm_gym.control.Gains`.
        jacobian_r: ``True`` for ``J_R``, ``False`` for ``J'_R``.
        task: the :class:`dualarm_gym.tasks.Task`.
        obs_layout: the env's :class:`dualarm_gym.layout.ObservationLayout`.
        config: the env's :class:`dualarm_gym.config.EnvConfig`.
        n_substeps, max_steps, max_joint_speed: as the env's.
        noise: (k, 6) sensor-noise block that the env refills in place, or ``None`` for no noise.
        robot: the env's :class:`dualarm_gym.control.Robot` (its settings; :meth:`set_robot`).
        kinematics: ``(model, data)`` of the controller's own kinematic model (a base calibration
            error, :mod:`dualarm_gym.conditions`), or ``None``: the physics model's.
    """

    def __init__(self, model, data, cols, gains, jacobian_r, task, obs_layout, config, n_substeps,
                 max_steps, max_joint_speed, noise, robot, kinematics=None):  # fmt: skip
        self.ptr = 0  # nothing to free until dag_init has run
        lib = load()
        if not hasattr(model, "_address") or not hasattr(data, "_address"):
            raise NativeUnavailable(f"mujoco {mujoco.__version__} does not expose its structs' addresses")
        if cols.n > layout.MAX_COLUMNS:
            raise DualArmError(
                f"the compiled step handles at most {layout.MAX_COLUMNS} columns, got {cols.n}"
            )
        if len(task.surfaces) > layout.MAX_SURFACES:
            raise DualArmError(f"the compiled step handles at most {layout.MAX_SURFACES} surfaces")
        self._lib = lib
        # what the C context points into
        self._refs = (model, data, noise, robot.model_dyn, robot.data_dyn, kinematics)
        c = self.ctx = getattr(lib, "Context")()  # noqa: B009
        self.ptr = ctypes.addressof(c)
        c.m[0], c.d[0] = model._address, data._address
        c.n[0], c.n_substeps[0] = cols.n, n_substeps
        c.mode_jr[0], c.mobile[0], c.force_axis[0] = int(jacobian_r), int(cols.mobile), cols.force_axis
        c.ref_ee[0], c.tool_ee[0] = cols.ref.ee_site, cols.tool.ee_site
        c.tool_ft[0], c.tool_body[0] = cols.tool.ft_site, cols.tool.tool_body
        c.force_adr[0], c.torque_adr[0] = cols.tool.force_adr, cols.tool.torque_adr
        c.ref_col0[0], c.ref_col1[0] = cols.ref_dofs.start, cols.ref_dofs.stop
        c.n_tool_base[0] = len(cols.tool_base_dofs)
        self._set(c.tool_base_cols, cols.tool_base_dofs)
        c.n_base[0] = len(cols.base_dofs)
        self._set(c.base_dofs, cols.base_dofs)
        self._set(c.base_qpos, cols.base_qpos)
        self._set(c.dofs, cols.dofs)
        self._set(c.actuators, cols.actuators)
        self._set(c.qpos_idx, cols.qpos)
        c.max_steps[0] = max_steps
        c.tool_geom[0] = model.geom(f"{task.tool}_tip").id
        c.n_surface[0] = len(task.surfaces)
        self._set(c.surface_geoms, [model.geom(s).id for s in task.surfaces])
        c.n_obs[0] = obs_layout.size
        self._set(c.obs_off, obs_layout.offsets())
        self._set(c.obs_low, obs_layout.low)
        self._set(c.obs_high, obs_layout.high)
        if noise is not None:
            c.noise[0] = noise.ctypes.data
            c.noise_len[0] = len(noise)
        self._set(c.weight, cols.weight)
        c.dt[0] = n_substeps * model.opt.timestep
        action_map = config.action_map(task.force)  # (N_EFFECTS, n_action)
        c.n_action[0] = action_map.shape[1]
        padded = np.zeros((layout.N_EFFECTS, layout.MAX_ACTION))
        padded[:, : action_map.shape[1]] = action_map
        self._set(c.action_map, padded)
        c.max_joint_speed[0] = max_joint_speed
        self._set(c.reward_weights, config.reward_weights.as_tuple())
        c.motion_scale[0] = task.motion_scale
        c.force_feedforward[0], c.inertia_shaping[0] = gains.force_feedforward, gains.inertia_shaping
        c.null_ki_any[0] = gains.null_ki_any
        c.null_static[0] = int(config.null_space == "static")
        for name in ("kp", "kd", "null_kp", "null_kd", "null_ki"):
            self._set(getattr(c, name), getattr(gains, f"{name}_array"))
        self._set(c.base_kp, np.tile(gains.base_kp_array, 2) if cols.mobile else np.zeros(6))
        self._set(c.base_kd, np.tile(gains.base_kd_array, 2) if cols.mobile else np.zeros(6))
        self._set(c.base_home, cols.base_home)
        c.kf[0], c.kf_i[0], c.kd_force[0] = gains.kf, gains.kf_i, gains.kd_force
        c.integral_limit[0] = gains.integral_limit
        c.task_force[0], c.force_ramp[0] = task.force, task.force_ramp
        c.amplitude[0], c.omega[0], c.phase_lag[0] = task.amplitude, task.omega, task.phase_lag
        c.null_amplitude[0] = task.null_amplitude
        # the robot side (control.Robot is its numpy reference)
        c.arm_site[0], c.arm_site[1] = cols.ref.ee_site, cols.tool.ee_site
        self._set(c.arm_dofs, cols.arm_dofs)
        self._set(c.arm_cols, cols.arm_cols)
        self._set(c.cart_k, robot.stiffness)
        c.fric_vs[0] = LWR_FRICTION["stribeck_velocity"]
        self.set_robot(robot)
        if robot.model_dyn is not None:
            c.m_dyn[0], c.d_dyn[0] = robot.model_dyn._address, robot.data_dyn._address
        # randomised conditions: the start bias is added to every reading, noise or not
        c.bias_on[0] = int(config.conditions.ft_bias is not None and noise is None)
        if kinematics is not None:
            c.m_kin[0], c.d_kin[0] = kinematics[0]._address, kinematics[1]._address
        if lib.dag_init(self.ptr) != 0:
            raise MemoryError("dag_init could not allocate its scratch buffers")
        # numpy views onto the context
        view = np.ctypeslib.as_array
        self.action = view(c.action)[: action_map.shape[1]]
        self.out = view(c.out)
        self.obs = view(c.obs)[: obs_layout.size]
        self.tau = view(c.tau)[: cols.n]
        self.wrench = view(c.wrench)
        self.effect = view(c.effect)
        self.step = functools.partial(lib.dag_step, self.ptr)

    @staticmethod
    def _set(field, values) -> None:
        values = np.asarray(values).ravel()
        field[: len(values)] = values.tolist()

    def set_robot(self, robot) -> None:
        """The robot side's settings of this episode (``robot.config``, which a condition may
        have drawn) and its F/T bias at the start (``robot.ft_bias``), before :meth:`reset`."""
        c, rc = self.ctx, robot.config
        c.delay[0] = rc.delay_cycles
        c.cart_xi[0] = rc.cartesian_damping
        c.ft_alpha[0] = robot.ft_alpha if rc.ft_cutoff_hz > 0 else 0.0
        c.fric_on[0] = int(rc.friction_scale > 0)
        drop = rc.friction_scale * (np.array(LWR_FRICTION["breakaway"]) - np.array(LWR_FRICTION["coulomb"]))
        self._set(c.fric_drop, drop)
        self._set(c.ft_bias0, robot.ft_bias)

    def set_task_state(self, state) -> None:
        """The task's start poses (:class:`dualarm_gym.tasks.TaskState`), after each reset."""
        c = self.ctx
        self._set(c.p_rel0, state.p_rel0)
        self._set(c.r_rel0, state.r_rel0)
        self._set(c.p_null0, state.p_null0)
        self._set(c.r_null0, state.r_null0)

    def snapshot(self) -> dict[str, list]:
        """Every value of the context but its pointers: settings, episode state, buffers."""
        c = self.ctx
        return {name: list(getattr(c, name)) for name, kind in self._lib.Context._kinds_ if kind != "P"}

    def restore(self, snapshot: dict[str, list]) -> None:
        """Put back what :meth:`snapshot` took (from an env of the same settings)."""
        c = self.ctx
        for name, values in snapshot.items():
            getattr(c, name)[:] = values

    @property
    def noise_index(self) -> int:
        return self.ctx.noise_i[0]

    @noise_index.setter
    def noise_index(self, value: int) -> None:
        self.ctx.noise_i[0] = value

    def reset(self) -> None:
        """Zero the integrators; target, wrench and observation at the (forwarded) start state."""
        self._lib.dag_reset(self.ptr)

    def update(self, time: float, effect: np.ndarray | None = None) -> np.ndarray:
        """One controller update at the current state (``mj_step1`` done): target at ``time`` [s],
        noise-free tool wrench, relative state and eq. 14's torque (n,), as
        :meth:`dualarm_gym.control.RelativeController.torque` with the same action effects
        (:data:`dualarm_gym.layout.EFFECTS`; ``None``: none, the analytic law).

        For tests and benchmarks; :meth:`step` does this inside the environment step.
        """
        self.effect[:] = 0.0 if effect is None else effect
        self._lib.dag_target(self.ptr, time)
        self._lib.dag_measure_wrench(self.ptr, 0)
        self._lib.dag_relative_state(self.ptr)
        self._lib.dag_torque(self.ptr)
        return self.tau.copy()

    def parts(self, time: float) -> dict[str, object]:
        """Zero-argument callables, one per stage of :meth:`update` (for the benchmark's
        breakdown), plus ``"call overhead"``: an empty C function through the same interface."""
        lib, ptr = self._lib, self.ptr
        return {
            "target": functools.partial(lib.dag_target, ptr, time),
            "tool_wrench": functools.partial(lib.dag_measure_wrench, ptr, 0),
            "relative_state (mj_jacSite x2, J_R)": functools.partial(lib.dag_relative_state, ptr),
            "eq. 14 (mj_solveM, Lambda, hybrid law, null space)": functools.partial(lib.dag_torque, ptr),
            "call overhead": functools.partial(lib.dag_noop, ptr),
        }

    @property
    def integral(self) -> float:
        """The force law's integral term [N]."""
        return self.ctx.integral[0]

    @property
    def relative(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(J (6, nv) in model order, ²p₃ (3,), ²R₃ (3, 3))`` of the last relative-state update."""
        nv = self._refs[0].nv
        full = np.ctypeslib.as_array(ctypes.cast(self.ctx.full[0], ctypes.POINTER(ctypes.c_double)), (6, nv))
        c = self.ctx
        return full.copy(), np.array(c.p_rel[:]), np.array(c.r_rel[:]).reshape(3, 3)

    def close(self) -> None:
        if self.ptr:
            self._lib.dag_free(self.ptr)
            self.ptr = 0
            self.step = _closed

    def __del__(self):
        self.close()


THREADING = ("pool", "spawn")
SPIN_US = 200.0  # how long an idle pool worker spins before it sleeps [µs]


class BatchStep:
    """Many environments' compiled steps in one call from Python, spread over native threads.

    The call releases the GIL; inside, threads take environments one at a time and run each one's
    ``dag_step`` (physics substeps included), so two threads step two environments at once. Each
    environment owns its model and data: the steps share nothing.

    Args:
        steps: the environments' :class:`NativeStep` objects, all with one observation size.
        n_threads: threads in all, the caller's included (>= 1).
        threading: ``"pool"``: workers made once, which wait between calls (the default, measured
            faster); ``"spawn"``: threads made and joined in every call.
        spin_us: how long an idle pool worker spins before it sleeps [µs]; a sleeping worker
            takes tens of µs to wake.

    Attributes:
        actions: (n, n_action) float64, written by the caller before :meth:`step` (a view into
            the (n, MAX_ACTION) block that C reads).
        obs: (n, obs) float32 and out: (n, N_OUT) float64, the rows of the stepped environments.
        status: (n,) the :data:`dualarm_gym.layout.STATUS` code of each stepped environment.
    """

    def __init__(
        self, steps: list[NativeStep], n_threads: int, threading: str = "pool", spin_us: float = SPIN_US
    ):
        self._pool = None  # nothing to free until it is made
        self._ptrs = np.zeros(1, dtype=np.uintp)  # nothing to step until the envs are in
        if threading not in THREADING:
            raise DualArmError(f"unknown threading {threading!r}; valid choices: {sorted(THREADING)}")
        if isinstance(n_threads, bool) or not isinstance(n_threads, int) or n_threads < 1:
            raise DualArmError(
                f"n_threads must be an int >= 1, got {n_threads!r} ({type(n_threads).__name__})"
            )
        sizes = {s.obs.size for s in steps}
        if len(sizes) != 1:
            raise DualArmError(f"the batched envs must share one observation size, got {sorted(sizes)}")
        self._lib = lib = load()
        self._steps = list(steps)  # keeps the contexts alive
        n = self.n = len(steps)
        self.obs_size = sizes.pop()
        self.n_threads = n_threads
        self.threading = threading
        self._ptrs = np.array([s.ptr for s in steps], dtype=np.uintp)
        self._active = self._ptrs.copy()
        n_actions = {s.action.size for s in steps}
        if len(n_actions) != 1:
            raise DualArmError(f"the batched envs must share one action size, got {sorted(n_actions)}")
        self._action_block = np.zeros((n, layout.MAX_ACTION))
        self.actions = self._action_block[:, : n_actions.pop()]
        self.obs = np.zeros((n, self.obs_size), dtype=np.float32)
        self.out = np.zeros((n, layout.N_OUT))
        self.status = np.zeros(n, dtype=np.intc)
        self._args = (
            self._active.ctypes.data,
            n,
            self._action_block.ctypes.data,
            self.obs.ctypes.data,
            self.obs_size,
            self.out.ctypes.data,
            self.status.ctypes.data,
        )
        if threading == "pool":
            self._pool = lib.dag_pool_new(n_threads, spin_us)
            if not self._pool:
                raise DualArmError(f"could not start a pool of {n_threads} threads")

    def step(self, mask: np.ndarray | None = None) -> np.ndarray:
        """Step every environment (``mask`` None) or those where ``mask`` is true; returns
        :attr:`status` (rows of skipped environments keep their previous values)."""
        if not self._ptrs[0] or not all(s.ptr for s in self._steps):  # closed, or an env closed
            _closed()
        if mask is None:
            self._active[:] = self._ptrs
        else:
            np.multiply(self._ptrs, mask, out=self._active, casting="unsafe")
        if self._pool is not None:
            self._lib.dag_pool_step(self._pool, *self._args)
        else:
            self._lib.dag_step_batch(*self._args, self.n_threads)
        return self.status

    def close(self) -> None:
        if self._pool:
            self._lib.dag_pool_free(self._pool)
        self._pool = None
        self._ptrs[:] = 0

    def __del__(self):
        if hasattr(self, "_ptrs"):  # __init__ got past its first lines
            self.close()
