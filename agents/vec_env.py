"""Stable-Baselines3's ``VecEnv`` over the batched native vector env.

:class:`BatchedVecEnv` steps its N envs in one call (:class:`dualarm_gym.envs.DualArmVectorEnv`,
native threads, the GIL released) and speaks SB3's conventions exactly as ``DummyVecEnv`` over
``gym.make`` envs does: ``done = terminated or truncated``, an env that is done is reset in the
same step with its last observation in ``info["terminal_observation"]``,
``info["TimeLimit.truncated"]``, one ``info`` dict per env, float32 rewards, seeds from
:meth:`seed` (env ``i`` gets ``seed + i``) used by the next :meth:`reset`. The tests hold it to a
``DummyVecEnv`` step for step. Wrap it in ``VecMonitor`` for episode statistics.

With ``hold = k`` one :meth:`step` holds each env's action for ``k`` control cycles, stepped
natively in turn, and returns their summed reward (frame skipping, a policy deciding every ``k``
cycles); an env whose episode ends within them stops there, its last cycle's ``info`` returned.

With ``infos="ends"`` only the envs whose episode ended get their ``info`` (the others an empty
dict): PPO's batched rollouts (:mod:`dualarm_gym.agents.batched_rollouts`) read nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

import dualarm_gym  # noqa: F401  (registers the env ids)
from dualarm_gym.agents.observations import check_hold
from dualarm_gym.envs.vector import DualArmVectorEnv
from dualarm_gym.errors import ConfigError, choice_error

INFOS = ("all", "ends")  # BatchedVecEnv's infos
STAGGERS = ("ahead", "cut")  # BatchedVecEnv's stagger (False: none; True: "ahead")
_NO_CUT = np.iinfo(np.int64).max  # the step count of an episode that is not cut short


class BatchedVecEnv(VecEnv):
    """SB3's ``VecEnv`` API over a :class:`~dualarm_gym.envs.DualArmVectorEnv`.

    Args:
        env_id: a registered dual-arm env id.
        num_envs: number of envs.
        env_kwargs: the env's keyword arguments (``gym.make(env_id, **env_kwargs)``).
        n_threads: native threads (default: the usable cores, at most ``num_envs``).
        threading: ``"pool"`` or ``"spawn"`` (:class:`dualarm_gym.native.BatchStep`).
        stagger: spread the envs over the episode after each :meth:`reset`, env ``i`` by
            ``a_i = i * max_steps // num_envs`` steps, instead of all at the same instant of it.
            The envs' episodes all last ``max_steps``, so without it every rollout of a few steps
            per env holds N samples of one moment of the task (measured: PPO learns the table task
            much more slowly so). ``"ahead"`` (or ``True``): env ``i`` first takes ``a_i`` steps
            of the analytic controller (zero action) that the caller does not see. ``"cut"``: env
            ``i``'s first episode is cut short after ``max_steps - a_i`` steps, a time limit
            (``TimeLimit.truncated``), so the spread costs no steps the caller does not see. Off
            (``False``): exactly ``DummyVecEnv``'s episodes.
        hold: control cycles each action is held (1: one cycle per step, ``DummyVecEnv``'s steps).
        infos: ``"all"``, an ``info`` per env per step (``DummyVecEnv``'s); ``"ends"``, only for
            the envs whose episode ended in the step, an empty dict for the others.
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        env_kwargs: dict[str, Any] | None = None,
        n_threads: int | None = None,
        threading: str = "pool",
        stagger: bool | str = False,
        hold: int = 1,
        infos: str = "all",
    ):
        venv = gym.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            n_threads=n_threads,
            threading=threading,
            **(env_kwargs or {}),
        )
        assert isinstance(venv, DualArmVectorEnv)  # the vector entry point of every dual-arm id
        self.venv = venv
        super().__init__(num_envs, venv.single_observation_space, venv.single_action_space)
        self.metadata = dict(venv.envs[0].metadata)
        if stagger is True:
            stagger = "ahead"
        if stagger is not False and stagger not in STAGGERS:
            raise ConfigError(
                f"unknown BatchedVecEnv stagger {stagger!r}; valid choices: False, True (= 'ahead'), "
                f"{', '.join(map(repr, STAGGERS))}"
            )
        self.stagger = stagger
        self._cut_at = np.full(num_envs, _NO_CUT)  # each env's first episode's cut
        self.hold = check_hold(hold, "BatchedVecEnv")
        if infos not in INFOS:
            raise choice_error("BatchedVecEnv infos", infos, INFOS)
        self.infos = infos
        self._actions: np.ndarray | None = None

    @property
    def envs(self) -> list[gym.Env]:
        """The sub-envs (:class:`~dualarm_gym.envs.DualArmEnv`)."""
        return list(self.venv.envs)

    def reset(self):
        for i in range(self.num_envs):
            options = self._options[i] or None
            self.reset_infos[i] = self.venv.reset_env(i, seed=self._seeds[i], options=options)
        self._reset_seeds()
        self._reset_options()
        if self.stagger == "ahead":
            self._spread_over_the_episode()
        elif self.stagger == "cut":
            ahead, max_steps = self._offsets()
            self._cut_at[:] = np.where(ahead > 0, max_steps - ahead, _NO_CUT)
        return self.venv.observations.copy()

    def _offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """Each env's place in the episode after the stagger, ``i * max_steps // N`` steps, and
        each env's ``max_steps``."""
        max_steps = np.array([env.max_steps for env in self.venv.envs])
        return np.arange(self.num_envs) * max_steps // self.num_envs, max_steps

    def _spread_over_the_episode(self) -> None:
        venv = self.venv
        ahead = self._offsets()[0]
        zero = np.zeros((self.num_envs, *self.action_space.shape))
        for k in range(int(ahead.max())):
            venv.step_batch(zero, k < ahead)
            for i in map(int, np.flatnonzero(venv.terminations & (k < ahead))):  # diverged: start over
                self.reset_infos[i] = venv.reset_env(i)
                ahead[i] = 0

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        venv = self.venv
        venv.step_batch(self._actions)
        cut = self._cut_at
        if self.hold == 1:
            rewards = venv.rewards.astype(np.float32)
        else:  # the same actions again, each env until its episode ends (or is cut) or the hold is over
            summed, going = venv.rewards.copy(), ~(venv.terminations | venv.truncations)
            going &= venv.step_counts < cut
            for _ in range(self.hold - 1):
                if not going.any():
                    break
                venv.step_batch(self._actions, None if going.all() else going)
                summed[going] += venv.rewards[going]
                going &= ~(venv.terminations | venv.truncations) & (venv.step_counts < cut)
            rewards = summed.astype(np.float32)
        obs = venv.observations.copy()
        truncated = venv.truncations
        if self.stagger == "cut":  # a first episode cut short: a time limit of its own
            cutting = venv.step_counts >= cut
            if cutting.any():
                truncated = truncated | (cutting & ~venv.terminations)
                cut[cutting] = _NO_CUT
        dones = truncated | venv.terminations
        if self.infos == "all":
            infos = venv.env_infos()
            for i, info in enumerate(infos):
                # SB3 bootstraps the value of a time limit's last state, not of a terminated one
                info["TimeLimit.truncated"] = bool(truncated[i])
        else:
            infos = [{} for _ in range(self.num_envs)]
        for i in map(int, np.flatnonzero(dones)):
            if self.infos != "all":
                infos[i] = venv.env_info(i)
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            infos[i]["terminal_observation"] = obs[i].copy()
            self.reset_infos[i] = venv.reset_env(i)
            obs[i] = venv.observations[i]
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [env.render() for env in self.venv.envs]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.venv.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs):
        return [
            getattr(self.venv.envs[i], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # the sub-envs are bare DualArmEnvs
