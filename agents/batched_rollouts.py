"""PPO's rollouts collected with one forward pass of the critic per rollout, not one per step
(``rollouts: batched`` in a hyperparameter file).

SB3's ``collect_rollouts`` runs the whole policy through torch once per step of the vector env:
the actor, the critic, a ``Normal`` distribution, its sample and its log-probability, for the 32
envs at once. Beside the batched env's native step that work is large (1.5 ms against 2.5 ms per
step on 2 cores, docs/training_rates.md), and most of it is torch's fixed cost per operation,
paid on cold caches between two native steps.

:class:`BatchedRolloutPPO` collects the same rollouts with less of it:

- the action is the policy's mean, computed in numpy from the actor's weights (copied once per
  rollout: they do not change within one), plus ``exp(log_std)`` times a standard normal draw
  made for the whole rollout at once from torch's generator (``torch.randn``, so that a seed gives
  one run);
- the values, the log-probabilities of the actions taken and the values of the time-limited
  episodes' last observations are computed after the rollout, in one pass of SB3's own policy
  over all of its observations (``evaluate_actions``, ``predict_values``);
- the batched env builds an ``info`` dict only for the envs whose episode ended
  (:class:`~dualarm_gym.agents.vec_env.BatchedVecEnv`'s ``infos="ends"``): the others are empty,
  and nothing in training reads them;
- each step of ``VecNormalize(VecMonitor(BatchedVecEnv))`` is :class:`_Step`: what the two
  wrappers' ``step_wait`` do, in one function, the statistics updated by the same numpy
  operations as SB3's ``RunningMeanStd.update`` (the same numbers to the bit, without its
  Python layers).

The deterministic action of a batch (``predict(obs, deterministic=True)``, what the evaluations
of the model selection ask for at each step of their batched envs) is the same numpy mean,
clipped to the action space as SB3 clips it; any other ``predict`` is SB3's.

Everything else is SB3's: the callbacks see each step, time limits are bootstrapped with the
critic's value of the last observation (SB3's issue #633), the buffer's returns and advantages
are SB3's GAE, and the updates are PPO's ``train``. The draws are SB3's own too: for a seed,
``torch.randn`` over the rollout gives the stream that SB3's ``Normal`` samples draw step by
step. The rollout is the one SB3 would collect for the same draws, to float32 rounding
(``tests/test_batched_rollouts.py`` holds it to SB3's own ``collect_rollouts`` step by step).
Built for PPO's memoryless MLP policy with a Gaussian action (no gSDE, no window, no LSTM, no
privileged critic) over the batched env.
"""

from __future__ import annotations

import time

import numpy as np

from dualarm_gym.errors import DualArmError


def _ppo_class():
    from stable_baselines3 import PPO

    class BatchedRolloutPPO(PPO):
        """SB3's PPO whose rollouts are collected as the module says; its updates are PPO's own."""

        def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
            return collect(self, env, callback, rollout_buffer, n_rollout_steps)

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            """SB3's ``predict``; a deterministic action for a batch of observations (the
            evaluations' model selection) is the actor's mean in numpy, clipped to the action
            space as SB3 clips it."""
            batch = isinstance(observation, np.ndarray) and observation.ndim == 2
            if deterministic and state is None and batch:
                actions = self._numpy_actor().mean(observation)
                return np.clip(actions, self.action_space.low, self.action_space.high), None
            return super().predict(observation, state, episode_start, deterministic)

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "_numpy_actor_cache"]  # a copy of the policy

        def _numpy_actor(self) -> NumpyActor:
            """The policy's :class:`NumpyActor`, copied again only once its weights have changed
            (an update, a load, an edit in place: each bumps a tensor's version) or the policy is
            another: an evaluation's 1250 steps copy it once, not 1250 times."""
            policy = self.policy
            net = policy.mlp_extractor.policy_net
            params = (*net.parameters(), *policy.action_net.parameters(), policy.log_std)
            key = (id(policy), tuple((p.data_ptr(), p._version) for p in params))
            cached = getattr(self, "_numpy_actor_cache", None)
            if cached is None or cached[0] != key:
                cached = self._numpy_actor_cache = (key, NumpyActor(policy))
            return cached[1]

    return BatchedRolloutPPO


