"""PPO set up for a strong base controller (the residual-RL recipe of Silver et al. 2018 and
Johannink et al. 2019): the zero-initialised residual, a critic burn-in, a per-entry exploration,
and the choice of ``best/`` on paired validation episodes with the zero action as a candidate.

Each piece is a :class:`~dualarm_gym.agents.run_config.PPOSettings` field (``zero_init``,
``critic_burn_in``, ``log_std_init`` as a list, ``fixed_eval_seeds``, ``lr_schedule``,
``target_kl``); :mod:`dualarm_gym.agents.training` applies them through the functions here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dualarm_gym.agents.run_config import PPOSettings
from dualarm_gym.errors import DualArmError


def learning_rate(ppo: PPOSettings, total_timesteps: int) -> Any:
    """PPO's ``learning_rate``: the number, or for ``lr_schedule: linear`` SB3's schedule of the
    progress remaining (1 at the start of the run, 0 at its total), ``lr * progress``."""
    if ppo.lr_schedule == "constant":
        return ppo.learning_rate
    return _Linear(ppo.learning_rate)


class _Linear:
    """``lr * progress_remaining`` (a class, not a lambda, so that a saved model pickles it plainly)."""

    def __init__(self, lr: float):
        self.lr = float(lr)

    def __call__(self, progress_remaining: float) -> float:
        return self.lr * float(progress_remaining)


def log_std_start(ppo: PPOSettings) -> float:
    """The ``log_std_init`` SB3 builds the policy with (the first entry of a per-entry list;
    :func:`initialise` then sets each entry)."""
    value = ppo.log_std_init
    return float(value[0]) if isinstance(value, tuple) else float(value)


def initialise(model, ppo: PPOSettings) -> None:
    """Apply the settings that act on a new policy: a per-entry ``log_std_init``, and with
    ``zero_init`` the policy's last layer at zero, so that its mean is the zero action (the
    analytic controller) whatever it observes.

    Raises:
        DualArmError: a per-entry ``log_std_init`` whose length is not the action's.
    """
    import torch

    policy = model.policy
    if isinstance(ppo.log_std_init, tuple):
        log_std = getattr(policy, "log_std", None)
        n = int(np.prod(model.action_space.shape))
        if log_std is None or log_std.numel() != len(ppo.log_std_init):
            raise DualArmError(
                f"log_std_init has {len(ppo.log_std_init)} entries; this policy's action has {n}: "
                "give one per action entry, or one number"
            )
        with torch.no_grad():
            log_std.copy_(torch.tensor(ppo.log_std_init, dtype=log_std.dtype))
    if ppo.zero_init:
        with torch.no_grad():
            policy.action_net.weight.zero_()
            policy.action_net.bias.zero_()


def actor_parameters(model) -> list:
    """The policy's own parameters (its MLP, last layer and log std), not the critic's."""
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if getattr(policy, "log_std", None) is not None:
        params.append(policy.log_std)
    return params


def callbacks(ppo: PPOSettings) -> list:
    """The callbacks the settings add to training (the critic burn-in, the updates' threads)."""
    return _burn_in(ppo) + _update_threads(ppo)


def _update_threads(ppo: PPOSettings) -> list:
    """``torch_threads`` torch threads in PPO's updates only, one in the rollouts (the policy's
    forward passes, the evaluations): there the env's native threads hold every core, and a
    second torch thread fights them for one (``train/hyperparams/ppo_fast.yml``). The updates
    run between rollouts, while the env threads wait."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    if ppo.torch_threads == 1:
        return []

    class UpdateThreads(BaseCallback):
        def _on_rollout_start(self) -> None:
            torch.set_num_threads(1)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(ppo.torch_threads)

        def _on_training_end(self) -> None:
            torch.set_num_threads(1)

        def _on_step(self) -> bool:
            return True

    return [UpdateThreads()]


def _burn_in(ppo: PPOSettings) -> list:
    from stable_baselines3.common.callbacks import BaseCallback

    if ppo.critic_burn_in <= 0:
        return []

    class CriticBurnIn(BaseCallback):
        """Before each update: the actor's parameters take no gradient while the run has fewer
        than ``critic_burn_in`` env steps, so that the update fits the critic alone."""

        def _on_rollout_end(self) -> None:
            frozen = self.model.num_timesteps < ppo.critic_burn_in
            for p in actor_parameters(self.model):
                p.requires_grad_(not frozen)

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            for p in actor_parameters(self.model):
                p.requires_grad_(True)

    return [CriticBurnIn()]


# The validation episodes of fixed_eval_seeds: the same for every run, so that runs of other
# training seeds are chosen between on the same episodes; far from any training run's seeds (the
# seed and the next n_envs) and from the evaluation's (1000-1029, 2000-2029).
VALIDATION_SEED = 20_000


def evaluation_callback(ppo: PPOSettings, eval_env, **kwargs):
    """SB3's ``EvalCallback`` on ``eval_env``; with ``fixed_eval_seeds`` every evaluation reseeds
    the env to :data:`VALIDATION_SEED` first (the same episodes in every evaluation and every
    run: a paired choice of ``best/``), else each goes on with the env's next episodes; with
    ``zero_init`` a run's first evaluation is made at step 0, on the zero action, so that
    ``best/`` is replaced only by a policy that beats the analytic controller there. With both,
    an evaluation is skipped while the policy is still the zero action (its last layer at zero:
    the critic burn-in): on the same episodes it would give the zero action's score again, which
    cannot replace ``best/``."""
    from stable_baselines3.common.callbacks import EvalCallback

    class Evaluation(EvalCallback):
        def _on_training_start(self) -> None:
            super()._on_training_start()
            if ppo.zero_init and self.num_timesteps == 0 and self.eval_freq > 0:
                self._evaluate()

        def _evaluate(self) -> bool:
            if ppo.fixed_eval_seeds:
                self.eval_env.seed(VALIDATION_SEED)
            return super()._on_step()

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                if self._scored_as_zero_action():
                    return True
                return self._evaluate()
            return True

        def _scored_as_zero_action(self) -> bool:
            """The policy is still the zero action and has been scored as it on these episodes."""
            if not (ppo.zero_init and ppo.fixed_eval_seeds) or self.best_mean_reward == -np.inf:
                return False
            net = self.model.policy.action_net
            return not (bool(net.weight.any()) or bool(net.bias.any()))

    return Evaluation(eval_env, **kwargs)
