"""A dual-arm description: which parts of a MuJoCo model make each arm, checked against the model.

The relative Jacobian (``J_R = [-Psi Omega_1 J_A, Omega_4 J_B]``) needs of each arm only its own
joints, its base and its end-effector; the controller and the robot side need its torque motors,
its F/T sensor and the tool that sensor weighs. :class:`ArmDescription` names those parts in a
user's MJCF, :class:`DualArmDescription` pairs two arms (of any sizes: 7 + 7, 6 + 6, 7 + 6), and
:meth:`DualArmDescription.check` says, all at once, what the model lacks or has wrong.
:func:`by_convention` describes a model that uses dualarm_gym's own names (``<side>_j1`` ...,
``envs_assets/robot.xml`` and :func:`dualarm_gym.robots.dual_arm_model`).

The controller, the tasks, the observation layout and the compiled step take each arm's parts and
size from the model's description: the one given to :func:`register` for that model, else
:func:`by_convention`'s (:func:`of`).
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Sequence

import mujoco

from dualarm_gym.errors import DualArmError, choice_error
from dualarm_gym.layout import MAX_ARM_JOINTS

SIDES = ("left", "right")
MIN_JOINTS = 3  # fewer cannot hold a pose of one's own; the pair must give J_R 6 columns at least
MAX_JOINTS = MAX_ARM_JOINTS  # the compiled step's per-arm arrays


class DescriptionError(DualArmError):
    """A dual-arm description that does not fit its model; the message lists every problem."""


@dataclasses.dataclass(frozen=True)
class ArmDescription:
    """The parts of one arm, by name in the model.

    Attributes:
        joints: its hinge joints, from the base to the flange.
        actuators: one torque motor per joint, in the same order (transmission: that joint).
        base_body: the body its first joint's body hangs from; its frame is the arm's base frame.
        ee_site: the end-effector site (the tool tip), below the last joint.
        ft_site: the F/T sensor's site, below the last joint.
        force_sensor, torque_sensor: a ``force`` and a ``torque`` sensor on ``ft_site``.
        tool_body: the body whose subtree the F/T sensor weighs (it holds ``ft_site``).
        tip_geom: the geom that touches the task's surfaces (the stylus tip), below the last
            joint; ``""``: none (the arm holds, it does not press).
    """

    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    base_body: str
    ee_site: str
    ft_site: str
    force_sensor: str
    torque_sensor: str
    tool_body: str
    tip_geom: str = ""

    def __post_init__(self):
        for name in ("joints", "actuators"):
            value = getattr(self, name)
            if (
                isinstance(value, str)
                or not isinstance(value, Sequence)
                or not all(isinstance(v, str) for v in value)
            ):
                raise DescriptionError(f"{name} must be a list of names, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        for name in ("base_body", "ee_site", "ft_site", "force_sensor", "torque_sensor", "tool_body"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise DescriptionError(f"{name} must be a name, got {getattr(self, name)!r}")
        if not isinstance(self.tip_geom, str):
            raise DescriptionError(f"tip_geom must be a name or '', got {self.tip_geom!r}")

    @property
    def n_joints(self) -> int:
        return len(self.joints)


@dataclasses.dataclass(frozen=True)
class DualArmDescription:
    """Two arms of one model.

    Attributes:
        left, right: the arms' :class:`ArmDescription`.
    """

    left: ArmDescription
    right: ArmDescription

    def arm(self, side: str) -> ArmDescription:
        if side not in SIDES:
            raise choice_error("side", side, SIDES)
        return self.left if side == "left" else self.right

    def check(self, model: mujoco.MjModel) -> None:
        """Raise :class:`DescriptionError` listing every part that ``model`` lacks or that is not
        what the description says; return quietly where the description fits."""
        problems: list[str] = []
        joints: dict[str, str] = {}
        for side in SIDES:
            arm = self.arm(side)
            problems += [f"{side} arm: {p}" for p in _arm_problems(model, arm)]
            for j in arm.joints:
                if j in joints:
                    problems.append(f"joint {j!r} is in both arms")
                joints[j] = side
        if self.left.n_joints + self.right.n_joints < 6:
            problems.append(
                f"the arms have {self.left.n_joints} + {self.right.n_joints} joints: the relative "
                "Jacobian needs 6 columns at least"
            )
        if problems:
            raise DescriptionError(
                f"the dual-arm description does not fit the model ({len(problems)} problems):\n- "
                + "\n- ".join(problems)
            )


def _id(model, kind: mujoco.mjtObj, name: str, what: str, problems: list[str]) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        problems.append(f"{what} {name!r} does not exist in the model")
    return i


def _below(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or in its subtree."""
    while body > 0 and body != ancestor:
        body = int(model.body_parentid[body])
    return body == ancestor


