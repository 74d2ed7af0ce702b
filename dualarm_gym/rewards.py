"""What an episode's return counts: the reward's weighted terms (:class:`RewardWeights`) and the
objectives (:class:`Objective`, :data:`OBJECTIVES`: over which steps the terms count, in which
unit, and when a loss of contact ends the episode). :meth:`dualarm_gym.tasks.Task.reward` computes
the terms; ``score`` in ``dualarm_step.c`` computes the same from the fields these resolve to."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Protocol

from dualarm_gym.errors import ConfigError, check_number, choice_error


class Task(Protocol):
    """What an objective reads of a :class:`dualarm_gym.tasks.Task`."""

    @property
    def force(self) -> float: ...  # the desired force [N]

    @property
    def force_ramp(self) -> float: ...  # its ramp [s]


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward's terms (each weighted term is reported in ``info``).

    Attributes:
        force: weight of ``-min((F_err / |F_des|)², 4)`` [-].
        motion: weight of ``-min((‖(e_x, e_z)‖ / 0.02 m)², 4)`` [-].
        action: weight of ``-‖a‖²`` [-].
        time: weight of ``-1`` at every step: the time a task takes (with a success that ends
            the episode, the return counts the steps to it) [-].
        overforce: weight of ``-(max(0, P - P_max) / F_unit)²``, uncapped: ``P`` the pressing
            contact force on the task's surfaces (MuJoCo's, along ``y_R``), ``P_max`` twice the
            task's force (:meth:`Objective.force_limit`): a peak, not a tracking error [-].
    """

    force: float = 1.0
    motion: float = 1.0
    action: float = 0.01
    time: float = 0.0
    overforce: float = 0.0

    def __post_init__(self):
        # each weighs a penalty: a negative weight would reward the error it stands for; a weight
        # past MAX_WEIGHT would overflow an episode's return (the terms but overforce are capped,
        # the weights not)
        for field in dataclasses.fields(self):
            value = check_number(f"reward_weights.{field.name}", getattr(self, field.name), 0.0, MAX_WEIGHT)
            object.__setattr__(self, field.name, value)

    @classmethod
    def parse(
        cls, value: RewardWeights | Mapping[str, float] | None, base: RewardWeights | None = None
    ) -> RewardWeights:
        """A :class:`RewardWeights`, or a mapping of some of its names to numbers (the others
        ``base``'s, the defaults where ``base`` is ``None``)."""
        if value is None:
            return base if base is not None else cls()
        if isinstance(value, cls):
            return value
        names = [f.name for f in dataclasses.fields(cls)]
        if not isinstance(value, Mapping):
            example = {"force": 1.0, "motion": 1.0, "action": 0.01}
            raise ConfigError(f"reward_weights must be given by name, e.g. {example}, got {value!r}")
        unknown = set(value) - set(names)
        if unknown:
            raise ConfigError(f"unknown reward_weights {sorted(unknown)}; valid names: {names}")
        return dataclasses.replace(base, **value) if base is not None else cls(**value)

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


MAX_WEIGHT = 1e6  # the largest reward weight [-]


@dataclasses.dataclass(frozen=True)
class Objective:
    """What an episode's return counts (the env's ``reward``), so that it can be the score.

    The reward's terms are :meth:`Task.reward`'s; an objective says over which steps they count,
    in which unit the force error is, and when a loss of contact ends the episode. An ended
    episode (``terminated``: a loss of contact, or a diverged simulation) gets, at its last step,
    ``end_penalty`` for each step it no longer has (:meth:`end_penalty`): the worst reward a step
    can have, so that ending an episode never pays.

    Attributes:
        name: the preset's name (:data:`OBJECTIVES`).
        scored_window: the force and motion terms count only at ``t > force_ramp`` (the
            evaluation's window: the metrics leave out the 1 s force ramp); else at every step.
        force_unit: the force error's unit [N]; ``None``: ``max(|F_des|, 1 N)``. The squared
            force error is capped at ``4 max(|F_des|, 1 N)² / unit²`` (an error of twice the
            desired force) either way.
        contact_loss_seconds: a loss of contact (the stylus's MuJoCo normal force above
            ``layout.IN_CONTACT_FORCE``) this long within the window ends the episode
            (``terminated``, ``info["contact_lost"]``); 0: never.
        weights: the default :class:`RewardWeights` (``reward_weights`` given to the env
            replace some or all of them).
    """

    name: str
    scored_window: bool
    force_unit: float | None
    contact_loss_seconds: float
    weights: RewardWeights

    def force_scale(self, task: Task) -> float:
        """The force error's unit for ``task`` [N]."""
        return self.force_unit if self.force_unit is not None else max(abs(task.force), 1.0)

    def force_cap(self, task: Task) -> float:
        """The cap of the squared force error for ``task``, in units of :meth:`force_scale` squared."""
        return 4.0 * (max(abs(task.force), 1.0) / self.force_scale(task)) ** 2

    def force_limit(self, task: Task) -> float:
        """The pressing force above which the ``overforce`` term counts: twice the task's [N]."""
        return 2.0 * max(abs(task.force), 1.0)

    def reward_after(self, task: Task) -> float:
        """The terms count at ``t > reward_after`` [s] (-1: at every step)."""
        return task.force_ramp if self.scored_window else -1.0

    def loss_steps(self, dt: float) -> int:
        """Steps out of contact that end the episode at control period ``dt`` [s] (0: never)."""
        return 0 if self.contact_loss_seconds <= 0 else max(1, int(round(self.contact_loss_seconds / dt)))

    def end_penalty(self, task: Task, weights: RewardWeights, n_action: int) -> float:
        """The reward of each step an ended episode no longer has: every term at its worst
        (the action's: every entry at ±1; the uncapped ``overforce`` term at zero)."""
        worst = weights.force * self.force_cap(task) + weights.motion * 4.0 + weights.action * n_action
        return -(worst + weights.time)

    @classmethod
    def parse(cls, value: str | Objective) -> Objective:
        """An :class:`Objective`, or the name of one of :data:`OBJECTIVES`."""
        if isinstance(value, cls):
            return value
        if not isinstance(value, str) or value not in OBJECTIVES:
            raise choice_error("reward", value, OBJECTIVES)
        return OBJECTIVES[value]


# The objectives by name (the env's ``reward``):
#   dense: the reward of v0's first releases: every step counts, the force error in units of
#          |F_des|, the motion term at weight 1; nothing ends an episode but divergence;
#   score: the evaluation's own score, force RMSE on the contact after the 1 s ramp: only the
#          steps the metrics keep count, the force error in N (its return is minus the sum of
#          squared force errors, which orders episodes exactly as their force RMSE does), no
#          motion or action term, and a contact lost for 0.25 s ends the episode;
#   insert: the score of a task with a success (the insertion's): -1 at every step until the
#          success ends the episode, so the return is minus the steps it took (a failure: minus
#          the episode's length; a divergence pays its missing steps too); nothing else counts.
OBJECTIVES: dict[str, Objective] = {
    "dense": Objective("dense", False, None, 0.0, RewardWeights()),
    "score": Objective("score", True, 1.0, 0.25, RewardWeights(force=1.0, motion=0.0, action=0.0)),
    "insert": Objective(
        "insert", False, None, 0.0, RewardWeights(force=0.0, motion=0.0, action=0.0, time=1.0)
    ),  # noqa: E501
}