def ppo_class():
    """:class:`BatchedRolloutPPO` (a subclass of SB3's ``PPO``, made on first use so that this
    module imports without stable-baselines3)."""
    global _CLASS
    if _CLASS is None:
        _CLASS = _ppo_class()
    return _CLASS


_CLASS = None


class NumpyActor:
    """The policy's Gaussian mean as numpy: the actor's MLP and its last layer, the weights copied
    from torch (float32, as torch computes them)."""

    def __init__(self, policy):
        import torch

        check_policy(policy)
        linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        linears.append(policy.action_net)
        self.layers = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in linears]
        activation = policy.activation_fn
        self.activation = np.tanh if activation is torch.nn.Tanh else _relu
        self.std = policy.log_std.detach().exp().numpy()  # torch's exp, SB3's std to the bit

    def mean(self, obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32)
        for weight, bias in self.layers[:-1]:
            h = self.activation(h @ weight + bias)
        weight, bias = self.layers[-1]
        return h @ weight + bias


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0, out=x)


def check_policy(policy) -> None:
    """A policy :func:`collect` can act for: SB3's MLP ``ActorCriticPolicy``, a Gaussian action
    without gSDE, features flattened, tanh or ReLU between the layers."""
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    ok = (
        type(policy) is ActorCriticPolicy
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and isinstance(policy.pi_features_extractor, FlattenExtractor)
        and policy.activation_fn in (torch.nn.Tanh, torch.nn.ReLU)
        and not policy.squash_output
    )
    if not ok:
        raise DualArmError(
            f"rollouts 'batched' is built for PPO's MLP policy with a Gaussian action (tanh or ReLU, no "
            f"gSDE); this policy is a {type(policy).__name__}: set rollouts 'sb3'"
        )


