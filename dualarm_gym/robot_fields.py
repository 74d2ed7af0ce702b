"""The fields of a :class:`~dualarm_gym.robots.DualArmRobot` as it keeps them: checked when the
robot is made (each error names the robot, the field and what is allowed), read-only afterwards
(what :func:`~dualarm_gym.robots.register_robot` checked is what runs), a scene's relative path
made absolute then (a later ``os.chdir`` does not change which file is used)."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from dualarm_gym.errors import ConfigError


class ReadOnly(Mapping):
    """A mapping that no one changes after it is made: a robot's scenes and start poses, which
    :func:`register_robot` checked (an edit after it would run unchecked)."""

    __slots__ = ("_items", "_what")

    def __init__(self, items: Mapping, what: str):
        self._items, self._what = dict(items), what

    def __getitem__(self, key):
        return self._items[key]

    def __iter__(self) -> Iterator:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return repr(self._items)

    def __setitem__(self, key, value) -> None:
        raise ConfigError(
            f"{self._what} cannot change after the robot is made (registered robots are checked once): "
            "make another with dataclasses.replace(robot, ...) and register it with replace=True"
        )

    def __delitem__(self, key) -> None:
        self.__setitem__(key, None)

    def __reduce__(self):
        return (ReadOnly, (self._items, self._what))


_SIDES = ("left", "right")


def scene_file(robot: str, scene: Any, file: Any) -> str:
    """A scene's MJCF file as kept: a shipped scene's name as it is, a path made absolute against
    the current directory now (a later ``os.chdir`` must not change which file is used)."""
    if isinstance(file, os.PathLike):
        file = os.fspath(file)
    if not isinstance(file, str) or not file:
        raise ConfigError(
            f"robot {robot!r}: scenes[{scene!r}] must be the path of an MJCF file (str or Path, "
            f"ending in .xml) or a shipped scene's name ('table', 'cabinet'), got {file!r}"
        )
    return os.path.abspath(os.path.expanduser(file)) if file.endswith(".xml") else file


def _pose(robot: str, task: str, side: str, q: Any) -> tuple[float, ...]:
    what = f"robot {robot!r}: start_poses[{task!r}][{side!r}]"
    allowed = "a sequence of finite joint angles [rad], one per joint of the arm"
    if isinstance(q, (str, bytes, Mapping)) or not isinstance(q, (Sequence, np.ndarray)) or np.ndim(q) != 1:
        raise ConfigError(f"{what} must be {allowed}, got {q!r} ({type(q).__name__})")
    for x in q:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real) or not math.isfinite(x):
            raise ConfigError(f"{what} must be {allowed}; it holds {x!r} ({type(x).__name__})")
    return tuple(float(x) for x in q)


def start_poses(robot: str, poses: Any) -> ReadOnly:
    example = "{'table': {'left': (q1, ..., qN), 'right': (q1, ..., qN)}}"
    if not isinstance(poses, Mapping):
        raise ConfigError(
            f"robot {robot!r}: start_poses must be a mapping of task name -> {{'left': q, 'right': q}} "
            f"(e.g. {example}), got {poses!r} ({type(poses).__name__})"
        )
    out = {}
    for task, sides in poses.items():
        if not isinstance(task, str):
            raise ConfigError(f"robot {robot!r}: start_poses' keys are task names (str), got {task!r}")
        if not isinstance(sides, Mapping) or set(sides) != set(_SIDES):
            got = (
                sorted(map(str, sides))
                if isinstance(sides, Mapping)
                else f"{sides!r} ({type(sides).__name__})"
            )
            raise ConfigError(
                f"robot {robot!r}: start_poses[{task!r}] must be a mapping with the keys "
                f"{list(_SIDES)}, each arm's start joint angles [rad]; got {got}"
            )
        frozen = {side: _pose(robot, task, side, sides[side]) for side in _SIDES}
        out[task] = ReadOnly(frozen, f"robot {robot!r}: start_poses[{task!r}]")
    return ReadOnly(out, f"robot {robot!r}: start_poses")
