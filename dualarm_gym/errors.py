"""The package's exceptions (one base, :class:`DualArmError`, and a class per kind of fault) and
the checks of settings that raise them."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np


class DualArmError(ValueError):
    """Bad input to dualarm_gym: the message names what was received and what is allowed."""


class ConfigError(DualArmError):
    """A setting (an env keyword, a gain, a weight) outside what is allowed."""


class InvalidAction(DualArmError):
    """An action of the wrong shape, or with a non-finite entry."""


class InvalidObservation(DualArmError):
    """An observation handed to an agent's ``predict`` of the wrong shape, or with a non-finite
    entry."""


class StateError(DualArmError):
    """A call the object's state does not allow: ``step`` before ``reset``, a closed env."""


def choice_error(what: str, received: object, allowed) -> ConfigError:
    """An error for a value outside a fixed set of choices, listing the valid ones."""
    return ConfigError(f"unknown {what} {received!r}; valid choices: {sorted(allowed)}")


class FolderInUse(StateError):
    """A results folder that another process is writing now; the message names it (pid, host)."""


class CorruptFile(DualArmError):
    """A stored result that cannot be read or does not hold what it should; the message names it."""


class RenderError(DualArmError):
    """Rendering cannot work here (no display, no OpenGL backend); the message says what to do."""


def parse_settings(cls, value, what: str, presets, fields_word: str):
    """``value`` as an instance of the frozen dataclass ``cls``: itself, a preset name of
    ``presets``, or a mapping of some of its fields (the others at their defaults).

    Args:
        what: the setting's name in messages (``"robot"``).
        fields_word: what its fields are called in messages (``"robot settings"``).
    """
    if isinstance(value, cls):
        return value
    if isinstance(value, str):  # np.str_ too
        if str(value) not in presets:
            raise choice_error(what, value, presets)
        return presets[str(value)]
    if isinstance(value, Mapping):
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = set(value) - set(names)
        if unknown:
            raise ConfigError(f"unknown {fields_word} {sorted(unknown)}; valid names: {names}")
        return cls(**value)
    raise ConfigError(
        f"{what} must be one of {sorted(presets)}, a {cls.__name__} or a mapping of its fields, got {value!r}"
    )


def scalar(value: Any) -> Any:
    """A 0-d numpy array as its scalar (``np.array(0.2)`` is the number 0.2); anything else as is."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value[()]
    return value


def check_pair(
    name: str, value: Any, meaning: str, high: tuple[float | None, float | None] = (None, None)
) -> tuple[float, float]:
    """``value`` as two non-negative finite floats ``meaning``, each at most its ``high``."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {meaning}, got {value!r}") from None
    return (check_number(f"{name}[0]", a, 0.0, high[0]), check_number(f"{name}[1]", b, 0.0, high[1]))


def check_number(name: str, value: Any, low: float | None = None, high: float | None = None) -> float:
    """``value`` as a float: a real number (numpy scalars too), finite, within ``[low, high]``."""
    if low is not None and high is not None:
        allowed = f"a finite number in [{low}, {high}]"
    elif low is not None:
        allowed = f"a finite number >= {low}"
    else:
        allowed = "a finite number"
    value = scalar(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be {allowed}, got {value!r}")
    number = float(value)
    if (
        not math.isfinite(number)
        or (low is not None and number < low)
        or (high is not None and number > high)
    ):
        raise ConfigError(f"{name} must be {allowed}, got {number!r}")
    return number


def check_integer(name: str, value: Any, low: int) -> int:
    value = scalar(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def plain_name(value: Any) -> Any:
    """A choice given as a ``str`` subclass (``np.str_``) as a plain ``str``."""
    return str(value) if isinstance(value, str) else value
