"""The check every agent makes of the observations it is given."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dualarm_gym.errors import InvalidObservation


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
