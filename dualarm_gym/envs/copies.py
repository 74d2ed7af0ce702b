"""Copies and pickles of a :class:`~dualarm_gym.envs.DualArmEnv`: the compiled step points into
the env's own model and data, so a copy gets a step of its own, made from its copied model and
data, with the episode's state carried over (``copy.deepcopy``, ``pickle``, vector-env workers)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from dualarm_gym import description
from dualarm_gym.envs.rendering import make_camera


class CopiedWithItsStep:
    """The copy protocol of :class:`~dualarm_gym.envs.DualArmEnv` (a base class of it)."""

    # what it reads of the env (set by DualArmEnv)
    model: Any
    _description: Any
    _native: Any
    _state: Any
    _targets: Any
    _make_native: Callable[[str], Any]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_native"] = None
        state["_native_snapshot"] = None if self._native is None else self._native.snapshot()
        state["_renderer"] = state["_viewer"] = state["_camera"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        snapshot = state.pop("_native_snapshot", None)
        self.__dict__.update(state)
        description.register(self.model, self._description)
        self._camera = make_camera()
        if snapshot is not None:
            self._native = nat = self._make_native("native")
            assert nat is not None  # "native" raises where it cannot be made
            nat.restore(snapshot)
            if self._state is not None:  # the copy's own target table (a pointer)
                nat.set_task_state(self._state, self._targets)
