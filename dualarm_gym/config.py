"""The environment's settings, validated once: :class:`EnvConfig` (its parts' own settings:
:class:`~dualarm_gym.tasks.RewardWeights`, :class:`~dualarm_gym.robot.RobotConfig`, the randomised
conditions' ranges :class:`~dualarm_gym.conditions.Conditions`)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import numpy as np

from dualarm_gym.conditions import Conditions
from dualarm_gym.controller import NULL_SPACES, JacobianMode, make_gains
from dualarm_gym.errors import (
    ConfigError,
    check_integer,
    check_number,
    check_pair,
    choice_error,
    plain_name,
    scalar,
)
from dualarm_gym.layout import ACTION_MODES, REWARD_FORCES, action_map
from dualarm_gym.robot import RobotConfig
from dualarm_gym.robots import LWR, DualArmRobot, ensure_registered, robot_models
from dualarm_gym.robots import task_for as get_task_for_robot
from dualarm_gym.tasks import TASKS, TRAJECTORIES, Objective, RewardWeights

BACKENDS = ("auto", "native", "numpy")
RENDER_MODES = ("human", "rgb_array")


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
    reward_force: str = "reading"
    robot_model: Any = "lwr"
    reward: Any = "dense"
    trajectory: str | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("task", "jacobian", "render_mode", "backend"):
            set_(self, name, plain_name(getattr(self, name)))
        if self.task not in TASKS:
            raise choice_error("task", self.task, TASKS)
        set_(self, "jacobian", JacobianMode.parse(self.jacobian).value)
        hz = scalar(self.control_hz)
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
        episode = check_number("episode_seconds", self.episode_seconds)
        if episode <= 0:
            raise ConfigError(f"episode_seconds must be a positive number, got {self.episode_seconds!r}")
        set_(self, "episode_seconds", episode)
        set_(self, "residual_scale", check_number("residual_scale", self.residual_scale, 0.0, 8.0))
        try:
            lo, hi = self.friction_range
        except (TypeError, ValueError):
            raise ConfigError(f"friction_range must be (lo, hi), got {self.friction_range!r}") from None
        lo, hi = check_number("friction_range[0]", lo, 0.0), check_number("friction_range[1]", hi, 0.0)
        if lo > hi:
            raise ConfigError(
                f"friction_range must be (lo, hi) with 0 <= lo <= hi, got {self.friction_range!r}"
            )
        set_(self, "friction_range", (lo, hi))
        set_(self, "force_noise", check_number("force_noise", self.force_noise, 0.0))
        set_(self, "reward", Objective.parse(plain_name(self.reward)))
        if self.trajectory is not None:
            set_(self, "trajectory", plain_name(self.trajectory))
            if self.trajectory not in TRAJECTORIES:
                raise choice_error("trajectory", self.trajectory, TRAJECTORIES)
        set_(self, "reward_weights", RewardWeights.parse(self.reward_weights, self.reward.weights))
        if self.reward_force not in REWARD_FORCES:
            raise choice_error("reward_force", self.reward_force, REWARD_FORCES)
        set_(self, "width", check_integer("width", self.width, 1))
        set_(self, "height", check_integer("height", self.height, 1))
        if self.backend not in BACKENDS:
            raise choice_error("backend", self.backend, BACKENDS)
        if self.null_space not in NULL_SPACES:
            raise choice_error("null_space", self.null_space, NULL_SPACES)
        set_(self, "robot", RobotConfig.parse(self.robot))
        if self.robot.ft_tare_seconds >= self.episode_seconds:
            raise ConfigError(
                f"robot.ft_tare_seconds must be shorter than the episode ({self.episode_seconds} s), "
                f"got {self.robot.ft_tare_seconds!r}"
            )
        set_(self, "conditions", Conditions.parse(plain_name(self.conditions)))
        set_(self, "split", plain_name(self.split))
        if self.split is not None and not self.conditions.enabled:
            raise ConfigError(
                f"split={self.split!r} needs randomised conditions to split; pass conditions= "
                "(a preset such as 'all', or a mapping of ranges)"
            )
        self.conditions.check_split(self.split)
        set_(self, "action_mode", plain_name(self.action_mode))
        if self.action_mode not in ACTION_MODES:
            raise choice_error("action_mode", self.action_mode, ACTION_MODES)
        scale = check_pair("target_scale", self.target_scale, "(position [m], rotation [rad])", (0.5, 1.0))
        set_(self, "target_scale", scale)
        force_target_scale = check_number("force_target_scale", self.force_target_scale, 0.0, 2.0)
        set_(self, "force_target_scale", force_target_scale)
        if isinstance(self.robot_model, DualArmRobot):  # a robot object: registered, then by name
            set_(self, "robot_model", ensure_registered(self.robot_model))
        set_(self, "robot_model", plain_name(self.robot_model))
        if not isinstance(self.robot_model, str) or self.robot_model not in robot_models():
            raise choice_error("robot_model", self.robot_model, robot_models())
        if self.robot_model != LWR:
            if self.robot.friction_scale > 0 or self.conditions.friction_scale is not None:
                raise ConfigError(
                    f"robot_model={self.robot_model!r}: the joint friction figures are the KUKA LWR "
                    "4+'s; pass robot={'friction_scale': 0, ...} and conditions without friction_scale"
                )
            get_task_for_robot(TASKS[self.task], self.robot_model)  # it has start poses there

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