def collect(model, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
    """``model.collect_rollouts``, as the module says: ``False`` where a callback stopped it."""
    import torch

    assert model._last_obs is not None, "no previous observation"
    if model.use_sde:
        raise DualArmError("rollouts 'batched' has no gSDE: set use_sde False or rollouts 'sb3'")
    model.policy.set_training_mode(False)
    rollout_buffer.reset()
    callback.on_rollout_start()
    actor = NumpyActor(model.policy)
    step = _Step(env)
    n_envs = env.num_envs
    noise = torch.randn((n_rollout_steps, n_envs, actor.std.size)).numpy()
    low, high = model.action_space.low, model.action_space.high
    buffer = rollout_buffer
    ends = []  # (step, env, normalised last observation) of each episode ended by its time limit
    n_steps = 0
    while n_steps < n_rollout_steps:
        actions = actor.mean(model._last_obs) + actor.std * noise[n_steps]
        clipped_actions = np.clip(actions, low, high)
        new_obs, rewards, dones, infos = step(clipped_actions)
        model.num_timesteps += n_envs
        callback.update_locals(locals())
        if not callback.on_step():
            return False
        ended = np.flatnonzero(dones)
        if ended.size:  # only an ended episode's info holds anything (infos="ends")
            model._update_info_buffer([infos[i] for i in ended], dones[ended])
        for i in map(int, ended):
            last = infos[i].get("terminal_observation")
            if last is not None and infos[i].get("TimeLimit.truncated", False):
                ends.append((n_steps, i, last))
        buffer.observations[n_steps] = model._last_obs
        buffer.actions[n_steps] = actions
        buffer.rewards[n_steps] = rewards
        buffer.episode_starts[n_steps] = model._last_episode_starts
        model._last_obs = new_obs
        model._last_episode_starts = dones
        n_steps += 1
    policy = model.policy
    with torch.no_grad():
        obs = torch.as_tensor(buffer.observations.reshape(n_steps * n_envs, *buffer.obs_shape))
        acts = torch.as_tensor(buffer.actions.reshape(n_steps * n_envs, buffer.action_dim))
        values, log_probs, _ = policy.evaluate_actions(obs, acts)
        buffer.values[:] = values.numpy().reshape(n_steps, n_envs)
        buffer.log_probs[:] = log_probs.numpy().reshape(n_steps, n_envs)
        if ends:
            last = torch.as_tensor(np.stack([o for _, _, o in ends]))
            for (k, i, _), value in zip(ends, policy.predict_values(last).numpy()[:, 0], strict=True):
                buffer.rewards[k, i] += model.gamma * value
        last_values = policy.predict_values(torch.as_tensor(new_obs))
    buffer.pos, buffer.full = buffer.buffer_size, True
    buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
    callback.update_locals(locals())
    callback.on_rollout_end()
    return True


class _Step:
    """``env.step(actions)`` of ``VecNormalize(VecMonitor(BatchedVecEnv))``: the monitor's episode
    returns and lengths, the normaliser's running statistics and its normalised observations and
    rewards, as SB3's two ``step_wait`` make them."""

    def __init__(self, env):
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        from dualarm_gym.agents.vec_env import BatchedVecEnv

        monitor = getattr(env, "venv", None)
        raw = getattr(monitor, "venv", None)
        if not (
            type(env) is VecNormalize
            and type(monitor) is VecMonitor
            and isinstance(raw, BatchedVecEnv)
            and raw.infos == "ends"
            and not isinstance(env.obs_rms, dict)
            and not monitor.info_keywords
            and monitor.results_writer is None
        ):
            raise DualArmError(
                "rollouts 'batched' steps VecNormalize(VecMonitor(BatchedVecEnv(infos='ends'))) (no "
                f"dict observations, no monitor file), got {_stack(env)}: set rollouts 'sb3'"
            )
        self.norm, self.monitor, self.raw = env, monitor, raw

    def __call__(self, actions: np.ndarray):
        norm, monitor, raw = self.norm, self.monitor, self.raw
        raw.step_async(actions)
        obs, rewards, dones, infos = raw.step_wait()
        monitor.episode_returns += rewards  # VecMonitor.step_wait
        monitor.episode_lengths += 1
        ended = np.flatnonzero(dones)
        for i in ended:
            info = infos[i].copy()
            info["episode"] = {"r": monitor.episode_returns[i], "l": monitor.episode_lengths[i],
                               "t": round(time.time() - monitor.t_start, 6)}  # fmt: skip
            monitor.episode_count += 1
            monitor.episode_returns[i] = 0
            monitor.episode_lengths[i] = 0
            infos[i] = info
        norm.old_obs, norm.old_reward = obs, rewards  # VecNormalize.step_wait
        if norm.training and norm.norm_obs:
            _update(norm.obs_rms, obs)
        if norm.norm_obs:
            obs = norm._normalize_obs(obs, norm.obs_rms).astype(np.float32)
        if norm.training:
            norm.returns = norm.returns * norm.gamma + rewards
            _update(norm.ret_rms, norm.returns)
        rewards = norm.normalize_reward(rewards)
        for i in ended:
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = norm.normalize_obs(infos[i]["terminal_observation"])
        norm.returns[dones] = 0
        return obs, rewards, dones, infos


def _update(rms, batch: np.ndarray) -> None:
    """``rms.update(batch)`` (SB3's ``RunningMeanStd``): ``np.mean`` and ``np.var`` over the
    first axis, by the operations numpy's own ``_mean`` and ``_var`` run."""
    n = batch.shape[0]
    mean = np.add.reduce(batch, axis=0) / n
    centred = batch - np.add.reduce(batch, axis=0, keepdims=True) / n
    var = np.add.reduce(np.multiply(centred, centred, out=centred), axis=0) / n
    rms.update_from_moments(mean, var, n)


def _stack(env) -> str:
    names = []
    while env is not None:
        names.append(type(env).__name__)
        env = getattr(env, "venv", None)
    return "(".join(names) + ")" * (len(names) - 1)
