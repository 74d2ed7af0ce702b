"""Other arms on our torso: each shipped arm model mounted twice, as a dual-arm with our names.

The arms (``envs_assets/robots/<arm>/arm.xml``, from robosuite 1.5.2; see
``envs_assets/robots/README.md``) are attached at the two base frames of ``envs_assets/robot.xml``
(the KUKA LWR pair's torso mount) and get the LWR pair's F/T sensor and tool on their flanges, so
that :func:`dualarm_gym.model.arm_index` finds the same names in them:

- bodies ``<side>_base`` (the arm's root, at robot.xml's ``<side>_base`` frame), ``<side>_link1``
  .. ``<side>_linkN``, ``<side>_flange`` (the source's gripper mount) and ``<side>_tool``;
- joints ``<side>_j1`` .. ``<side>_jN`` and motors ``<side>_a1`` .. ``<side>_aN`` (the source's
  torque limits as ctrlrange);
- sites ``<side>_flange``, ``<side>_ft`` (the F/T sensor frame, at the flange) and ``<side>_ee``
  (the stylus tip sphere's centre); sensors ``<side>_ft_force`` and ``<side>_ft_torque``.

Only the two stylus tips collide, as in robot.xml. :func:`dual_arm_model` holds the robot alone;
:func:`scene_model` puts it in one of the tasks' scenes (the table or the cabinet, where the LWR
pair stands), and :func:`task_for` gives a task its start poses on that robot (:data:`START_POSES`).
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from dualarm_gym import description as _description
from dualarm_gym import robot_fields
from dualarm_gym.description import DualArmDescription
from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import ConfigError, choice_error
from dualarm_gym.model import arm_index, load_model, scene_path
from dualarm_gym.robot import tip_penetration
from dualarm_gym.tasks import Task, get_task

ARM_MODELS = ("panda", "iiwa", "ur5e")
LWR = "lwr"  # the KUKA LWR 4+ pair of envs_assets/robot.xml, the paper's robot
ROBOT_MODELS = (LWR, *ARM_MODELS)  # the shipped robot_model names (robot_models(): with yours)
ROBOTS_DIR = ASSETS_DIR / "robots"
_ROBOT_INCLUDE = '<include file="robot.xml"/>'  # how the tasks' scenes take in the LWR pair

# Start joint positions [rad] per arm model and task: each arm's end-effector (the stylus tip
# site) at the LWR pair's start pose of the task, the same world position and orientation. Per
# task, "left" and "right" arms; the table and how it was found are in the JSON file.
START_POSES: dict[str, dict[str, dict[str, tuple[float, ...]]]] = {
    arm: {task: {side: tuple(q) for side, q in sides.items()} for task, sides in by_task.items()}
    for arm, by_task in json.loads((ASSETS_DIR / "robots" / "start_poses.json").read_text())["poses"].items()
}

# The torso and the two base frames of envs_assets/robot.xml (degrees, as there; its eulerseq is
# MJCF's default "xyz"), its simulation options and the geoms' defaults (no contacts, no mass).
# tests/test_robots.py compares the compiled frames with robot.xml's.
_MOUNT_XML = """
<mujoco model="dualarm_{arm}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="5" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0" density="0" group="1"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 1.2">
      <geom type="box" size="0.08 0.1 0.25" pos="0 0 -0.3" rgba="0.3 0.3 0.35 1"/>
      <geom type="box" size="0.16 0.08 0.05" pos="0 0 -0.03" rgba="0.3 0.3 0.35 1"/>
      <frame name="left_mount" pos="0.11 0 0" euler="0 60 30"/>
      <frame name="right_mount" pos="-0.11 0 0" euler="0 -60 150"/>
    </body>
  </worldbody>
