"""The asymmetric actor-critic: a critic that sees the drawn conditions, a policy that does not.

In simulation the randomised conditions of an episode (:mod:`dualarm_gym.conditions`: the
surface's stiffness and place, the command delay, the F/T bias, ...) are known. A value function
that sees them can tell a hard episode from a bad action, which the robot's own readings often
cannot; the policy that is shipped must still act on what the robot senses alone (Pinto et al.
2018, "Asymmetric actor critic for image-based robot learning").

:class:`VecPrivilegedObservation` appends the episode's conditions
(:meth:`~dualarm_gym.conditions.Conditions.features`, in [-1, 1]) to each observation of a vector
env, *after* the robot's entries. :class:`AsymmetricActorCriticPolicy` is SB3's
``ActorCriticPolicy`` whose actor network takes only the first ``obs_dim - n_private`` entries of
that observation, and whose critic takes all of them. The saved agent records ``n_private``
(``agent.json``'s ``privileged_features``); :class:`~dualarm_gym.agents.ResidualPPOAgent` then
accepts the robot's observation alone and fills the private part with zeros, which the actor
never reads.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from dualarm_gym.conditions import Conditions
from dualarm_gym.errors import DualArmError

__all__ = ["POLICIES", "AsymmetricActorCriticPolicy", "TeacherPolicy", "VecPrivilegedObservation"]

LATENT_DIM = 8  # the teacher's encoding of the conditions (RMA's extrinsics z)


class VecPrivilegedObservation(VecEnvWrapper):
    """A vector env's observations with the episode's drawn conditions appended.

    The conditions are read from each sub-env's reset info (``info["conditions"]``) when it starts
    an episode; an episode's ``terminal_observation`` carries that episode's conditions.

    Args:
        venv: the vector env of dual-arm envs with randomised conditions (``conditions=...``).
        conditions: the envs' :class:`~dualarm_gym.conditions.Conditions` (``env.config.conditions``).
    """

    def __init__(self, venv: VecEnv, conditions: Conditions):
        n = conditions.n_features
        if n == 0:
            raise DualArmError(
                "privileged training needs randomised conditions to show: make the env with "
                "conditions='all' (or a dict of ranges), not conditions=None"
            )
        space = venv.observation_space
        assert isinstance(space, spaces.Box) and len(space.shape) == 1
        observation_space = spaces.Box(
            np.concatenate([space.low, -np.ones(n)]).astype(np.float32),
            np.concatenate([space.high, np.ones(n)]).astype(np.float32),
            dtype=np.float32,
        )
        super().__init__(venv, observation_space=observation_space)
        self.conditions = conditions
        self.n_private = n
        self._private = np.zeros((self.num_envs, n), dtype=np.float32)

    def _read(self, i: int) -> None:
        info = self.venv.unwrapped.reset_infos[i]
        if "conditions" not in info:
            raise DualArmError(f"env {i} reported no conditions at its reset (info keys: {sorted(info)})")
        self._private[i] = self.conditions.features(info["conditions"])

    def reset(self):
        obs = self.venv.reset()
        for i in range(self.num_envs):
            self._read(i)
        return np.concatenate([obs, self._private], axis=1).astype(np.float32)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in map(int, np.flatnonzero(dones)):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:  # the ended episode's own conditions
                infos[i]["terminal_observation"] = np.concatenate([terminal, self._private[i]]).astype(
                    np.float32
                )
            self._read(i)
        return np.concatenate([obs, self._private], axis=1).astype(np.float32), rewards, dones, infos


def _mlp(width_in: int, dims, activation_fn) -> tuple[torch.nn.Sequential, int]:
    layers: list[torch.nn.Module] = []
    last = width_in
    for width in dims:
        layers += [torch.nn.Linear(last, width), activation_fn()]
        last = width
    return torch.nn.Sequential(*layers), last


class _ObservedActorExtractor(MlpExtractor):
    """SB3's ``MlpExtractor`` whose policy network reads the first ``feature_dim - n_private``
    features only; the value network reads them all."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, n_private: int):
        super().__init__(feature_dim, net_arch, activation_fn, device)
        self.n_observed = feature_dim - n_private
        dims = net_arch.get("pi", []) if isinstance(net_arch, dict) else net_arch
        self.policy_net, self.latent_dim_pi = _mlp(self._actor_input(n_private), dims, activation_fn)
        self.policy_net.to(get_device(device))

    def _actor_input(self, n_private: int) -> int:
        return self.n_observed

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[..., : self.n_observed])


class _TeacherExtractor(_ObservedActorExtractor):
    """The RMA teacher's: the policy network reads the robot's features and an encoding
    ``z = tanh(W e + b)`` of the conditions ``e`` (:data:`LATENT_DIM` values); the value network
    reads all features."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, n_private: int):
        super().__init__(feature_dim, net_arch, activation_fn, device, n_private)
        self.encoder = torch.nn.Sequential(torch.nn.Linear(n_private, LATENT_DIM), torch.nn.Tanh())
        self.encoder.to(get_device(device))

    def _actor_input(self, n_private: int) -> int:
        return self.n_observed + LATENT_DIM

    def encode(self, private: torch.Tensor) -> torch.Tensor:
        """RMA's extrinsics ``z`` of the (normalised) conditions' features."""
        return self.encoder(private)

    def forward_with(self, observed: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The policy network's latent from the robot's features and a given ``z`` (a student's)."""
        return self.policy_net(torch.cat([observed, z], dim=-1))

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        observed, private = features[..., : self.n_observed], features[..., self.n_observed :]
        return self.forward_with(observed, self.encode(private))


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` (MLP) whose actor sees the observation less its last ``n_private``
    entries, and whose critic sees all of it.

    Args:
        n_private: how many trailing observation entries only the critic sees (> 0, and fewer
            than the observation has).
        *args, **kwargs: those of ``ActorCriticPolicy``.
    """

    def __init__(self, *args, n_private: int, **kwargs):
        observation_space = args[0] if args else kwargs["observation_space"]
        size = int(np.prod(observation_space.shape))
        if not 0 < int(n_private) < size:
            raise DualArmError(
                f"n_private must be in [1, {size - 1}] for observations of size {size}, got {n_private}"
            )
        self.n_private = int(n_private)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _ObservedActorExtractor(
            self.features_dim, self.net_arch, self.activation_fn, self.device, self.n_private
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "n_private": self.n_private}


class TeacherPolicy(AsymmetricActorCriticPolicy):
    """The RMA teacher (Kumar et al. 2021, "RMA: Rapid Motor Adaptation for legged robots"): its
    actor sees the robot's observation and an encoding ``z`` of the drawn conditions, its critic
    all of it. Not a policy for a robot: a student (:mod:`dualarm_gym.agents.adaptation`) learns to
    infer ``z`` from its history."""

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _TeacherExtractor(
            self.features_dim, self.net_arch, self.activation_fn, self.device, self.n_private
        )


# PPOSettings.privileged -> the policy class
POLICIES = {"critic": AsymmetricActorCriticPolicy, "teacher": TeacherPolicy}
