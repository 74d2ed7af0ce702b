"""The check every agent makes of the observations it is given, and the hold of a slower agent's
decisions (:func:`held_actions`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dualarm_gym.errors import DualArmError, InvalidObservation


def check_obs(obs, obs_dims: Sequence[int], owner: str | None = None) -> np.ndarray:
    """``obs`` as a float array of shape ``(obs_dim,)`` or ``(n, obs_dim)``, ``obs_dim`` one of
    ``obs_dims``, with finite entries; else :class:`~dualarm_gym.errors.InvalidObservation`.

    A wrong shape must not pass: a ``(1,)`` observation broadcasts against the normaliser's
    ``(obs_dim,)`` statistics, and the policy would act on numbers that no env gave.

    Args:
        owner: the agent that was given ``obs``, named at the start of the error's message.
    """
    prefix = "" if owner is None else f"{owner}: "
    try:
        array = np.asarray(obs, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidObservation(f"{prefix}obs must be numbers, got {type(obs).__name__} ({e})") from None
    if array.ndim not in (1, 2) or array.shape[-1] not in obs_dims:
        dims = obs_dims[0] if len(obs_dims) == 1 else f"one of {list(obs_dims)}"
        raise InvalidObservation(
            f"{prefix}obs must have shape (obs_dim,) or (n, obs_dim) with obs_dim {dims}, "
            f"got shape {array.shape}"
        )
    bad = ~np.isfinite(array)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        where = first[0] if len(first) == 1 else first
        raise InvalidObservation(
            f"{prefix}obs has {int(bad.sum())} non-finite entries (NaN or inf), the first at index {where}"
        )
    return array


def check_hold(hold: Any, owner: str = "an agent") -> int:
    """``hold`` as the number of control cycles a decision is held, a positive integer."""
    if isinstance(hold, (bool, np.bool_)) or not isinstance(hold, (int, np.integer)) or hold < 1:
        raise DualArmError(f"{owner}'s hold is a positive number of control cycles, got {hold!r}")
    return int(hold)


def held_actions(
    decide: Callable[[np.ndarray], np.ndarray],
    flat: np.ndarray,
    hold: int,
    n_action: int,
    state=None,
    episode_start=None,
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The actions of an agent that decides every ``hold`` control cycles, for the observation
    rows ``flat`` ``(n, obs_dim)``: ``decide(rows)`` gives the new actions of the rows that are
    due (their first cycle, ``hold`` cycles after their last decision, or an episode's start),
    the others keep theirs. ``state`` is ``(held actions, cycles since their decision)`` as this
    returned it (``None``: every row decides anew); ``episode_start`` true where an episode begins.
    Returns ``(actions (n, n_action) float32, the next state)``."""
    n = len(flat)
    if state is None:
        held, age = np.zeros((n, n_action), np.float32), np.full(n, hold)
    else:
        held, age = np.array(state[0], np.float32).reshape(n, -1), np.array(state[1]).reshape(n)
    if episode_start is not None:
        age[np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))] = hold
    due = age >= hold
    if due.any():
        held[due] = np.asarray(decide(flat[due]), np.float32).reshape(int(due.sum()), n_action)
        age[due] = 0
    return held.copy(), (held, age + 1)
