"""The environment's settings, validated once: :class:`EnvConfig`, :class:`RewardWeights` and
:class:`RobotConfig` (the randomised conditions' ranges: :class:`~dualarm_gym.conditions.Conditions`)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from dualarm_gym.conditions import Conditions
from dualarm_gym.errors import ConfigError, choice_error, parse_settings
from dualarm_gym.layout import ACTION_MODES, MAX_DELAY_CYCLES, action_map

BACKENDS = ("auto", "native", "numpy")
RENDER_MODES = ("human", "rgb_array")


def _scalar(value: Any) -> Any:
    """A 0-d numpy array as its scalar (``np.array(0.2)`` is the number 0.2); anything else as is."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value[()]
    return value


def _pair(
    name: str, value: Any, meaning: str, high: tuple[float | None, float | None] = (None, None)
) -> tuple[float, float]:
    """``value`` as two non-negative finite floats ``meaning``, each at most its ``high``."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {meaning}, got {value!r}") from None
    return (_number(f"{name}[0]", a, 0.0, high[0]), _number(f"{name}[1]", b, 0.0, high[1]))


def _number(name: str, value: Any, low: float | None = None, high: float | None = None) -> float:
    """``value`` as a float: a real number (numpy scalars too), finite, within ``[low, high]``."""
    if low is not None and high is not None:
        allowed = f"a finite number in [{low}, {high}]"
    elif low is not None:
        allowed = f"a finite number >= {low}"
    else:
        allowed = "a finite number"
    value = _scalar(value)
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


def _integer(name: str, value: Any, low: int) -> int:
    value = _scalar(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _name(value: Any) -> Any:
    """A choice given as a ``str`` subclass (``np.str_``) as a plain ``str``."""
    return str(value) if isinstance(value, str) else value


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward's terms (each weighted term is reported in ``info``).

    Attributes:
        force: weight of ``-min((F_err / |F_des|)², 4)`` [-].
        motion: weight of ``-min((‖(e_x, e_z)‖ / 0.02 m)², 4)`` [-].
        action: weight of ``-‖a‖²`` [-].
    """

    force: float = 1.0
    motion: float = 1.0
    action: float = 0.01

    def __post_init__(self):
        # each weighs a penalty: a negative weight would reward the error it stands for
        for field in dataclasses.fields(self):
            value = _number(f"reward_weights.{field.name}", getattr(self, field.name), 0.0)
            object.__setattr__(self, field.name, value)

    @classmethod
    def parse(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """A :class:`RewardWeights`, or a mapping of some of its names to numbers."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        names = [f.name for f in dataclasses.fields(cls)]
        if not isinstance(value, Mapping):
            example = {"force": 1.0, "motion": 1.0, "action": 0.01}
            raise ConfigError(f"reward_weights must be given by name, e.g. {example}, got {value!r}")
        unknown = set(value) - set(names)
        if unknown:
            raise ConfigError(f"unknown reward_weights {sorted(unknown)}; valid names: {names}")
        return cls(**value)

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The robot side: what the KUKA LWR 4+ under FRI adds to an ideal torque source.

    Every effect is off at its zero value, so ``RobotConfig()`` is the ideal robot (``robot="ideal"``)
    and each field alone switches one effect on for ablations. :data:`ROBOT_PRESETS` ``"fri"``
    holds the values of docs/fri.md, where each figure has its source; where no public figure
    exists the value is a mid-range choice and the ablation sweeps the range.

    Attributes:
        cartesian_damping: damping ratio ``ξ`` of the KRC's Cartesian impedance damping ``D(d_c)``
            of eq. (11), per arm, at the tool-centre point: ``-Jᵀ D J q̇`` with
            ``D = diag(2 ξ sqrt(k_i Λ_ii))``, ``Λ`` the arm's operational-space inertia; it acts
            at the physics rate (the KRC's own loop). 0: off (only the MJCF joint damping).
        cartesian_stiffness: the stiffness ``k_c`` the damping design uses, translational [N/m]
            and rotational [Nm/rad]; the paper sets ``x_FRI = x_msr`` so it contributes no force.
        delay_cycles: control cycles between the measurement a command is computed from and the
            cycle in which it is applied (FRI: 1, the request-reply protocol).
        jitter_ms: the command takes effect up to this many physics steps (1 ms) late, uniform
            per cycle [ms].
        ft_cutoff_hz: first-order low-pass filter of the F/T sensor [Hz]; 0: unfiltered.
        ft_drift: random-walk rate of the F/T bias [N/√s] (moments: 0.05 m times it); 0: none.
        friction_scale: joint friction (Coulomb, breakaway and viscous, per joint:
            :data:`LWR_FRICTION`) times this factor; 0: none.
        model_error: relative error bound of the link and tool masses in the robot's own
            dynamics model ``f_dynamics`` (gravity and Coriolis compensation), drawn per episode.
        com_error: bound of the centre-of-mass offset of each link in that model [m].
    """

    cartesian_damping: float = 0.0
    cartesian_stiffness: tuple[float, float] = (2000.0, 200.0)
    delay_cycles: int = 0
    jitter_ms: int = 0
    ft_cutoff_hz: float = 0.0
    ft_drift: float = 0.0
    friction_scale: float = 0.0
    model_error: float = 0.0
    com_error: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "cartesian_damping", _number("robot.cartesian_damping", self.cartesian_damping, 0.0, 2.0))
        set_(
            self,
            "cartesian_stiffness",
            _pair("robot.cartesian_stiffness", self.cartesian_stiffness, "(N/m, Nm/rad)"),
        )
        set_(self, "delay_cycles", _integer("robot.delay_cycles", self.delay_cycles, 0))
        if self.delay_cycles > MAX_DELAY_CYCLES:
            raise ConfigError(
                f"robot.delay_cycles must be at most {MAX_DELAY_CYCLES}, got {self.delay_cycles}"
            )
        set_(self, "jitter_ms", _integer("robot.jitter_ms", self.jitter_ms, 0))
        set_(self, "ft_cutoff_hz", _number("robot.ft_cutoff_hz", self.ft_cutoff_hz, 0.0))
        set_(self, "ft_drift", _number("robot.ft_drift", self.ft_drift, 0.0))
        set_(self, "friction_scale", _number("robot.friction_scale", self.friction_scale, 0.0))
        set_(self, "model_error", _number("robot.model_error", self.model_error, 0.0, 0.5))
        set_(self, "com_error", _number("robot.com_error", self.com_error, 0.0, 0.1))

    @property
    def ideal(self) -> bool:
        """Whether no effect is on (the robot is an ideal torque source)."""
        return self == RobotConfig(cartesian_stiffness=self.cartesian_stiffness)

    @classmethod
    def parse(cls, value: str | RobotConfig | Mapping[str, Any]) -> RobotConfig:
        """A preset name (:data:`ROBOT_PRESETS`), a :class:`RobotConfig`, or a mapping of its
        fields (the effects named, the others off: ``{"delay_cycles": 1}`` is the delay alone)."""
        return parse_settings(cls, value, "robot", ROBOT_PRESETS, "robot settings")


