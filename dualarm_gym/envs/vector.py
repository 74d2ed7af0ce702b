"""The batched vector env: N dual-arm envs stepped in one call, on native threads.

``gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **env_kwargs)`` (or
:class:`DualArmVectorEnv` directly) builds N :class:`~dualarm_gym.envs.DualArmEnv` of the same
settings. A step hands all N actions to :class:`dualarm_gym.native.BatchStep`, one call from
Python that releases the GIL, in which native threads take the envs one at a time and run each
one's compiled step. What follows a step is exactly what :meth:`DualArmEnv.step` does, per env:
a used-up sensor-noise block is refilled from that env's own generator and its step made again, a
diverged env is terminated with ``info["diverged"]``. Resets stay in Python, each env's own
:meth:`~DualArmEnv.reset` with its own seed, so env ``i`` of the batch produces the episodes of
``gym.make(env_id, **env_kwargs)`` reset with the same seed and given the same actions.

Autoreset follows Gymnasium 1.x (:class:`gymnasium.vector.AutoresetMode`, declared in
``metadata["autoreset_mode"]``): ``NEXT_STEP`` (the default: the step after an episode's last one
resets that env and ignores its action), ``SAME_STEP`` (the reset happens in the same step; the
last observation and info are in ``info["final_obs"]`` and ``info["final_info"]``) or ``DISABLED``
(reset ended envs with ``reset(options={"reset_mask": mask})``). ``info`` is a dict of arrays with a
boolean ``_key`` mask each, as :class:`gymnasium.vector.SyncVectorEnv` builds it; the tests hold the
two to each other.

Without a C compiler (the numpy backend) the same class steps the envs one after another.
"""

from __future__ import annotations

import numbers
import os
import warnings
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dualarm_gym import layout, native
from dualarm_gym.envs.dual_arm_env import DualArmEnv
from dualarm_gym.envs.step_info import INFO_KEYS, REWARD_TERM_KEYS, check_tare, step_info, step_info_list
from dualarm_gym.envs.step_info import step_infos as batch_infos
from dualarm_gym.errors import ConfigError, InvalidAction, StateError, choice_error

_REWARD = layout.OUT["reward"].start
_CONTACT_LOST = layout.OUT["contact_lost"].start
_SUCCESS = layout.OUT["success"].start
_CONTACT = layout.OUT["contact_normal_force"].start


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_threads(num_envs: int) -> int:
    """The cores this process may run on, at most ``num_envs``."""
    return max(1, min(usable_cpus(), num_envs))


def resolve_threads(n_threads: int | None, num_envs: int) -> int:
    """The native threads that step ``num_envs`` envs: ``n_threads`` (``None``:
    :func:`default_threads`), capped at ``num_envs`` and at :func:`usable_cpus`.

    A thread beyond the envs has nothing to step, and one beyond the CPUs only waits for a core
    (the pool's workers spin between steps), so a larger request is capped with a ``UserWarning``
    that names the requested and the used counts.

    Raises:
        ConfigError: ``n_threads`` is not ``None`` or an int >= 1 (a bool is not).
    """
    if n_threads is None:
        return default_threads(num_envs)
    if isinstance(n_threads, bool) or not isinstance(n_threads, numbers.Integral) or n_threads < 1:
        raise ConfigError(f"n_threads must be an int >= 1, got {n_threads!r} ({type(n_threads).__name__})")
    cpus = usable_cpus()
    used = min(int(n_threads), num_envs, cpus)
    if used < n_threads:
        limits = [f"num_envs={num_envs}"] if num_envs < n_threads else []
        limits += [f"the usable CPUs ({cpus})"] if cpus < n_threads else []
        warnings.warn(
            f"n_threads={n_threads} exceeds {' and '.join(limits)}; using n_threads={used}",
            UserWarning,
            stacklevel=3,
        )
    return used


