"""A fallback to the analytic controller: a learned policy that hands over to the zero action, for
the rest of the episode, once what it senses leaves what it saw in training or its contact
starts to oscillate.

Fitted on the policy's own rollouts of validation episodes of the training conditions
(:data:`~dualarm_gym.agents.residual_setup.VALIDATION_SEED` on), it records:

* the range of each task-space entry of the observation it met there (relative pose error, twist,
  F/T wrench: :data:`WATCHED`), widened by :data:`MARGIN` of its width on each side;
* the largest standard deviation of the force error (desired force minus the F/T reading along
  ``y_R``) over any :data:`WINDOW_SECONDS` window after the force ramp, times :data:`OSCILLATION`.

An observation outside a range, or a window of larger spread, switches the episode to the zero
action (latched until the next episode start). The file ``fallback.json`` beside a policy's files
makes ``agents.load`` return the policy wrapped so; its fingerprint is part of the agent's
(``python -m dualarm_gym.experiments.fallback`` fits and writes it).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from dualarm_gym.errors import DualArmError

FALLBACK_FORMAT = "dualarm_gym fallback 1"
WATCHED = slice(0, 18)  # rel_pos_error, rel_rot_error, rel_twist, wrench (layout.OBSERVATION's order)
_F_Y, _F_DES = 13, 18
MARGIN = 0.5
WINDOW_SECONDS = 0.25
OSCILLATION = 2.0


class FallbackAgent:
    """``agent`` with the fallback of ``bounds`` (:func:`fit`); other attributes are the agent's.

    Attributes:
        fell_back: whether the current episode has switched to the zero action, and at which step.
    """

    def __init__(self, agent, bounds: dict[str, Any]):
        if bounds.get("format") != FALLBACK_FORMAT:
            raise DualArmError(
                f"not a fallback's bounds (format {FALLBACK_FORMAT!r}): {bounds.get('format')!r}"
            )
        self.agent, self.bounds = agent, bounds
        self._lo, self._hi = np.asarray(bounds["low"]), np.asarray(bounds["high"])
        self._window = int(bounds["window_steps"])
        self._ramp = int(bounds["ramp_steps"])
        self._max_std = float(bounds["max_force_error_std"])
        self._reset()

    def __getattr__(self, name: str):
        return getattr(self.__dict__["agent"], name)

    def _reset(self) -> None:
        self.fell_back: int | None = None
        self._step = 0
        self._errors: deque[float] = deque(maxlen=self._window)

    def should_fall_back(self, obs: np.ndarray) -> bool:
        """Whether ``obs`` (one observation) leaves the fitted ranges or ends an oscillating window."""
        watched = obs[WATCHED]
        if np.any(watched < self._lo) or np.any(watched > self._hi):
            return True
        if self._step >= self._ramp:
            self._errors.append(float(obs[_F_DES] - obs[_F_Y]))
            if len(self._errors) == self._window and float(np.std(self._errors)) > self._max_std:
                return True
        return False

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs, dtype=float)
        if obs.ndim != 1:
            raise DualArmError(f"the fallback acts on one observation at a time, got shape {obs.shape}")
        if episode_start is not None and bool(np.asarray(episode_start).any()):
            self._reset()
        if self.fell_back is None and self.should_fall_back(obs):
            self.fell_back = self._step
        self._step += 1
        action, state = self.agent.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        if self.fell_back is not None:
            return np.zeros_like(action), state
        return action, state

    def __repr__(self) -> str:
        return f"FallbackAgent({self.agent!r})"


def fit(agent, env_id: str, env_kwargs: dict[str, Any], episodes: int = 8) -> dict[str, Any]:
    """The bounds of ``agent``'s own rollouts on ``episodes`` validation episodes of the training
    conditions (deterministic actions)."""
    import gymnasium as gym

    from dualarm_gym.agents.residual_setup import VALIDATION_SEED

    # the training conditions (where the env has randomised ones)
    kwargs = (
        {**env_kwargs, "split": "train"} if env_kwargs.get("conditions") not in (None, "none") else env_kwargs
    )
    env = gym.make(env_id, **kwargs)
    dt = env.unwrapped.dt
    window, ramp = max(2, int(round(WINDOW_SECONDS / dt))), int(round(env.unwrapped.task.force_ramp / dt))
    watched, stds = [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=VALIDATION_SEED + k)
            errors = []
            start, state = np.ones(1, dtype=bool), None
            for step in range(env.unwrapped.max_steps):
                watched.append(np.asarray(obs[WATCHED], dtype=float))
                if step >= ramp:
                    errors.append(float(obs[_F_DES] - obs[_F_Y]))
                # its state passed back, as the evaluation does (a held schedule keeps its action there)
                action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
                start = np.zeros(1, dtype=bool)
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            e = np.asarray(errors)
            if len(e) >= window:
                stds.append(float(np.lib.stride_tricks.sliding_window_view(e, window).std(axis=1).max()))
    finally:
        env.close()
    w = np.asarray(watched)
    lo, hi = w.min(axis=0), w.max(axis=0)
    width = np.maximum(hi - lo, 1e-6)
    return {
        "format": FALLBACK_FORMAT,
        "episodes": episodes,
        "validation_seed": VALIDATION_SEED,
        "low": (lo - MARGIN * width).tolist(),
        "high": (hi + MARGIN * width).tolist(),
        "window_steps": window,
        "ramp_steps": ramp,
        "max_force_error_std": OSCILLATION * max(stds, default=0.0),
    }