</mujoco>
"""

# robot.xml's <side>_tool with its classes: the F/T sensor's site and the tool it weighs (sensor
# housing, gripper jaws, stylus, tip); attached at each flange with the prefix "<side>_".
_TOOL_XML = """
<mujoco model="tool">
  <default>
    <geom contype="0" conaffinity="0" density="0" group="1"/>
    <default class="ft_sensor">
      <geom rgba="0.25 0.25 0.3 1"/>
    </default>
    <default class="gripper">
      <geom rgba="0.5 0.5 0.55 1"/>
    </default>
    <default class="stylus">
      <geom type="capsule" rgba="0.8 0.8 0.8 1"/>
    </default>
    <default class="tip">
      <geom type="sphere" contype="2" conaffinity="1" condim="3" friction="0.3 0.005 0.0001"
            solref="0.01 1" solimp="0 0.9 0.005" rgba="0.1 0.1 0.1 1" group="0"/>
    </default>
  </default>
  <worldbody>
    <body name="tool">
      <site name="ft" size="0.01" rgba="0.2 0.2 0.9 1"/>
      <inertial pos="0 0 0.06" mass="0.45" diaginertia="0.0008 0.0008 0.0003"/>
      <geom class="ft_sensor" size="0.04 0.0175" pos="0 0 0.0175" type="cylinder"/>
      <geom class="gripper" size="0.035 0.012 0.015" pos="0 0 0.05" type="box"/>
      <geom class="gripper" size="0.006 0.01 0.025" pos="0.03 0 0.09" type="box"/>
      <geom class="gripper" size="0.006 0.01 0.025" pos="-0.03 0 0.09" type="box"/>
      <geom class="stylus" size="0.008" fromto="0 0 0.065 0 0 0.13"/>
      <geom name="tip" class="tip" size="0.015" pos="0 0 0.13"/>
      <site name="ee" pos="0 0 0.13" size="0.012" rgba="0.9 0.1 0.1 0.6"/>
    </body>
  </worldbody>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""


def arm_spec(arm: str) -> mujoco.MjSpec:
    """The single arm ``arm`` as shipped: ``envs_assets/robots/<arm>/arm.xml``.

    Args:
        arm: one of :data:`ARM_MODELS`.

    Returns:
        A fresh ``mujoco.MjSpec`` whose mesh files are absolute paths (it compiles from any
        directory and after being attached to another spec).

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`.
    """
    if arm not in ARM_MODELS:
        raise choice_error("arm model", arm, ARM_MODELS)
    path = ROBOTS_DIR / arm / "arm.xml"
    spec = mujoco.MjSpec.from_file(str(path))
    mesh_dir = path.parent / spec.meshdir
    for mesh in spec.meshes:
        mesh.file = str(mesh_dir / mesh.file)
    spec.meshdir = ""
    return spec