def _arm_problems(model: mujoco.MjModel, arm: ArmDescription) -> list[str]:
    obj = mujoco.mjtObj
    problems: list[str] = []
    if arm.n_joints < MIN_JOINTS:
        problems.append(f"{arm.n_joints} joints; an arm needs {MIN_JOINTS} at least")
    if arm.n_joints > MAX_JOINTS:
        problems.append(f"{arm.n_joints} joints; the compiled step takes {MAX_JOINTS} per arm at most")
    if len(arm.actuators) != arm.n_joints:
        problems.append(f"{len(arm.actuators)} actuators for {arm.n_joints} joints; give one motor per joint")
    base = _id(model, obj.mjOBJ_BODY, arm.base_body, "base body", problems)
    last = base
    for k, name in enumerate(arm.joints):
        j = _id(model, obj.mjOBJ_JOINT, name, "joint", problems)
        if j < 0:
            continue
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            problems.append(
                f"joint {name!r} is a {mujoco.mjtJoint(model.jnt_type[j]).name}; arm joints are hinges"
            )
        body = int(model.jnt_bodyid[j])
        if last >= 0 and (body == last and k > 0 or not _below(model, body, last)):
            after = f"joint {arm.joints[k - 1]!r}" if k else f"base body {arm.base_body!r}"
            problems.append(
                f"joint {name!r} is not below {after}: list the joints from the base to the flange"
            )
        last = body
    for name, joint in zip(arm.actuators, arm.joints, strict=False):
        a = _id(model, obj.mjOBJ_ACTUATOR, name, "actuator", problems)
        j = mujoco.mj_name2id(model, obj.mjOBJ_JOINT, joint)
        if a < 0 or j < 0:
            continue
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] != j:
            problems.append(f"actuator {name!r} does not drive joint {joint!r}")
        elif model.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE or model.actuator_gear[a, 0] == 0:
            problems.append(f"actuator {name!r} is not a torque motor (a <motor> with a nonzero gear)")
    for site, what in ((arm.ee_site, "end-effector site"), (arm.ft_site, "F/T site")):
        s = _id(model, obj.mjOBJ_SITE, site, what, problems)
        if s >= 0 and last >= 0 and not _below(model, int(model.site_bodyid[s]), last):
            problems.append(f"{what} {site!r} is not below the last joint {arm.joints[-1]!r}")
    if arm.tip_geom:
        g = _id(model, obj.mjOBJ_GEOM, arm.tip_geom, "tip geom", problems)
        if g >= 0 and last >= 0 and not _below(model, int(model.geom_bodyid[g]), last):
            problems.append(f"tip geom {arm.tip_geom!r} is not below the last joint {arm.joints[-1]!r}")
    tool = _id(model, obj.mjOBJ_BODY, arm.tool_body, "tool body", problems)
    ft = mujoco.mj_name2id(model, obj.mjOBJ_SITE, arm.ft_site)
    if tool >= 0 and ft >= 0 and int(model.site_bodyid[ft]) != tool:
        problems.append(
            f"F/T site {arm.ft_site!r} is not on the tool body {arm.tool_body!r}, which it weighs"
        )
    for sensor, kind in (
        (arm.force_sensor, mujoco.mjtSensor.mjSENS_FORCE),
        (arm.torque_sensor, mujoco.mjtSensor.mjSENS_TORQUE),
    ):
        s = _id(model, obj.mjOBJ_SENSOR, sensor, "sensor", problems)
        if s < 0:
            continue
        if model.sensor_type[s] != kind:
            problems.append(
                f"sensor {sensor!r} is a {mujoco.mjtSensor(model.sensor_type[s]).name}, not a {kind.name}"
            )
        elif ft >= 0 and model.sensor_objid[s] != ft:
            problems.append(f"sensor {sensor!r} is not on the F/T site {arm.ft_site!r}")
    return problems


def by_convention(model: mujoco.MjModel) -> DualArmDescription:
    """The description of a model with dualarm_gym's names: per side, joints ``<side>_j1``,
    ``<side>_j2``, ... as far as they go, motors ``<side>_a<i>``, bodies ``<side>_base`` and
    ``<side>_tool``, sites ``<side>_ee`` and ``<side>_ft``, sensors ``<side>_ft_force`` and
    ``<side>_ft_torque``. Checked against ``model``."""
    arms = {}
    for side in SIDES:
        n = 0
        while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_j{n + 1}") >= 0:
            n += 1
        arms[side] = ArmDescription(
            joints=tuple(f"{side}_j{i}" for i in range(1, n + 1)),
            actuators=tuple(f"{side}_a{i}" for i in range(1, n + 1)),
            base_body=f"{side}_base",
            ee_site=f"{side}_ee",
            ft_site=f"{side}_ft",
            force_sensor=f"{side}_ft_force",
            torque_sensor=f"{side}_ft_torque",
            tool_body=f"{side}_tool",
            tip_geom=f"{side}_tip"
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_tip") >= 0
            else "",
        )
    description = DualArmDescription(**arms)
    description.check(model)
    return description


_REGISTERED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def register(model: mujoco.MjModel, description: DualArmDescription) -> None:
    """Make ``description`` the one :func:`of` returns for ``model`` (checked against it first).

    Register it before anything looks ``model``'s arms up (an env, ``ArmIndices``,
    ``arm_index``): those are computed once per model.

    Raises:
        DescriptionError: the description does not fit the model (every problem listed).
    """
    if not isinstance(description, DualArmDescription):
        raise DescriptionError(f"a DualArmDescription is needed, got {type(description).__name__}")
    description.check(model)
    _REGISTERED[model] = description


def of(model: mujoco.MjModel) -> DualArmDescription:
    """The description of ``model``: the one :func:`register` gave it, else :func:`by_convention`'s.

    Raises:
        DescriptionError: no description was registered and the model's names do not follow the
            convention (every missing part listed).
    """
    if model in _REGISTERED:
        return _REGISTERED[model]
    description = by_convention(model)
    _REGISTERED[model] = description
    return description