class DualArmVectorEnv(VectorEnv):
    """N dual-arm envs of one configuration, stepped together on native threads.

    Args:
        num_envs: number of envs, >= 1.
        n_threads: threads that step them (the calling thread included); default: the usable
            cores, at most ``num_envs``. More than the envs or the usable CPUs is capped there,
            with a warning (:func:`resolve_threads`); :attr:`n_threads` is the count used.
        threading: ``"pool"`` (persistent native workers, the default) or ``"spawn"`` (threads
            made in every step); see :class:`dualarm_gym.native.BatchStep`.
        autoreset_mode: a :class:`gymnasium.vector.AutoresetMode` or its value (``"NextStep"``,
            ``"SameStep"``, ``"Disabled"``).
        **env_kwargs: :class:`~dualarm_gym.envs.DualArmEnv`'s keyword arguments, the same for
            every env (an unknown one is an error there). ``render_mode`` may be ``None`` or
            ``"rgb_array"``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        n_threads: int | None = None,
        threading: str = "pool",
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ):
        self._batch: native.BatchStep | None = None
        self.envs: list[DualArmEnv] = []
        if (
            isinstance(num_envs, (bool, np.bool_))
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ConfigError(
                f"num_envs must be an integer >= 1 (an int or a numpy integer; not a bool or a float), "
                f"got {num_envs!r} ({type(num_envs).__name__})"
            )
        num_envs = int(num_envs)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise choice_error("autoreset_mode", autoreset_mode, [m.value for m in AutoresetMode]) from None
        if env_kwargs.get("render_mode") == "human":
            raise ConfigError("render_mode 'human' is for one env; a vector env renders 'rgb_array' or None")
        n_threads = resolve_threads(n_threads, num_envs)
        self.envs = [DualArmEnv(**env_kwargs) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = num_envs
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": DualArmEnv.metadata["render_fps"],
                         "autoreset_mode": self.autoreset_mode}  # fmt: skip
        self.render_mode = first.render_mode
        self.backend = first.backend
        if self.backend == "native":
            steps = [env.native for env in self.envs]
            self._batch = native.BatchStep(steps, n_threads, threading)  # type: ignore[arg-type]
            self._obs, self._out = self._batch.obs, self._batch.out
        else:
            self._obs = np.zeros((num_envs, first.obs_layout.size), dtype=np.float32)
            self._out = np.zeros((num_envs, layout.N_OUT))
        self.n_threads = n_threads if self._batch is not None else 1
        self.threading = threading
        self._actions = np.zeros((num_envs, *(first.action_space.shape or ())))
        self._rewards = np.zeros(num_envs)
        self._truncations = np.zeros(num_envs, dtype=bool)
        self._terminations = np.zeros(num_envs, dtype=bool)  # divergence, a loss of contact, success
        self._has_success = self.envs[0].task.success is not None  # info has is_success
        self._diverged = np.zeros(num_envs, dtype=bool)
        self._times = np.zeros(num_envs)
        self._step_counts = np.zeros(num_envs, dtype=np.int64)  # each env's _step_count (shared below)
        for i, env in enumerate(self.envs):
            env._counter = self._step_counts[i : i + 1]  # one increment here counts every env's step
        self._dt, self._max_steps = first.dt, first.max_steps
        self._tare = first.config.robot.ft_tare_seconds  # the F/T tare window, checked each step
        self._autoreset_envs = np.zeros(num_envs, dtype=bool)
        self._was_reset = np.zeros(num_envs, dtype=bool)
        self._all = np.ones(num_envs, dtype=bool)

    # -- Gymnasium's VectorEnv API ---------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env, or those of ``options["reset_mask"]`` (a (num_envs,) bool array).

        ``seed``: ``None`` (fresh entropy for each env), an int (env ``i`` gets ``seed + i``) or
        one seed (or ``None``) per env.
        """
        self._check_open()
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (list, tuple)):
            seeds = list(seed)
            if len(seeds) != n:
                raise ConfigError(f"give one seed per env ({n}), got {len(seeds)}")
        else:
            seeds = [int(seed) + i for i in range(n)]
        options = dict(options) if options is not None else None
        mask = np.ones(n, dtype=bool)
        if options is not None and "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
                raise ConfigError(f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}")
            if not mask.any():
                raise ConfigError("options['reset_mask'] must select at least one env")
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            infos = self._add_info(infos, self.reset_env(int(i), seeds[i], options), int(i))
        self._autoreset_envs[mask] = False
        self._truncations[mask] = self._terminations[mask] = False
        return self._obs.copy(), infos

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env, with the autoreset of :attr:`autoreset_mode`."""
        mode = self.autoreset_mode
        if mode is AutoresetMode.DISABLED and self._autoreset_envs.any():
            waiting = np.flatnonzero(self._autoreset_envs).tolist()
            raise StateError(
                f"envs {waiting} ended their episodes and autoreset is disabled: reset them with "
                "reset(options={'reset_mask': mask}) first"
            )
        resetting = None
        if mode is AutoresetMode.NEXT_STEP and self._autoreset_envs.any():
            resetting = self._autoreset_envs.copy()
        stepped = ~resetting if resetting is not None else self._all
        self.step_batch(actions, None if resetting is None else stepped)
        # a reset below clears the env's own flags
        truncations, terminations = self._truncations.copy(), self._terminations.copy()
        if mode is AutoresetMode.SAME_STEP:
            ended = truncations | terminations
            infos = self.step_infos(stepped & ~ended)
            for i in map(int, np.flatnonzero(ended)):
                final = {"final_obs": self._obs[i].copy(), "final_info": self.env_info(i)}
                infos = self._add_info(infos, final, i)
                infos = self._add_info(infos, self.reset_env(i), i)
            self._autoreset_envs = ended
        else:
            infos = self.step_infos(stepped)
            if resetting is not None:
                for i in map(int, np.flatnonzero(resetting)):
                    infos = self._add_info(infos, self.reset_env(i), i)
                    self._rewards[i] = 0.0
                    truncations[i] = terminations[i] = False
            self._autoreset_envs = truncations | terminations
        return self._obs.copy(), self._rewards.copy(), terminations, truncations, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each env's frame (``render_mode="rgb_array"``), as SyncVectorEnv returns them."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        if self._batch is not None:
            self._batch.close()
        for env in self.envs:
            env.close()

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each env's attribute ``name``, called with the arguments if it is callable."""
        out = []
        for env in self.envs:
            attr = getattr(env, name)
            out.append(attr(*args, **kwargs) if callable(attr) else attr)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values: Any) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ConfigError(f"give one value per env ({self.num_envs}), got {len(values)}")
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)

    # -- the parts, also used by the SB3 adapter (dualarm_gym.agents.vec_env) ------------------
    def step_batch(self, actions, mask: np.ndarray | None = None) -> None:
        """Step the envs of ``mask`` (all when ``None``), with no autoreset and no ``info``.

        Afterwards the rows of the stepped envs hold their results: :attr:`observations`,
        :attr:`rewards`, :attr:`truncations` and :attr:`diverged`; :meth:`env_info` and
        :meth:`step_infos` build their ``info``.

        Raises:
            InvalidAction: ``actions`` is not (num_envs, 6) or not finite (nothing is stepped).
            StateError: before the first reset of a stepped env, or after :meth:`close`.
        """
        self._check_open()
        actions = np.asarray(actions, dtype=np.float64)
        shape = (self.num_envs, *(self.single_action_space.shape or ()))
        if actions.shape != shape:
            raise InvalidAction(f"actions must have shape {shape}, got {actions.shape}")
        stepped: np.ndarray = self._all if mask is None else mask
        every = mask is None or bool(mask.all())
        if not self._was_reset[stepped].all():
            raise StateError("step() called before reset(); call reset() first")
        finite = np.isfinite(actions).all(axis=1)
        if not finite[stepped].all():
            bad = np.flatnonzero(~finite & stepped).tolist()
            raise InvalidAction(f"actions must be finite; those of envs {bad} are not")
        rewards, diverged = self._rewards, self._diverged
        indices = range(self.num_envs) if every else np.flatnonzero(stepped).tolist()
        if self._batch is not None:
            self._batch.actions[:] = actions
            status = self._batch.step(None if every else stepped)
            self._step_counts[stepped] += 1  # each env's _step_count too: they share it
            if every and not status.any():  # the usual case: every env stepped, status OK (0)
                rewards[:] = self._out[:, _REWARD]
                diverged[:] = False
            else:
                for i in indices:
                    env, code = self.envs[i], int(status[i])
                    if code == layout.OK:  # as DualArmEnv._finish_native_step for OK
                        rewards[i], diverged[i] = self._out[i, _REWARD], False
                        continue
                    rewards[i], diverged[i], out = env._finish_native_step(code, count=False)
                    if code == layout.NEED_NOISE:  # refilled and stepped again, on its own
                        self._obs[i], self._out[i] = env.native.obs, out  # type: ignore[union-attr]
        else:
            for i in indices:
                env = self.envs[i]
                rewards[i], diverged[i], self._out[i] = env._step_numpy(actions[i])  # counts its step
                self._obs[i] = env._last_obs
        np.multiply(self._step_counts, self._dt, out=self._times)  # DualArmEnv.time, env by env
        if self._tare > 0 and self._times[stepped].min() < self._tare:  # within the tare window only
            contact = ~diverged & (self._out[:, _CONTACT] < layout.IN_CONTACT_FORCE)
            check_tare(self._tare, self._times[stepped], contact[stepped], np.flatnonzero(stepped))
        ended = diverged | (self._out[:, _CONTACT_LOST] > 0) | (self._out[:, _SUCCESS] > 0)
        self._terminations[stepped] = ended[stepped]
        self._truncations[stepped] = (~ended & (self._step_counts >= self._max_steps))[stepped]

    def reset_env(
        self, i: int, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """Reset env ``i`` alone (its observation row is updated); returns its reset ``info``."""
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self._obs[i] = obs  # its step count, shared, is 0 again
        self._times[i] = 0.0
        self._was_reset[i] = True
        self._truncations[i] = self._terminations[i] = self._diverged[i] = False
        return info

    def env_info(self, i: int) -> dict[str, Any]:
        """Env ``i``'s ``info`` of its last step, as :meth:`DualArmEnv.step` returns it."""
        return step_info(self._out[i], bool(self._diverged[i]), self.envs[i].time, self._has_success)

    def env_infos(self) -> list[dict[str, Any]]:
        """Every env's :meth:`env_info`, built at once from the batch's arrays (a list, env by env)."""
        return step_info_list(self._out, self._diverged, self._times, self._has_success)

    def step_infos(self, mask: np.ndarray) -> dict[str, Any]:
        """The last step's ``info`` of the envs of ``mask`` in Gymnasium's vector convention:
        each key of :meth:`env_info` as a (num_envs, ...) array, zero where its ``_key`` mask is
        false; a diverged env has no ``reward_*`` entries."""
        infos: dict[str, Any] = {}
        if not mask.any():
            return infos
        values = batch_infos(self._out, self._diverged, self._times, self._has_success)
        keys = INFO_KEYS + (("is_success",) if self._has_success else ())
        ok = mask & ~self._diverged
        if ok.all():  # the usual case, every env stepped and none diverged: no entry to blank out
            for key in keys + REWARD_TERM_KEYS:
                infos[key] = values[key]
                infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
            return infos

        def put(key: str, where: np.ndarray) -> None:
            shaped = where.reshape(-1, *([1] * (values[key].ndim - 1)))
            infos[key] = np.where(shaped, values[key], np.zeros((), values[key].dtype))
            infos[f"_{key}"] = where.copy()

        for key in keys:
            put(key, mask)
        if ok.any():
            for key in REWARD_TERM_KEYS:
                put(key, ok)
        return infos

    @property
    def observations(self) -> np.ndarray:
        """(num_envs, obs) float32: each env's latest observation (a view; copy to keep)."""
        return self._obs

    @property
    def rewards(self) -> np.ndarray:
        """(num_envs,) float64: each env's reward of its last step (for a diverged one,
        :meth:`DualArmEnv.diverged_reward`)."""
        return self._rewards

    @property
    def truncations(self) -> np.ndarray:
        """(num_envs,) bool: the last step reached the time limit and did not end the episode
        otherwise."""
        return self._truncations

    @property
    def terminations(self) -> np.ndarray:
        """(num_envs,) bool: the last step ended the episode: the simulation diverged, or the
        objective's loss of contact (``info["contact_lost"]``), or the task's success
        (``info["is_success"]``)."""
        return self._terminations

    @property
    def diverged(self) -> np.ndarray:
        """(num_envs,) bool: the last step diverged."""
        return self._diverged

    @property
    def step_counts(self) -> np.ndarray:
        """(num_envs,) int: each env's control cycles since its reset (a view; copy to keep)."""
        return self._step_counts

    def _check_open(self) -> None:
        if self.closed:
            raise StateError("the vector env is closed; make a new one")

    def __del__(self):
        if not getattr(self, "closed", True):
            self.close()


__all__ = ["DualArmVectorEnv", "default_threads", "resolve_threads", "usable_cpus"]
