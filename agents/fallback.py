"""A fallback to the analytic controller: a learned policy that hands over to the zero action, for
the rest of the episode, once what it senses leaves what it saw in training or its contact
starts to oscillate.

It probes first: for the first :data:`PROBE_SECONDS` of an episode it acts with the zero action
(the analytic controller) whatever the policy says, and watches each observation against the
ranges the zero action met on the validation episodes. One outside them switches the episode to
the zero action before the policy has acted at all, so that episode is the analytic
controller's own, step for step. Without the probe the policy acts from the first step, and on
an unseen condition that trips the ranges a fraction of a second in (a longer command delay on a
softly damped arm), its first steps have already sent the contact elsewhere.

Fitted on the policy's own rollouts (the probe included) of validation episodes of the training
conditions (:data:`~dualarm_gym.agents.residual_setup.VALIDATION_SEED` on), it records:

* the range of each task-space entry of the observation (relative pose error, twist, F/T wrench:
  :data:`WATCHED`) over the probe, on :data:`PROBE_EPISODES` of them, and apart from it over the
  rest of the policy's episodes, each widened by :data:`MARGIN` of its width on each side;
* the largest standard deviation of the force error (desired force minus the F/T reading along
  ``y_R``) over any :data:`WINDOW_SECONDS` window after the force ramp, times :data:`OSCILLATION`.

An observation outside its range, or a window of larger spread, switches the episode to the zero
action (latched until the next episode start). Where the probe costs the policy on the validation
episodes themselves (a policy whose first fraction of a second matters), it is left out:
:func:`dualarm_gym.experiments.fallback.make` chooses. Bounds of format
``"dualarm_gym fallback 1"`` (written before the probe) have none and are read as such. The file
``fallback.json`` beside a policy's files makes ``agents.load`` return the policy wrapped so; its
fingerprint is part of the agent's (``python -m dualarm_gym.experiments.fallback`` fits and
writes it).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from dualarm_gym.errors import DualArmError

FALLBACK_FORMAT = "dualarm_gym fallback 2"
_NO_PROBE_FORMAT = "dualarm_gym fallback 1"
WATCHED = slice(0, 18)  # rel_pos_error, rel_rot_error, rel_twist, wrench (layout.OBSERVATION's order)
_F_Y, _F_DES = 13, 18
MARGIN = 0.5
WINDOW_SECONDS = 0.25
OSCILLATION = 2.0
PROBE_SECONDS = 0.5
PROBE_EPISODES = 256


class FallbackAgent:
    """``agent`` with the fallback of ``bounds`` (:func:`fit`); other attributes are the agent's.

    Attributes:
        fell_back: whether the current episode has switched to the zero action, and at which step
            (a step inside the probe: the policy never acted in it).
    """

    def __init__(self, agent, bounds: dict[str, Any]):
        if bounds.get("format") not in (FALLBACK_FORMAT, _NO_PROBE_FORMAT):
            raise DualArmError(
                f"not a fallback's bounds (format {FALLBACK_FORMAT!r} or {_NO_PROBE_FORMAT!r}): "
                f"{bounds.get('format')!r}"
            )
        self.agent, self.bounds = agent, bounds
        self._lo, self._hi = np.asarray(bounds["low"]), np.asarray(bounds["high"])
        self._probe = int(bounds.get("probe_steps", 0))
        if self._probe:
            self._probe_lo, self._probe_hi = np.asarray(bounds["probe_low"]), np.asarray(bounds["probe_high"])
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
        """Whether ``obs`` (one observation) leaves the fitted ranges (the probe's in the probe) or
        ends an oscillating window."""
        watched = obs[WATCHED]
        lo, hi = (self._probe_lo, self._probe_hi) if self._step < self._probe else (self._lo, self._hi)
        if np.any(watched < lo) or np.any(watched > hi):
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
        probing = self._step < self._probe
        self._step += 1
        # asked in the probe too: a held or recurrent policy's state runs on as it would
        action, state = self.agent.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        if self.fell_back is not None or probing:
            return np.zeros_like(action), state
        return action, state

    def __repr__(self) -> str:
        return f"FallbackAgent({self.agent!r})"


def validation_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` on the training conditions (where the env has randomised ones): the
    validation episodes' env."""
    if env_kwargs.get("conditions") in (None, "none"):
        return env_kwargs
    return {**env_kwargs, "split": "train"}


def fit(
    agent,
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int = 8,
    probe_seconds: float = PROBE_SECONDS,
    probe_episodes: int = PROBE_EPISODES,
) -> dict[str, Any]:
    """The bounds of ``agent``'s own rollouts on ``episodes`` validation episodes of the training
    conditions (deterministic actions), the zero action in the first ``probe_seconds`` (0: no
    probe); the probe's ranges over the first ``probe_episodes`` validation episodes (the probe
    is the zero action's: it costs a fraction of a second each, and its ranges, at the contact's
    onset, need the training conditions' spread)."""
    import gymnasium as gym

    from dualarm_gym.agents.residual_setup import VALIDATION_SEED

    env = gym.make(env_id, **validation_kwargs(env_kwargs))
    dt = env.unwrapped.dt
    window, ramp = max(2, int(round(WINDOW_SECONDS / dt))), int(round(env.unwrapped.task.force_ramp / dt))
    probe = int(round(probe_seconds / dt)) if np.isfinite(probe_seconds) else -1
    if probe_seconds < 0 or not 0 <= probe < env.unwrapped.max_steps:
        env.close()
        raise DualArmError(
            f"probe_seconds must be at least 0 and shorter than the episode "
            f"({env.unwrapped.max_steps * dt:g} s), got {probe_seconds}"
        )
    watched, probed, stds = [], [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=VALIDATION_SEED + k)
            errors = []
            start, state = np.ones(1, dtype=bool), None
            for step in range(env.unwrapped.max_steps):
                (probed if step < probe else watched).append(np.asarray(obs[WATCHED], dtype=float))
                if step >= ramp:
                    errors.append(float(obs[_F_DES] - obs[_F_Y]))
                # its state passed back, as the evaluation does (a held schedule keeps its action there)
                action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
                start = np.zeros(1, dtype=bool)
                if step < probe:
                    action = np.zeros_like(action)
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            e = np.asarray(errors)
            if len(e) >= window:
                stds.append(float(np.lib.stride_tricks.sliding_window_view(e, window).std(axis=1).max()))
        zero = np.zeros(env.action_space.shape)
        for k in range(episodes, max(episodes, probe_episodes) if probe else 0):  # the probe alone, on more
            obs, _ = env.reset(seed=VALIDATION_SEED + k)
            for _ in range(probe):
                probed.append(np.asarray(obs[WATCHED], dtype=float))
                obs, _, terminated, truncated, _ = env.step(zero)
                if terminated or truncated:
                    break
    finally:
        env.close()
    low, high = _ranges(watched, "after the probe")
    out = {
        "format": FALLBACK_FORMAT,
        "episodes": episodes,
        "validation_seed": VALIDATION_SEED,
        "low": low,
        "high": high,
        "probe_steps": probe,
        "probe_episodes": max(episodes, probe_episodes) if probe else 0,
        "window_steps": window,
        "ramp_steps": ramp,
        "max_force_error_std": OSCILLATION * max(stds, default=0.0),
    }
    if probe:
        out["probe_low"], out["probe_high"] = _ranges(probed, "in the probe")
    return out


def _ranges(watched: list[np.ndarray], where: str) -> tuple[list[float], list[float]]:
    """Each entry's range over ``watched``, widened by :data:`MARGIN` of its width on each side."""
    if not watched:
        raise DualArmError(f"the validation episodes ended before any step {where}: nothing to fit")
    w = np.asarray(watched)
    lo, hi = w.min(axis=0), w.max(axis=0)
    width = np.maximum(hi - lo, 1e-6)
    return (lo - MARGIN * width).tolist(), (hi + MARGIN * width).tolist()