ROBOT_PRESETS: dict[str, RobotConfig] = {
    "ideal": RobotConfig(),
    # docs/fri.md, "Summary of the default values": damping ratio 0.7 and 2000 N/m / 200 Nm/rad
    # (Kröger's FRI library, the KRL and Cartesian-impedance examples), one cycle of delay (the
    # request-reply protocol), no jitter by default; the rest are mid-range values of ranges
    # without a public figure (swept by the ablation).
    "fri": RobotConfig(
        cartesian_damping=0.7,
        delay_cycles=1,
        ft_cutoff_hz=30.0,
        ft_drift=0.03,
        friction_scale=1.0,
        model_error=0.05,
        com_error=0.01,
    ),
}


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Every setting of a :class:`~dualarm_gym.envs.DualArmEnv`, checked at construction.

    The env's keyword arguments (see there for their meaning) become this object, so a wrong
    value fails at ``gym.make`` with a message that names it and what is allowed.
    """

    task: str = "table"
    jacobian: str = "JR"
    control_hz: float = 125.0
    gains: Any = "paper"
    render_mode: str | None = None
    episode_seconds: float = 10.0
    residual_scale: float = 2.0
    friction_range: tuple[float, float] = (0.25, 0.35)
    force_noise: float = 0.2
    reward_weights: RewardWeights = dataclasses.field(default_factory=RewardWeights)
    width: int = 480
    height: int = 360
    backend: str = "auto"
    null_space: str = "dynamic"
    robot: Any = "ideal"
    conditions: Any = None
    split: str | None = None
    action_mode: str = "gains"
    target_scale: tuple[float, float] = (0.02, 0.05)
    force_target_scale: float = 0.25

    def __post_init__(self):
        from dualarm_gym.control import NULL_SPACES, JacobianMode, make_gains
        from dualarm_gym.tasks import TASKS

        set_ = object.__setattr__
        for name in ("task", "jacobian", "render_mode", "backend"):
            set_(self, name, _name(getattr(self, name)))
        if self.task not in TASKS:
            raise choice_error("task", self.task, TASKS)
        set_(self, "jacobian", JacobianMode.parse(self.jacobian).value)
        hz = _scalar(self.control_hz)
        if isinstance(hz, bool) or not isinstance(hz, numbers.Real):
            raise ConfigError(f"control_hz must be a positive number, got {self.control_hz!r}")
        set_(self, "control_hz", float(hz))
        if not (math.isfinite(self.control_hz) and self.control_hz > 0):
            raise ConfigError(f"control_hz must be a positive number, got {self.control_hz!r}")
        gains = make_gains(self.gains)  # a preset name, a Gains or a mapping of its fields
        if not isinstance(self.gains, str):  # a preset keeps its name; a mapping becomes a Gains
            set_(self, "gains", gains)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise choice_error("render_mode", self.render_mode, RENDER_MODES)
        episode = _number("episode_seconds", self.episode_seconds)
        if episode <= 0:
            raise ConfigError(f"episode_seconds must be a positive number, got {self.episode_seconds!r}")
        set_(self, "episode_seconds", episode)
        set_(self, "residual_scale", _number("residual_scale", self.residual_scale, 0.0, 8.0))
        try:
            lo, hi = self.friction_range
        except (TypeError, ValueError):
            raise ConfigError(f"friction_range must be (lo, hi), got {self.friction_range!r}") from None
        lo, hi = _number("friction_range[0]", lo, 0.0), _number("friction_range[1]", hi, 0.0)
        if lo > hi:
            raise ConfigError(
                f"friction_range must be (lo, hi) with 0 <= lo <= hi, got {self.friction_range!r}"
            )
        set_(self, "friction_range", (lo, hi))
        set_(self, "force_noise", _number("force_noise", self.force_noise, 0.0))
        set_(self, "reward_weights", RewardWeights.parse(self.reward_weights))
        set_(self, "width", _integer("width", self.width, 1))
        set_(self, "height", _integer("height", self.height, 1))
        if self.backend not in BACKENDS:
            raise choice_error("backend", self.backend, BACKENDS)
        if self.null_space not in NULL_SPACES:
            raise choice_error("null_space", self.null_space, NULL_SPACES)
        set_(self, "robot", RobotConfig.parse(self.robot))
        set_(self, "conditions", Conditions.parse(_name(self.conditions)))
        set_(self, "split", _name(self.split))
        if self.split is not None and not self.conditions.enabled:
            raise ConfigError(
                f"split={self.split!r} needs randomised conditions to split; pass conditions= "
                "(a preset such as 'all', or a mapping of ranges)"
            )
        self.conditions.check_split(self.split)
        set_(self, "action_mode", _name(self.action_mode))
        if self.action_mode not in ACTION_MODES:
            raise choice_error("action_mode", self.action_mode, ACTION_MODES)
        scale = _pair("target_scale", self.target_scale, "(position [m], rotation [rad])", (0.5, 1.0))
        set_(self, "target_scale", scale)
        set_(self, "force_target_scale", _number("force_target_scale", self.force_target_scale, 0.0, 2.0))

    def action_map(self, task_force: float) -> np.ndarray:
        """The (N_EFFECTS, n_action) matrix from a clipped action to its effects
        (:func:`dualarm_gym.layout.action_map`); the force set-point shift at ``a = ±1`` is
        ``force_target_scale × |task_force|``."""
        return action_map(
            self.action_mode,
            self.residual_scale,
            self.target_scale,
            self.force_target_scale * abs(task_force),
        )
