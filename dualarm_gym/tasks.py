"""The paper's two experiments: start configurations, desired trajectories, contact metrics.

* ``table`` (experiment I): the right arm's stylus presses -20 N on a table along ``y_R`` (the
  left end-effector's y axis, which points up, out of the table) while ``z_R`` follows eq. (15),
  ``z_R,des = z_R,0 + A (cos ωt - cos(ωt - φ))``, A = 0.5 m, ω = 0.15π rad/s, φ = 10°; the other
  relative axes hold their initial values and the null space holds the left end-effector's pose.
* ``mobile_table``: experiment I with each arm's base on a holonomic mobile base (planar x, y,
  yaw), controlled through ``J_RT`` of eq. (4); the bases start at the torso mounting.
* ``cabinet`` (experiment II): the roles swap. The right arm's gripper (the reference) holds door
  1's handle (weld ``grasp``) and opens and closes it by moving along ``y_R`` (the door's outward
  normal): its null-space target moves ``B (1 - cos ωt) / 2`` along ``y_R``, B = 0.10 m, and the
  door's arc is absorbed by the null space. The left arm's stylus presses -30 N on door 2 along
  ``y_R`` and oscillates along ``z_R`` as in eq. (15).

Start configurations (rad) were found by inverse kinematics on our model and are reached exactly;
the stylus starts 1 mm from its surface (approaching).

A task is data: one :class:`Task` entry in :data:`TASKS` (or :func:`register_task`) and one scene
file. Its trajectory is one of the kinds of :data:`dualarm_gym.layout.TRAJECTORIES`, on which both
backends dispatch; the scenes (:data:`SCENES`) and the Gymnasium ids (:func:`env_ids`) follow from
the table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import gymnasium as gym
import mujoco
import numpy as np

from dualarm_gym import layout
from dualarm_gym.controller import Target
from dualarm_gym.errors import ConfigError, check_number, choice_error
from dualarm_gym.model import ARMS, arm_index, other_arm, scene_path, tip_geom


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
        # each weighs a penalty: a negative weight would reward the error it stands for; a weight
        # past MAX_WEIGHT would overflow an episode's return (the terms are capped, the weights not)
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

    def reward_after(self, task: Task) -> float:
        """The terms count at ``t > reward_after`` [s] (-1: at every step)."""
        return task.force_ramp if self.scored_window else -1.0

    def loss_steps(self, dt: float) -> int:
        """Steps out of contact that end the episode at control period ``dt`` [s] (0: never)."""
        return 0 if self.contact_loss_seconds <= 0 else max(1, int(round(self.contact_loss_seconds / dt)))

    def end_penalty(self, task: Task, weights: RewardWeights, n_action: int) -> float:
        """The reward of each step an ended episode no longer has: every term at its worst
        (the action's: every entry at ±1)."""
        return -(weights.force * self.force_cap(task) + weights.motion * 4.0 + weights.action * n_action)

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
#          motion or action term, and a contact lost for 0.25 s ends the episode.
OBJECTIVES: dict[str, Objective] = {
    "dense": Objective("dense", False, None, 0.0, RewardWeights()),
    "score": Objective("score", True, 1.0, 0.25, RewardWeights(force=1.0, motion=0.0, action=0.0)),
}


@dataclasses.dataclass
class TaskState:
    """What a task remembers from its start: the initial relative and absolute poses."""

    p_rel0: np.ndarray
    r_rel0: np.ndarray
    p_null0: np.ndarray
    r_null0: np.ndarray
    tool_geom: int
    surface_geoms: np.ndarray


@dataclasses.dataclass(frozen=True)
class Task:
    """One experiment, with the hooks the env composes (in the spirit of dm_control's ``Task``).

    The hooks: :meth:`initialize_episode` (start state), :meth:`target` (what the controller
    tracks at time t), :meth:`phase` (the observation's trajectory phase), :meth:`reward` (the
    reward and its named terms) and :meth:`contact_force` / :meth:`in_contact` (the contact
    metric, from MuJoCo's own contacts). They are the numpy reference; the compiled step computes
    the same from the same fields (``dualarm_step.c``: ``dag_target``, which dispatches on
    :attr:`trajectory`, ``score``, ``contact_force``), which reach it through
    :meth:`dualarm_gym.step_spec.StepSpec.context_fields`.

    Attributes:
        name: task name.
        scene: the scene :func:`dualarm_gym.load_model` compiles: ``"<name>"`` for
            ``envs_assets/scene_<name>.xml``, or a path to an MJCF file that includes the robot.
        env_id: the Gymnasium id registered for the task (``None``: none; ``gym.make`` of
            ``DualArmEnv`` with ``task=name`` still works).
        trajectory: the kind of relative trajectory, a name of
            :data:`dualarm_gym.layout.TRAJECTORIES` (``"eq15"`` or ``"hold"``).
        reference: reference arm (its end-effector is S2).
        q_reference, q_tool: start joint positions [rad] of the reference and tool arms, one per
            joint (7 each on the LWR pair; :mod:`dualarm_gym.robots` has the other arms').
        force: desired normal force along ``y_R`` [N] (negative presses).
        amplitude: A of eq. (15) [m]; omega: ω [rad/s]; phase_lag: φ [rad].
        null_amplitude: B, the reference end-effector's travel along ``y_R`` [m] (0: hold).
        duration: evaluation length [s] (the paper's plots show about 30 s).
        surfaces: geoms the stylus is meant to touch.
        grasp: equality constraint switched on at the start (the gripper's grasp), or ``None``.
        force_ramp: time over which the desired force ramps from 0 to ``force`` [s], so that the
            first contact is not an impact.
        motion_scale: relative position error that costs one unit of motion reward [m].
    """

    name: str
    scene: str
    reference: str
    q_reference: tuple[float, ...]
    q_tool: tuple[float, ...]
    force: float
    amplitude: float = 0.5
    omega: float = 0.15 * math.pi
    phase_lag: float = math.radians(10.0)
    null_amplitude: float = 0.0
    duration: float = 30.0
    surfaces: tuple[str, ...] = ()
    grasp: str | None = None
    force_ramp: float = 1.0
    motion_scale: float = 0.02
    env_id: str | None = None
    trajectory: str = "eq15"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"a task's name must be a non-empty string, got {self.name!r}")
        if self.reference not in ARMS:
            raise choice_error(f"task {self.name!r}: reference", self.reference, ARMS)
        if self.trajectory not in layout.TRAJECTORIES:
            raise choice_error(f"task {self.name!r}: trajectory", self.trajectory, layout.TRAJECTORIES)
        for name in ("q_reference", "q_tool"):
            value = getattr(self, name)
            if len(value) == 0 or not all(math.isfinite(float(v)) for v in value):
                raise ConfigError(
                    f"task {self.name!r}: {name} must be finite joint angles [rad], one per joint of "
                    f"the arm, got {value!r}"
                )
        for name in ("force", "amplitude", "omega", "phase_lag", "null_amplitude"):
            check_number(f"task {self.name!r}: {name}", getattr(self, name))
        for name in ("duration", "force_ramp"):
            check_number(f"task {self.name!r}: {name}", getattr(self, name), 0.0)
        if not self.motion_scale > 0:
            raise ConfigError(f"task {self.name!r}: motion_scale must be > 0 [m], got {self.motion_scale!r}")
        if len(self.surfaces) > layout.MAX_SURFACES:
            raise ConfigError(
                f"task {self.name!r}: at most {layout.MAX_SURFACES} surfaces, got {len(self.surfaces)}"
            )

    @property
    def tool(self) -> str:
        return other_arm(self.reference)

    # -- hooks ------------------------------------------------------------------------------
    def initialize_episode(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        rng: np.random.Generator | None = None,
        joint_noise: float = 0.0,
    ) -> TaskState:
        """Put ``data`` in the task's start configuration (``joint_noise``: uniform jitter [rad])."""
        mujoco.mj_resetData(model, data)
        ref = arm_index(model, self.reference)
        tool = arm_index(model, self.tool)
        q_ref = np.array(self.q_reference)
        q_tool = np.array(self.q_tool)
        for name, q, idx in (("q_reference", q_ref, ref), ("q_tool", q_tool, tool)):
            if len(q) != idx.n_joints:
                raise ConfigError(
                    f"task {self.name!r}: {name} has {len(q)} joint angles, the {idx.side} arm has "
                    f"{idx.n_joints} joints"
                )
        if rng is not None and joint_noise > 0:
            q_ref = q_ref + rng.uniform(-joint_noise, joint_noise, len(q_ref))
            q_tool = q_tool + rng.uniform(-joint_noise, joint_noise, len(q_tool))
        data.qpos[ref.qpos_adr] = q_ref
        data.qpos[tool.qpos_adr] = q_tool
        mujoco.mj_forward(model, data)
        if self.grasp is not None:
            eq = model.equality(self.grasp).id
            b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
            r1 = data.xmat[b1].reshape(3, 3)
            model.eq_data[eq, :3] = 0.0
            model.eq_data[eq, 3:6] = r1.T @ (data.xpos[b2] - data.xpos[b1])
            q1_inv = np.empty(4)
            mujoco.mju_negQuat(q1_inv, data.xquat[b1])
            mujoco.mju_mulQuat(model.eq_data[eq, 6:10], q1_inv, data.xquat[b2])
            data.eq_active[eq] = 1
            mujoco.mj_forward(model, data)
        r_2 = data.site_xmat[ref.ee_site].reshape(3, 3).copy()
        p_2 = data.site_xpos[ref.ee_site].copy()
        return TaskState(
            p_rel0=r_2.T @ (data.site_xpos[tool.ee_site] - p_2),
            r_rel0=r_2.T @ data.site_xmat[tool.ee_site].reshape(3, 3),
            p_null0=p_2,
            r_null0=r_2,
            tool_geom=tip_geom(model, self.tool),
            surface_geoms=np.array([model.geom(name).id for name in self.surfaces]),
        )

    def z_offset(self, t: float) -> tuple[float, float]:
        """The relative target's shift along ``z_R`` and its time derivative [m], [m/s]: for
        ``"eq15"``, ``A (cos ωt - cos(ωt - φ))``; for ``"hold"``, zero."""
        if self.trajectory == "hold":
            return 0.0, 0.0
        a, w, phi = self.amplitude, self.omega, self.phase_lag
        return (
            a * (math.cos(w * t) - math.cos(w * t - phi)),
            -a * w * (math.sin(w * t) - math.sin(w * t - phi)),
        )

    def target(self, state: TaskState, t: float) -> Target:
        """The controller's target at time ``t`` [s] after the start."""
        dz, vz = self.z_offset(t)
        force = self.force * min(1.0, t / self.force_ramp) if self.force_ramp > 0 else self.force
        p_null = state.p_null0.copy()
        if self.null_amplitude:
            p_null = (
                p_null + self.null_amplitude * 0.5 * (1.0 - math.cos(self.omega * t)) * state.r_null0[:, 1]
            )
        return Target(
            p_rel=state.p_rel0 + np.array([0.0, 0.0, dz]),
            r_rel=state.r_rel0,
            v_rel=np.array([0.0, 0.0, vz]),
            force=force,
            p_null=p_null,
            r_null=state.r_null0,
        )

    def phase(self, t: float) -> float:
        """The trajectory phase ``ω t`` [rad] (observed as its sine and cosine)."""
        return self.omega * t

    def reward(
        self,
        weights: RewardWeights,
        force_error: float,
        rel_pos_error: np.ndarray,
        action: np.ndarray,
        objective: Objective | None = None,
        t: float = 0.0,
    ) -> tuple[float, dict[str, float]]:
        """The reward and its weighted terms (keys ``reward_<term>``, each reported in ``info``).

        Args:
            weights: the :class:`RewardWeights`.
            force_error: desired minus measured force along ``y_R`` [N].
            rel_pos_error: (3,) relative position error [m] (S2 coordinates).
            action: the clipped action.
            objective: the :class:`Objective` (default: ``"dense"``); its ending is the env's.
            t: the time after the step [s] (the objective's window).
        """
        objective = OBJECTIVES["dense"] if objective is None else objective
        scored = t > objective.reward_after(self)
        ef = force_error / objective.force_scale(self)
        em = math.hypot(rel_pos_error[0], rel_pos_error[2]) / self.motion_scale
        terms = {
            "reward_force": -weights.force * min(ef * ef, objective.force_cap(self)) if scored else 0.0,
            "reward_motion": -weights.motion * min(em * em, 4.0) if scored else 0.0,
            "reward_action": -weights.action * float(action @ action),
        }
        return terms["reward_force"] + terms["reward_motion"] + terms["reward_action"], terms

    def contact_force(self, model: mujoco.MjModel, data: mujoco.MjData, state: TaskState) -> np.ndarray:
        """Total force (world, [N]) the stylus tip exerts on the task's surfaces, from MuJoCo's
        contacts.

        Valid while the constraint forces are current: after ``mj_forward`` or ``mj_step2``, not
        after a later ``mj_step1``, which rebuilds the contacts and leaves ``efc_force`` stale.
        """
        total = np.zeros(3)
        buf = np.zeros(6)
        for i in range(data.ncon):
            con = data.contact[i]
            g1, g2 = con.geom1, con.geom2
            if g1 == state.tool_geom and g2 in state.surface_geoms:
                sign = 1.0
            elif g2 == state.tool_geom and g1 in state.surface_geoms:
                sign = -1.0
            else:
                continue
            mujoco.mj_contactForce(model, data, i, buf)
            # contact forces act on geom2 from geom1 in the contact frame (rows: normal, tangents)
            total += sign * (con.frame.reshape(3, 3).T @ buf[:3])
        return total

    def in_contact(self, data: mujoco.MjData, state: TaskState) -> bool:
        """Whether the stylus tip touches one of the task's surfaces (active contact)."""
        for i in range(data.ncon):
            con = data.contact[i]
            if (con.geom1 == state.tool_geom and con.geom2 in state.surface_geoms) or (
                con.geom2 == state.tool_geom and con.geom1 in state.surface_geoms
            ):
                if con.dist <= 0.0:
                    return True
        return False


