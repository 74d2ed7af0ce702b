"""The compiled environment step: ``dualarm_step.c``, built once against the installed MuJoCo.

The numpy code (:mod:`dualarm_gym.controller`, :mod:`dualarm_gym.robot`, the env's reference step)
is the reference: readable, and verified against finite differences and MuJoCo's own contact
forces. ``dualarm_step.c`` runs the same equations, physics substeps included, in one call; the
tests check it against the reference, update by update and over whole episodes.
:class:`NativeStep` is one env's compiled step, :class:`BatchStep` many envs' in one call on
native threads; :mod:`dualarm_gym.native.library` builds, caches and loads the library (where no
compiler works, :class:`NativeUnavailable` and the numpy fallback).
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import mujoco
import numpy as np

from dualarm_gym import layout
from dualarm_gym.errors import DualArmError, StateError
from dualarm_gym.native.library import (
    NativeUnavailable,
    available,
    build,
    cache_dir,
    library_path,
    load,
)


def _closed() -> int:
    raise StateError("the environment is closed; make a new one")


class NativeStep:
    """One environment's compiled step: the C context, its numpy views and its scratch memory.

    Args:
        model, data: the env's model and data (``data`` must stay the same object).
        spec: the env's :class:`dualarm_gym.step_spec.StepSpec`; its
            :meth:`~dualarm_gym.step_spec.StepSpec.context_fields` are set by name.
        robot: the env's :class:`dualarm_gym.robot.RobotSide`: its settings
            (:meth:`~dualarm_gym.robot.RobotSide.context_fields`, set again at each of its resets
            through :meth:`set_fields`), its own dynamics model, and its sensor-noise block, which
            it refills in place (where its readings are random).
        kinematics: ``(model, data)`` of the controller's own kinematic model (a base calibration
            error, :mod:`dualarm_gym.conditions`), or ``None``: the physics model's.
    """

    # contexts closed in this process so far: a batch checks its own only when this moves
    closes = [0]

    def __init__(self, model, data, spec, robot, kinematics=None):
        self.ptr = 0  # nothing to free until dag_init has run
        lib = load()
        if not hasattr(model, "_address") or not hasattr(data, "_address"):
            raise NativeUnavailable(f"mujoco {mujoco.__version__} does not expose its structs' addresses")
        self._lib = lib
        # what the C context points into
        noise = robot.noise_block if robot.random_readings else None
        self._refs = (model, data, noise, robot.model_dyn, robot.data_dyn, kinematics)
        c = self.ctx = getattr(lib, "Context")()  # noqa: B009
        self.ptr = ctypes.addressof(c)
        c.m[0], c.d[0] = model._address, data._address
        if noise is not None:
            c.noise[0] = noise.ctypes.data
            c.noise_len[0] = len(noise)
        if robot.model_dyn is not None:
            c.m_dyn[0], c.d_dyn[0] = robot.model_dyn._address, robot.data_dyn._address
        if kinematics is not None:
            c.m_kin[0], c.d_kin[0] = kinematics[0]._address, kinematics[1]._address
        self.set_fields(spec.context_fields())
        self.set_fields(robot.context_fields())
        if lib.dag_init(self.ptr) != 0:
            raise MemoryError("dag_init could not allocate its scratch buffers")
        # numpy views onto the context
        view = np.ctypeslib.as_array
        self.action = view(c.action)[: spec.n_action]
        self.out = view(c.out)
        self.obs = view(c.obs)[: spec.obs_layout.size]
        self.tau = view(c.tau)[: spec.cols.n]
        self.wrench = view(c.wrench)
        self.effect = view(c.effect)
        self.step = functools.partial(lib.dag_step, self.ptr)

    def set_fields(self, fields: dict[str, Any]) -> None:
        """Set context fields by name (a number or an array each), before :meth:`reset`."""
        c = self.ctx
        for name, values in fields.items():
            field = getattr(c, name, None)
            if field is None:
                raise DualArmError(f"the compiled step's context has no field {name!r}")
            values = np.asarray(values).ravel()
            if len(values) > len(field):
                raise DualArmError(f"context field {name!r} holds {len(field)} values, got {len(values)}")
            field[: len(values)] = values.tolist()

    def set_task_state(self, state, targets: np.ndarray) -> None:
        """The task's relative start orientation (:class:`dualarm_gym.tasks.TaskState`) and the episode's
        target table (:meth:`dualarm_gym.tasks.Task.target_table`: C-contiguous float64,
        ``(n, layout.N_TARGET)``, kept alive here while the context points into it), at each reset."""
        if targets.dtype != np.float64 or targets.ndim != 2 or targets.shape[1] != layout.N_TARGET:
            raise DualArmError(
                f"a target table is (n, {layout.N_TARGET}) float64, got {targets.shape} {targets.dtype}"
            )
        targets = np.ascontiguousarray(targets)
        self._targets = targets
        self.ctx.targets[0] = targets.ctypes.data
        self.ctx.n_targets[0] = len(targets)
        self.set_fields({"r_rel0": state.r_rel0})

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

    def update(self, step: int, effect: np.ndarray | None = None) -> np.ndarray:
        """One controller update at the current state (``mj_step1`` done): target of control step
        ``step`` (its row of the target table),
        noise-free tool wrench, relative state and eq. 14's torque (n,), as
        :meth:`dualarm_gym.controller.RelativeController.torque` with the same action effects
        (:data:`dualarm_gym.layout.EFFECTS`; ``None``: none, the analytic law).

        For tests and benchmarks; :meth:`step` does this inside the environment step.
        """
        self.effect[:] = 0.0 if effect is None else effect
        self._lib.dag_target(self.ptr, step)
        self._lib.dag_measure_wrench(self.ptr, 0)
        self._lib.dag_relative_state(self.ptr)
        self._lib.dag_torque(self.ptr)
        return self.tau.copy()

    def parts(self, step: int) -> dict[str, object]:
        """Zero-argument callables, one per stage of :meth:`update` (for the benchmark's
        breakdown), plus ``"call overhead"``: an empty C function through the same interface."""
        lib, ptr = self._lib, self.ptr
        return {
            "target": functools.partial(lib.dag_target, ptr, step),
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
            self.closes[0] += 1  # through self: __del__ may run after the module's names are gone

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
        self._closes_seen = -1  # the first step checks every context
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
        if not self._ptrs[0] or (NativeStep.closes[0] != self._closes_seen and not self._all_open()):
            _closed()  # closed, or an env closed
        if mask is None:
            self._active[:] = self._ptrs
        else:
            np.multiply(self._ptrs, mask, out=self._active, casting="unsafe")
        if self._pool is not None:
            self._lib.dag_pool_step(self._pool, *self._args)
        else:
            self._lib.dag_step_batch(*self._args, self.n_threads)
        return self.status

    def _all_open(self) -> bool:
        """Whether every env's context is still open (then no close since is one of them)."""
        closes = NativeStep.closes[0]
        if all(s.ptr for s in self._steps):
            self._closes_seen = closes
            return True
        return False

    def close(self) -> None:
        if self._pool:
            self._lib.dag_pool_free(self._pool)
        self._pool = None
        self._ptrs[:] = 0

    def __del__(self):
        if hasattr(self, "_ptrs"):  # __init__ got past its first lines
            self.close()


__all__ = [
    "BatchStep",
    "NativeStep",
    "NativeUnavailable",
    "available",
    "build",
    "cache_dir",
    "library_path",
    "load",
]