def dual_arm_spec(arm: str, scene: str | None = None, right: str | None = None) -> mujoco.MjSpec:
    """Two ``arm`` arms on our torso, with our names, F/T sensors and tools (module docstring).

    Args:
        arm: one of :data:`ARM_MODELS`: the left arm, and the right one unless ``right`` is given.
        scene: ``None`` (the robot alone), or a scene whose MJCF takes in the robot by
            ``<include file="robot.xml"/>`` (``"table"``, ``"cabinet"``, or a path): the robot
            stands there in the LWR pair's place.
        right: another of :data:`ARM_MODELS` for the right arm (a mixed pair, e.g. 7 + 6 joints).

    Returns:
        The uncompiled ``mujoco.MjSpec`` (compile it with ``.compile()``).

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`, or the scene does not include
            ``robot.xml`` (the mobile-base scene takes in ``robot_mobile.xml``).
    """
    right = arm if right is None else right
    for name in (arm, right):
        if name not in ARM_MODELS:
            raise choice_error("arm model", name, ARM_MODELS)
    mount = _MOUNT_XML.format(arm=arm if right == arm else f"{arm}_{right}")
    if scene is not None:
        text = scene_path(scene).read_text()
        if text.count(_ROBOT_INCLUDE) != 1:
            fits = sorted(
                f.stem.removeprefix("scene_")
                for f in ASSETS_DIR.glob("scene_*.xml")
                if f.read_text().count(_ROBOT_INCLUDE) == 1
            )
            raise ConfigError(
                f"scene {scene!r} does not take in the robot by {_ROBOT_INCLUDE}: it cannot hold the "
                f"{arm} pair (the mobile-base scene is the LWR pair's alone); the shipped scenes it "
                f"can stand in: {fits}, or an MJCF file that includes robot.xml once"
            )
        # the scene's elements after the mount's, as robot.xml's include puts them
        body = re.search(r"<mujoco[^>]*>(.*)</mujoco>", mount, re.S)
        assert body is not None
        mount = text.replace(_ROBOT_INCLUDE, body.group(1))
    spec = mujoco.MjSpec.from_string(mount)
    for side, name in (("left", arm), ("right", right)):
        # each side gets its own copy: attaching moves the child's elements into the parent
        spec.attach(arm_spec(name), prefix=f"{side}_", frame=spec.frame(f"{side}_mount"))
        flange = spec.body(f"{side}_flange")
        spec.attach(mujoco.MjSpec.from_string(_TOOL_XML), prefix=f"{side}_", frame=flange.add_frame())
    return spec


def dual_arm_model(arm: str) -> mujoco.MjModel:
    """The compiled :func:`dual_arm_spec` of ``arm``.

    Args:
        arm: one of :data:`ARM_MODELS`.

    Returns:
        The ``mujoco.MjModel``: 2 N joints (N = 7 for ``"panda"`` and ``"iiwa"``, 6 for
        ``"ur5e"``), 2 N motors, 4 sensors.

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`.
    """
    return dual_arm_spec(arm).compile()


@dataclasses.dataclass(frozen=True, eq=False)  # one robot is one object
class DualArmRobot:
    """A dual-arm robot the envs run (``gym.make(..., robot_model=name)``), one of ours or yours.

    It cannot change once made (what :func:`register_robot` checked is what runs): its scenes
    and start poses are kept as read-only mappings of plain values, and a scene's relative path
    is made absolute against the current directory when the robot is made.

    Attributes:
        name: its ``robot_model`` name.
        scenes: per scene a task runs in (``"table"``, ``"cabinet"``, a registered task's
            scene), the MJCF file of the robot in that scene (a ``str`` or ``Path`` ending in
            ``.xml``): the task's surfaces (and its grasp weld) under the names the task uses
            (:data:`dualarm_gym.tasks.TASKS`).
        start_poses: per task name, ``{"left": q, "right": q}``, each arm's start joint positions
            [rad] (:func:`solve_start_pose` finds them; the stylus starts just off its surface,
            as the LWR pair's does: a start inside it is refused), kept as tuples.
        description: which parts of the model make each arm
            (:class:`~dualarm_gym.description.DualArmDescription`); ``None``: our names
            (:func:`~dualarm_gym.description.by_convention`).

    Raises:
        ConfigError: a field of the wrong kind (the message names the robot, the field and what
            is allowed).
    """

    name: str
    scenes: Mapping[str, str]
    start_poses: Mapping[str, Mapping[str, Sequence[float]]]
    description: DualArmDescription | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"a robot's name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.scenes, Mapping):
            raise ConfigError(
                f"robot {self.name!r}: scenes must be a mapping of scene name -> MJCF file (e.g. "
                f"{{'table': 'my_robot_table.xml'}}), got {self.scenes!r} ({type(self.scenes).__name__})"
            )
        scenes = {}
        for scene, file in self.scenes.items():
            if not isinstance(scene, str) or not scene:
                raise ConfigError(f"robot {self.name!r}: scenes' keys are scene names (str), got {scene!r}")
            scenes[scene] = robot_fields.scene_file(self.name, scene, file)
        set_(self, "scenes", robot_fields.ReadOnly(scenes, f"robot {self.name!r}: scenes"))
        set_(self, "start_poses", robot_fields.start_poses(self.name, self.start_poses))
        if self.description is not None and not isinstance(self.description, DualArmDescription):
            raise ConfigError(
                f"robot {self.name!r}: description must be a DualArmDescription or None, got "
                f"{type(self.description).__name__}"
            )

    def model(self, scene: str) -> mujoco.MjModel:
        """The robot compiled in ``scene``, its description registered on the model."""
        if scene not in self.scenes:
            raise ConfigError(
                f"robot_model {self.name!r} has no scene {scene!r}; its scenes: {sorted(self.scenes)}"
            )
        model = mujoco.MjModel.from_xml_path(str(scene_path(self.scenes[scene])))
        if self.description is not None:
            _description.register(model, self.description)
        return model