TASKS: dict[str, Task] = {
    "table": Task(
        name="table",
        scene="table",
        reference="left",
        q_reference=(0.2696, -1.3637, 0.4251, 1.3474, 0.007, -0.7719, -0.6222),
        q_tool=(-1.0352, -1.3458, 1.1048, 1.3698, -0.1611, -0.3065, -1.1738),
        force=-20.0,
        surfaces=("table_top",),
        env_id="DualArmTable-v0",
    ),
    "cabinet": Task(
        name="cabinet",
        scene="cabinet",
        reference="right",
        q_reference=(-0.2989, -1.3599, -0.1455, 0.6299, -0.2534, -1.5028, -0.8158),
        q_tool=(0.2068, -1.1381, 0.0372, 1.2738, -0.9828, 1.0803, -0.0016),
        force=-30.0,
        null_amplitude=0.10,
        surfaces=("door2_panel",),
        grasp="grasp",
        env_id="DualArmCabinet-v0",
    ),
}


# Experiment I with each arm on its own holonomic mobile base, controlled through J_RT (eq. 4).
TASKS["mobile_table"] = dataclasses.replace(
    TASKS["table"], name="mobile_table", scene="mobile_table", env_id="DualArmMobileTable-v0"
)

# The scenes the tasks run in (``dualarm-info --scene``): task name -> scene.
SCENES: dict[str, str] = {name: task.scene for name, task in TASKS.items()}


def get_task(name: str) -> Task:
    """The task named ``name`` (a key of :data:`TASKS`: ``"table"``, ``"cabinet"``,
    ``"mobile_table"``, or one added by :func:`register_task`)."""
    if name not in TASKS:
        raise choice_error("task", name, TASKS)
    return TASKS[name]


def env_ids() -> dict[str, str]:
    """Gymnasium id -> task name, for every task of :data:`TASKS` that declares an id."""
    return {task.env_id: name for name, task in TASKS.items() if task.env_id is not None}


def register_task(task: Task, *, replace: bool = False) -> None:
    """Add ``task`` to :data:`TASKS` (and register its :attr:`Task.env_id` with Gymnasium).

    The scene must exist and hold the task's surfaces, tool tip and grasp (checked here by
    compiling it), so that a wrong name fails now, not at the first ``reset``.

    Args:
        task: the :class:`Task`.
        replace: allow a task of the same name (or id) to be replaced.
    """
    if not isinstance(task, Task):
        raise ConfigError(f"register_task takes a Task, got {type(task).__name__}")
    if not replace and task.name in TASKS:
        raise ConfigError(f"a task named {task.name!r} exists; pass replace=True to replace it")
    taken = env_ids()
    if task.env_id is not None and not replace and task.env_id in taken:
        raise ConfigError(f"the env id {task.env_id!r} is taken by task {taken[task.env_id]!r}")
    model = mujoco.MjModel.from_xml_path(str(scene_path(task.scene)))
    wanted = [(mujoco.mjtObj.mjOBJ_GEOM, name) for name in (*task.surfaces, f"{task.tool}_tip")]
    if task.grasp is not None:
        wanted.append((mujoco.mjtObj.mjOBJ_EQUALITY, task.grasp))
    missing = [name for kind, name in wanted if mujoco.mj_name2id(model, kind, name) < 0]
    if missing:
        raise ConfigError(f"task {task.name!r}: the scene {task.scene!r} has no {missing}")
    for name, side in (("q_reference", task.reference), ("q_tool", task.tool)):
        joints = arm_index(model, side).n_joints
        if len(getattr(task, name)) != joints:
            raise ConfigError(
                f"task {task.name!r}: {name} has {len(getattr(task, name))} joint angles, the {side} "
                f"arm of scene {task.scene!r} has {joints} joints"
            )
    TASKS[task.name] = task
    SCENES[task.name] = task.scene
    if task.env_id is not None:
        register_env_id(task.env_id, task.name, replace=True)


def register_env_id(env_id: str, task: str, *, replace: bool = False) -> None:
    """Register ``env_id`` with Gymnasium: ``gym.make`` builds a ``DualArmEnv`` of ``task``,
    ``gym.make_vec`` the batched ``DualArmVectorEnv``."""
    if env_id in gym.registry:
        if not replace:
            return
        del gym.registry[env_id]
    gym.register(
        env_id,
        entry_point="dualarm_gym.envs.dual_arm_env:DualArmEnv",
        vector_entry_point="dualarm_gym.envs.vector:DualArmVectorEnv",
        kwargs={"task": task},
    )