@dataclasses.dataclass(frozen=True, eq=False)
class _ShippedPair(DualArmRobot):
    """Arms of :data:`ARM_MODELS` on our torso, built by :func:`dual_arm_spec`."""

    left_arm: str = ""
    right_arm: str = ""

    def model(self, scene: str) -> mujoco.MjModel:
        return dual_arm_spec(self.left_arm, scene, right=self.right_arm).compile()


def _shipped(left: str, right: str) -> _ShippedPair:
    # the tasks both arms have start poses for, each in its own scene
    poses = {
        task: {"left": START_POSES[left][task]["left"], "right": START_POSES[right][task]["right"]}
        for task in START_POSES[left]
        if task in START_POSES[right]
    }
    scenes = {task: get_task(task).scene for task in poses}
    name = left if left == right else f"{left}_{right}"
    return _ShippedPair(name, scenes, poses, left_arm=left, right_arm=right)


# A mixed pair, the iiwa (7 joints) on the left and the UR5e (6) on the right: every arm's start
# poses reach the same end-effector poses from the same mount, so they combine.
MIXED_PAIRS = {"iiwa_ur5e": ("iiwa", "ur5e")}
# robot_model name -> robot; the LWR pair's scenes are load_model's
ROBOTS: dict[str, DualArmRobot] = {
    **{arm: _shipped(arm, arm) for arm in ARM_MODELS},
    **{name: _shipped(*arms) for name, arms in MIXED_PAIRS.items()},
}


def robot_models() -> tuple[str, ...]:
    """The ``robot_model`` names: ``"lwr"``, the shipped pairs, then the registered ones."""
    return (LWR, *ROBOTS)


def register_robot(robot: DualArmRobot, *, replace: bool = False) -> None:
    """Make ``robot`` a ``robot_model`` of every env (docs/robots.md, "Bring your own dual-arm").

    Each scene is compiled and checked now: the description against the model (every part it
    lacks or has wrong, :meth:`~dualarm_gym.description.DualArmDescription.check`), each task's
    surfaces, grasp and tip, and each start pose's length and joint ranges.

    Like a registered task, a registered robot lives in this process: register it again where
    another process (a subprocess vector env worker) makes envs.

    Raises:
        ConfigError: the name is taken (and not ``replace``), or a scene, a task or a start pose
            does not fit.
    """
    if not isinstance(robot, DualArmRobot):
        raise ConfigError(f"register_robot takes a DualArmRobot, got {type(robot).__name__}")
    if not isinstance(robot.name, str) or not robot.name:
        raise ConfigError(f"a robot's name must be a non-empty string, got {robot.name!r}")
    if robot.name == LWR or (robot.name in ROBOTS and not replace):
        raise ConfigError(f"robot_model {robot.name!r} exists; pass replace=True to replace it")
    for task_name, poses in robot.start_poses.items():
        task = get_task(task_name)
        model = robot.model(task.scene)
        problems = []
        for geom in task.surfaces:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom) < 0:
                problems.append(f"no surface geom {geom!r}")
        if task.grasp is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, task.grasp) < 0:
            problems.append(f"no grasp weld {task.grasp!r}")
        if arm_index(model, task.tool).tip_geom < 0:
            problems.append(f"the {task.tool} arm's description names no tip_geom (the arm that presses)")
        for side in ("left", "right"):
            idx = arm_index(model, side)
            q = np.asarray(poses.get(side, ()), dtype=float)
            if q.shape != (idx.n_joints,):
                problems.append(f"start pose {side!r} has {q.size} angles, the arm {idx.n_joints} joints")
                continue
            lo, hi = model.jnt_range[model.dof_jntid[idx.dof_adr]].T
            limited = model.jnt_limited[model.dof_jntid[idx.dof_adr]].astype(bool)
            if np.any(limited & ((q < lo) | (q > hi))) or not np.all(np.isfinite(q)):
                problems.append(f"start pose {side!r} is not finite and inside the joint ranges")
        if not problems:
            problems += _start_contact(model, task, poses)
        if problems:
            raise ConfigError(
                f"robot {robot.name!r}, task {task_name!r} (scene {robot.scenes[task.scene]!r}): "
                + "; ".join(problems)
            )
    ROBOTS[robot.name] = robot


def _start_contact(model: mujoco.MjModel, task: Task, poses: Mapping[str, Sequence[float]]) -> list[str]:
    """What is wrong with the contact at the task's start on these poses: the tool's tip inside
    a geom (a start in contact is an impact, and an F/T tare would take its force for the
    sensor's offset)."""
    data = mujoco.MjData(model)
    start = dataclasses.replace(
        task, q_reference=tuple(poses[task.reference]), q_tool=tuple(poses[task.tool])
    )
    start.initialize_episode(model, data)
    touching = tip_penetration(model, data, arm_index(model, task.tool).tip_geom)
    if touching is None:
        return []
    geom, depth = touching
    return [
        f"the start poses put the {task.tool} arm's tip {1e3 * depth:.2f} mm inside geom "
        f"{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)!r}; it must start off the "
        "surface (solve_start_pose for a pose a few millimetres away)"
    ]


def ensure_registered(robot: DualArmRobot) -> str:
    """``robot``'s name, registering it first unless this very object is registered under it.

    Raises:
        ConfigError: another robot holds the name, or ``robot`` does not fit (:func:`register_robot`).
    """
    if ROBOTS.get(robot.name) is not robot:
        register_robot(robot)
    return robot.name


def get_robot(robot_model: str) -> DualArmRobot | None:
    """The registered robot named ``robot_model``; ``None`` for ``"lwr"``.

    Raises:
        ConfigError: an unknown name (the known ones listed).
    """
    if robot_model == LWR:
        return None
    if robot_model not in ROBOTS:
        raise choice_error("robot_model", robot_model, robot_models())
    return ROBOTS[robot_model]


def scene_model(robot_model: str, scene: str) -> mujoco.MjModel:
    """The compiled ``scene`` with ``robot_model`` in it: :func:`dualarm_gym.load_model` for
    ``"lwr"``, else that robot's (:class:`DualArmRobot`; the shipped pairs by
    :func:`dual_arm_spec`).

    Raises:
        ConfigError: an unknown ``robot_model``, or a scene it cannot stand in.
    """
    robot = get_robot(robot_model)
    return load_model(scene) if robot is None else robot.model(scene)


def task_for(task: Task, robot_model: str) -> Task:
    """``task`` with its start poses on ``robot_model`` (:attr:`DualArmRobot.start_poses`; the
    LWR's are the task's own).

    Raises:
        ConfigError: an unknown ``robot_model``, or no start poses of that task on it.
    """
    robot = get_robot(robot_model)
    if robot is None:
        return task
    if task.name not in robot.start_poses:
        raise ConfigError(
            f"task {task.name!r} has no start poses on robot_model {robot_model!r}; tasks with them: "
            f"{sorted(robot.start_poses)} (robots.solve_start_pose finds a task's poses on an arm)"
        )
    q = robot.start_poses[task.name]
    return dataclasses.replace(task, q_reference=tuple(q[task.reference]), q_tool=tuple(q[task.tool]))


ROTATION_TOLERANCE = 1e-6  # of a rotation matrix: max |RᵀR - I| and |det R - 1|


def _rotation_matrix(rotation: Any) -> np.ndarray:
    """``rotation`` as a (3, 3) float array, or a ConfigError where it is no rotation."""
    r = np.asarray(rotation, dtype=float)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ConfigError(f"rotation must be a finite (3, 3) rotation matrix, got shape {r.shape}: {r!r}")
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if off > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:
        raise ConfigError(
            f"rotation is no rotation matrix: max |RᵀR - I| = {off:.3g}, det R = {det:.6g}; a rotation "
            f"is orthonormal with determinant +1 (within {ROTATION_TOLERANCE}; a reflection has -1)"
        )
    return r


def solve_start_pose(
    model: mujoco.MjModel,
    side: str,
    position: np.ndarray,
    rotation: np.ndarray,
    q0: np.ndarray,
    iterations: int = 300,
    tolerance: float = 1e-10,
) -> np.ndarray:
    """Joint positions that put ``side``'s end-effector site at ``position`` and ``rotation``.

    Damped least squares on the site's world Jacobian, from ``q0``, each step clipped to the
    joint ranges (the other joints of the model stay at ``qpos0``).

    Args:
        model: a dual-arm model (its description names the arm, :func:`dualarm_gym.description.of`).
        side: ``"left"`` or ``"right"``.
        position: (3,) world position [m]; rotation: (3, 3) world orientation.
        q0: (n_joints,) the start of the search [rad].
        iterations: the most steps; tolerance: the pose error norm to stop at.

    Returns:
        (n_joints,) the joint positions [rad].

    Raises:
        ConfigError: ``position`` is not 3 finite numbers, ``rotation`` no rotation matrix
            (orthonormal with determinant +1, within :data:`ROTATION_TOLERANCE`), ``q0`` has the
            wrong size, or no solution within ``tolerance`` was found (try another ``q0``).
    """
    idx = arm_index(model, side)
    position = np.asarray(position, dtype=float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise ConfigError(f"position must be 3 finite numbers [m], got {position!r}")
    rotation = _rotation_matrix(rotation)
    q = np.array(q0, dtype=float)
    if q.shape != (idx.n_joints,):
        raise ConfigError(f"q0 must hold {idx.n_joints} joint angles, got shape {q.shape}")
    data = mujoco.MjData(model)
    joints = model.dof_jntid[idx.dof_adr]
    lo, hi = model.jnt_range[joints].T
    jac_pos, jac_rot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    error, quat = np.zeros(6), np.zeros(4)
    for _ in range(iterations):
        data.qpos[idx.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        error[:3] = np.asarray(position) - data.site_xpos[idx.ee_site]
        mujoco.mju_mat2Quat(
            quat, (np.asarray(rotation) @ data.site_xmat[idx.ee_site].reshape(3, 3).T).ravel()
        )
        mujoco.mju_quat2Vel(error[3:], quat, 1.0)
        if np.linalg.norm(error) < tolerance:
            return q
        mujoco.mj_jacSite(model, data, jac_pos, jac_rot, idx.ee_site)
        jac = np.vstack([jac_pos[:, idx.dof_adr], jac_rot[:, idx.dof_adr]])
        q = np.clip(q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), error), lo, hi)
    raise ConfigError(
        f"no joint positions of the {side} arm reach the pose within {tolerance} from this q0 "
        f"(last error {np.linalg.norm(error):.3g}); try another start"
    )
