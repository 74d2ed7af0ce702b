"""The paper's two experiments: start configurations, desired trajectories, contact metrics.

``table`` (experiment I), ``mobile_table`` (experiment I on mobile bases, through ``J_RT``) and
``cabinet`` (experiment II); each task's :attr:`Task.description` says what it is (the env pages
print it).

Start configurations (rad) were found by inverse kinematics on our model and are reached exactly;
the stylus starts 1 mm from its surface (approaching).

A task is data: one :class:`Task` entry in :data:`TASKS` (or :func:`register_task`) and one scene
file. Its trajectory is a kind of :data:`TRAJECTORIES`, a Python function sampled once per episode
into the target table that both backends read (:meth:`Task.target_table`), so that a new kind needs
no edit of the compiled step; its success is a box (:class:`Success`); the scenes (:data:`SCENES`)
and the Gymnasium ids (:func:`env_ids`) follow from the table.
"""

from __future__ import annotations

import dataclasses
import json
import math

import gymnasium as gym
import mujoco
import numpy as np

from dualarm_gym import layout
from dualarm_gym.controller import Target
from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import ConfigError, check_number, choice_error
from dualarm_gym.model import ARMS, arm_index, other_arm, place_held, rotation_matrices, scene_path, tip_geom
from dualarm_gym.rewards import MAX_WEIGHT, OBJECTIVES, Objective, RewardWeights  # noqa: F401 (re-exported)
from dualarm_gym.trajectories import TRAJECTORIES, register_trajectory  # noqa: F401 (re-exported)


@dataclasses.dataclass(frozen=True)
class Success:
    """Where an episode succeeds: site :attr:`site` inside a box in site :attr:`frame`'s frame.

    Checked after every step on the physics' state (both backends: ``succeeded`` in
    ``dualarm_step.c``, :meth:`Task.succeeded`); reaching it ends the episode (``terminated``,
    ``info["is_success"]``).

    Attributes:
        site: the site that must arrive (e.g. a peg's tip).
        frame: the site whose frame the box is in (e.g. a hole's bottom).
        low, high: the box's corners in ``frame``'s coordinates [m].
    """

    site: str
    frame: str
    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def __post_init__(self):
        for name in ("low", "high"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ConfigError(f"success.{name} must be 3 finite numbers [m], got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        if not all(lo <= hi for lo, hi in zip(self.low, self.high, strict=True)):
            raise ConfigError(f"success.low must not exceed success.high, got {self.low} and {self.high}")


@dataclasses.dataclass
class TaskState:
    """What a task remembers from its start: the initial relative and absolute poses."""

    p_rel0: np.ndarray
    r_rel0: np.ndarray
    p_null0: np.ndarray
    r_null0: np.ndarray
    tool_geom: int
    surface_geoms: np.ndarray
    success_sites: tuple[int, int] = (-1, -1)  # (site, frame) ids of the task's Success, or -1


@dataclasses.dataclass(frozen=True)
class Task:
    """One experiment, with the hooks the env composes (in the spirit of dm_control's ``Task``).

    The hooks: :meth:`initialize_episode` (start state), :meth:`target_table` (what the
    controller tracks at each control step, sampled once per episode; :meth:`target` is one of
    its rows), :meth:`reward` (the reward and its named terms), :meth:`succeeded` (the episode's
    success) and :meth:`contact_force` / :meth:`in_contact` (the contact metric, from MuJoCo's own
    contacts). Both backends read the same target table, so a task's trajectory is written once,
    in Python (:data:`TRAJECTORIES`); the reward, success and contact hooks are the numpy reference
    of generic functions of the compiled step (``score``, ``succeeded``, ``contact_force`` in
    ``dualarm_step.c``) that take the task's fields as data
    (:meth:`dualarm_gym.step_spec.StepSpec.context_fields`). A subclass may override
    :meth:`target_table` (both backends follow it) or :meth:`initialize_episode`; one that overrides
    a hook the compiled step computes itself (:data:`NATIVE_HOOKS`) runs on the numpy backend only,
    and the native backend refuses it (:meth:`native_refusal`).

    Attributes:
        name: task name.
        scene: the scene :func:`dualarm_gym.load_model` compiles: ``"<name>"`` for
            ``envs_assets/scene_<name>.xml``, or a path to an MJCF file that includes the robot.
        env_id: the Gymnasium id registered for the task (``None``: none; ``gym.make`` of
            ``DualArmEnv`` with ``task=name`` still works).
        trajectory: the kind of relative trajectory, a name of :data:`TRAJECTORIES` (``"eq15"``,
            ``"hold"``, or one added by :func:`register_trajectory`).
        trajectory_params: the kind's own settings, ``(name, value)`` pairs (e.g. the spiral's
            pitch; :mod:`dualarm_gym.trajectories`).
        success: where the episode succeeds and ends (:class:`Success`), or ``None``: never.
        description: one sentence for the env pages (what the task is).
        reference: reference arm (its end-effector is S2).
        q_reference, q_tool: start joint positions [rad] of the reference and tool arms, one per
            joint (7 each on the LWR pair; :mod:`dualarm_gym.robots` has the other arms').
        force: desired normal force along ``y_R`` [N] (negative presses).
        amplitude: A of eq. (15) [m]; omega: ω [rad/s]; phase_lag: φ [rad].
        null_amplitude: B, the reference end-effector's travel along ``y_R`` [m] (0: hold).
        null_rotation: the reference end-effector's turn, a rotation vector in its start frame
            [rad], reached with the same profile ``(1 - cos ωt) / 2`` (zero: it holds its start
            orientation).
        duration: evaluation length [s] (the paper's plots show about 30 s).
        surfaces: geoms the stylus is meant to touch.
        grasp: equality constraint switched on at the start (the gripper's grasp), or ``None``.
        holds: welds that hold a free body in a hand: at the start each weld's body2 is put at
            body1's pose times the weld's ``relpose`` (MJCF) and the weld is switched on.
        tool_geom: the geom whose contact with :attr:`surfaces` is the task's contact metric
            (e.g. a held peg); ``None``: the tool arm's stylus tip.
        clearance: the scene's clearance per side of a round :attr:`tool_geom` in its hole [m],
            which the ``clearance`` condition varies about; ``None``: no hole.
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
    null_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration: float = 30.0
    surfaces: tuple[str, ...] = ()
    grasp: str | None = None
    force_ramp: float = 1.0
    motion_scale: float = 0.02
    env_id: str | None = None
    trajectory: str = "eq15"
    trajectory_params: tuple[tuple[str, float], ...] = ()
    success: Success | None = None
    description: str = ""
    holds: tuple[str, ...] = ()
    tool_geom: str | None = None
    clearance: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"a task's name must be a non-empty string, got {self.name!r}")
        if self.reference not in ARMS:
            raise choice_error(f"task {self.name!r}: reference", self.reference, ARMS)
        if self.trajectory not in TRAJECTORIES:
            raise choice_error(f"task {self.name!r}: trajectory", self.trajectory, TRAJECTORIES)
        if self.success is not None and not isinstance(self.success, Success):
            raise ConfigError(f"task {self.name!r}: success must be a Success or None, got {self.success!r}")
        for name in ("q_reference", "q_tool"):
            value = getattr(self, name)
            if len(value) == 0 or not all(math.isfinite(float(v)) for v in value):
                raise ConfigError(
                    f"task {self.name!r}: {name} must be finite joint angles [rad], one per joint of "
                    f"the arm, got {value!r}"
                )
        for name in ("force", "amplitude", "omega", "phase_lag", "null_amplitude"):
            check_number(f"task {self.name!r}: {name}", getattr(self, name))
        rotation = tuple(float(v) for v in self.null_rotation)
        if len(rotation) != 3 or not all(math.isfinite(v) for v in rotation):
            raise ConfigError(
                f"task {self.name!r}: null_rotation must be 3 finite numbers [rad], got {rotation!r}"
            )
        object.__setattr__(self, "null_rotation", rotation)
        for name in ("duration", "force_ramp"):
            check_number(f"task {self.name!r}: {name}", getattr(self, name), 0.0)
        if not self.motion_scale > 0:
            raise ConfigError(f"task {self.name!r}: motion_scale must be > 0 [m], got {self.motion_scale!r}")
        if len(self.surfaces) > layout.MAX_SURFACES:
            raise ConfigError(
                f"task {self.name!r}: at most {layout.MAX_SURFACES} surfaces, got {len(self.surfaces)}"
            )

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "target" in cls.__dict__:
            raise TypeError(
                f"{cls.__name__} overrides Task.target, which neither backend steps with: both read "
                "the episode's target table; override target_table (or register a trajectory kind)"
            )

    @property
    def tool(self) -> str:
        return other_arm(self.reference)

    def success_site_ids(self, model: mujoco.MjModel) -> tuple[int, int]:
        """The (site, frame) ids of :attr:`success` in ``model``, or ``(-1, -1)`` without one."""
        if self.success is None:
            return -1, -1
        return model.site(self.success.site).id, model.site(self.success.frame).id

    def contact_geom(self, model: mujoco.MjModel) -> int:
        """The id of the geom whose contact with the surfaces is measured (:attr:`tool_geom`)."""
        return model.geom(self.tool_geom).id if self.tool_geom is not None else tip_geom(model, self.tool)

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
        if self.holds:
            place_held(model, data, self.holds)
        r_2 = data.site_xmat[ref.ee_site].reshape(3, 3).copy()
        p_2 = data.site_xpos[ref.ee_site].copy()
        return TaskState(
            p_rel0=r_2.T @ (data.site_xpos[tool.ee_site] - p_2),
            r_rel0=r_2.T @ data.site_xmat[tool.ee_site].reshape(3, 3),
            p_null0=p_2,
            r_null0=r_2,
            tool_geom=self.contact_geom(model),
            surface_geoms=np.array([model.geom(name).id for name in self.surfaces]),
            success_sites=self.success_site_ids(model),
        )

    def z_offset(self, t: float) -> tuple[float, float]:
        """The relative target's shift along ``z_R`` and its time derivative [m], [m/s] at time
        ``t`` [s] (for ``"eq15"``, ``A (cos ωt - cos(ωt - φ))``; for ``"hold"``, zero)."""
        shift, velocity, *_ = TRAJECTORIES[self.trajectory](self, np.array([float(t)]))
        return float(shift[0, 2]), float(velocity[0, 2])

    def target_table(self, state: TaskState, times: np.ndarray) -> np.ndarray:
        """The controller's targets at ``times`` (n,) [s] after the start, one row each, laid out
        as :data:`dualarm_gym.layout.TARGET_COLUMNS` ((n, ``layout.N_TARGET``) float64).

        The relative position is the start's plus the trajectory's shift (:attr:`trajectory`);
        the desired force ramps from 0 to :attr:`force` over :attr:`force_ramp`; the reference
        end-effector's null-space target travels ``B (1 - cos ωt) / 2`` along its start y axis
        (:attr:`null_amplitude`); the phase is :meth:`phase`.
        """
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        shift, velocity, *force_scale = TRAJECTORIES[self.trajectory](self, t)
        table = np.empty((len(t), layout.N_TARGET))
        table[:, layout.TARGET["p_rel"]] = state.p_rel0 + shift
        table[:, layout.TARGET["v_rel"]] = velocity
        ramp = np.minimum(1.0, t / self.force_ramp) if self.force_ramp > 0 else np.ones_like(t)
        table[:, layout.TARGET["force"].start] = self.force * ramp * (force_scale[0] if force_scale else 1.0)
        travel = self.null_amplitude * 0.5 * (1.0 - np.cos(self.omega * t))
        table[:, layout.TARGET["p_null"]] = state.p_null0 + travel[:, None] * state.r_null0[:, 1]
        phase = self.phase(t)
        table[:, layout.TARGET["phase"]] = np.stack([np.sin(phase), np.cos(phase)], axis=1)
        if any(self.null_rotation):
            turn = 0.5 * (1.0 - np.cos(self.omega * t))
            rotations = rotation_matrices(turn[:, None] * np.asarray(self.null_rotation, dtype=float))
            table[:, layout.TARGET["r_null"]] = (state.r_null0 @ rotations).reshape(len(t), 9)
        else:  # it holds its start orientation (r_null0 times the identity, without the products)
            table[:, layout.TARGET["r_null"]] = state.r_null0.reshape(9)
        return table

    @staticmethod
    def target_row(state: TaskState, row: np.ndarray) -> Target:
        """The :class:`~dualarm_gym.controller.Target` of one row of :meth:`target_table`."""
        return Target(
            p_rel=row[layout.TARGET["p_rel"]],
            r_rel=state.r_rel0,
            v_rel=row[layout.TARGET["v_rel"]],
            force=float(row[layout.TARGET["force"].start]),
            p_null=row[layout.TARGET["p_null"]],
            r_null=row[layout.TARGET["r_null"]].reshape(3, 3),
        )

    def target(self, state: TaskState, t: float) -> Target:
        """The controller's target at time ``t`` [s] after the start (a row of :meth:`target_table`)."""
        return self.target_row(state, self.target_table(state, np.array([float(t)]))[0])

    def phase(self, t):
        """The trajectory phase ``ω t`` [rad] at time(s) ``t`` [s] (observed as its sine and
        cosine, through :meth:`target_table`)."""
        return self.omega * t

    def succeeded(self, data: mujoco.MjData, state: TaskState) -> bool:
        """Whether ``data`` (the physics' state, kinematics current) reaches :attr:`success`."""
        site, frame = state.success_sites
        if site < 0:
            return False
        local = data.site_xmat[frame].reshape(3, 3).T @ (data.site_xpos[site] - data.site_xpos[frame])
        assert self.success is not None
        return bool(np.all(local >= self.success.low) and np.all(local <= self.success.high))

    def native_refusal(self) -> str | None:
        """Why the compiled step cannot run this task (a subclass's override of a hook it
        computes itself, :data:`NATIVE_HOOKS`), or ``None``."""
        overridden = [h for h in NATIVE_HOOKS if getattr(type(self), h) is not getattr(Task, h)]
        if not overridden:
            return None
        return (
            f"task {self.name!r} ({type(self).__name__}) overrides {overridden}, which the compiled "
            "step computes itself from the task's fields; run it with backend='numpy', or express "
            "it as data (a trajectory kind through register_trajectory or an override of "
            "target_table, which both backends follow; reward weights; a Success)"
        )

    def reward(
        self,
        weights: RewardWeights,
        force_error: float,
        rel_pos_error: np.ndarray,
        action: np.ndarray,
        objective: Objective | None = None,
        t: float = 0.0,
        press: float = 0.0,
    ) -> tuple[float, dict[str, float]]:
        """The reward and its weighted terms (keys ``reward_<term>``, each reported in ``info``).

        Args:
            weights: the :class:`RewardWeights`.
            force_error: desired minus measured force along ``y_R`` [N].
            rel_pos_error: (3,) relative position error [m] (S2 coordinates).
            action: the clipped action.
            objective: the :class:`Objective` (default: ``"dense"``); its ending is the env's.
            t: the time after the step [s] (the objective's window).
            press: the pressing contact force on the surfaces, ``-contact_normal_force`` [N]
                (the ``overforce`` term).
        """
        objective = OBJECTIVES["dense"] if objective is None else objective
        scored = t > objective.reward_after(self)
        ef = force_error / objective.force_scale(self)
        em = math.hypot(rel_pos_error[0], rel_pos_error[2]) / self.motion_scale
        terms = {
            "reward_force": -weights.force * min(ef * ef, objective.force_cap(self)) if scored else 0.0,
            "reward_motion": -weights.motion * min(em * em, 4.0) if scored else 0.0,
            "reward_action": -weights.action * float(action @ action),
            "reward_time": -weights.time,
        }
        excess = max(0.0, press - objective.force_limit(self)) / objective.force_scale(self)
        terms["reward_overforce"] = -weights.overforce * excess * excess
        total = terms["reward_force"] + terms["reward_motion"] + terms["reward_action"] + terms["reward_time"]
        return total + terms["reward_overforce"], terms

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


# The hooks the compiled step computes itself from a task's fields: a subclass that overrides one
# runs on the numpy backend only (:meth:`Task.native_refusal`).
NATIVE_HOOKS = ("reward", "succeeded", "contact_force", "in_contact")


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
        description=(
            "Experiment I: the right arm's stylus presses -20 N on a table along ``y_R`` (the left "
            "end-effector's y axis, which points up, out of the table) while ``z_R`` follows eq. "
            "(15), ``z_R,des = z_R,0 + A (cos ωt - cos(ωt - φ))``, A = 0.5 m, ω = 0.15π rad/s, "
            "φ = 10°; the other relative axes hold their initial values and the null space holds "
            "the left end-effector's pose."
        ),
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
        description=(
            "Experiment II: the roles swap. The right arm's gripper (the reference) holds door 1's "
            "handle (weld ``grasp``) and opens and closes it by moving along ``y_R`` (the door's "
            "outward normal): its null-space target moves ``B (1 - cos ωt) / 2`` along ``y_R``, "
            "B = 0.10 m, and the door's arc is absorbed by the null space. The left arm's stylus "
            "presses -30 N on door 2 along ``y_R`` and oscillates along ``z_R`` as in eq. (15)."
        ),
    ),
}


# Experiment I with each arm on its own holonomic mobile base, controlled through J_RT (eq. 4).
TASKS["mobile_table"] = dataclasses.replace(
    TASKS["table"],
    name="mobile_table",
    scene="mobile_table",
    env_id="DualArmMobileTable-v0",
    description=(
        "Experiment I with each arm's base on a holonomic mobile base (planar x, y, yaw), "
        "controlled through ``J_RT`` of eq. (4); the bases start at the torso mounting."
    ),
)

# Experiment III, ours: a bimanual peg-in-hole. The start poses come from
# envs_assets/insertion_start_poses.json (scripts/insertion_start_poses.py).
_INSERTION_POSES = json.loads((ASSETS_DIR / "insertion_start_poses.json").read_text())
TASKS["insertion"] = Task(
    name="insertion",
    scene="insertion",
    reference="left",
    q_reference=tuple(_INSERTION_POSES["left"]),
    q_tool=tuple(_INSERTION_POSES["right"]),
    force=-15.0,
    trajectory="hold",
    trajectory_params=(("pitch", 0.002), ("speed", 0.02), ("start", 1.0), ("force_scale", 0.2)),
    null_rotation=(0.0, 0.0, math.radians(15.0)),
    duration=10.0,
    surfaces=(
        *(f"hole_wall_{i}_{part}" for i in range(1, 5) for part in ("low", "top")),
        *(f"hole_chamfer_{i}" for i in range(1, 5)),
        "hole_bottom",
    ),
    holds=("hold_block", "hold_peg"),
    tool_geom="peg",
    clearance=0.0005,
    success=Success(
        site="peg_tip", frame="hole_bottom", low=(-0.0105, -0.001, -0.0105), high=(0.0105, 0.002, 0.0105)
    ),
    env_id="DualArmInsertion-v0",
    description=(
        "Experiment III (ours, not the paper's): a bimanual peg-in-hole. The left arm (the "
        "reference) holds a block with a blind square hole of 21 mm (0.5 mm clearance per side, "
        "25 mm deep) and turns it by 15° about its own z axis (``(1 - cos ωt) / 2``) while the "
        "right arm's 20 mm round peg, held 5 mm outside the mouth on the hole's axis ``y_R``, "
        "presses -15 N along it and holds the other relative axes. It succeeds, and ends, when "
        "the peg's end face is within 2 mm of the hole's bottom."
    ),
)

# The paper's tasks, in the order of every table: its two experiments (the held-out study and the
# ablation run these) and the mobile form of experiment I (the comparison adds it on the LWR pair).
EXPERIMENTS: tuple[str, ...] = ("table", "cabinet")
PAPER_TASKS: tuple[str, ...] = (*EXPERIMENTS, "mobile_table")

# The scenes the tasks run in (``dualarm-info --scene``): task name -> scene.
SCENES: dict[str, str] = {name: task.scene for name, task in TASKS.items()}


def get_task(name: str) -> Task:
    """The task named ``name`` (a key of :data:`TASKS`: ``"table"``, ``"cabinet"``,
    ``"mobile_table"``, or one added by :func:`register_task`)."""
    if name not in TASKS:
        raise choice_error("task", name, TASKS)
    return TASKS[name]


def env_id_of(name: str) -> str:
    """The Gymnasium id of task ``name`` (an error naming the task where it declares none)."""
    task = get_task(name)
    if task.env_id is None:
        raise ConfigError(f"task {name!r} declares no env_id (Task.env_id)")
    return task.env_id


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
    tool = task.tool_geom if task.tool_geom is not None else f"{task.tool}_tip"
    wanted = [(mujoco.mjtObj.mjOBJ_GEOM, name) for name in (*task.surfaces, tool)]
    wanted += [(mujoco.mjtObj.mjOBJ_EQUALITY, name) for name in task.holds]
    if task.success is not None:
        wanted += [
            (mujoco.mjtObj.mjOBJ_SITE, task.success.site),
            (mujoco.mjtObj.mjOBJ_SITE, task.success.frame),
        ]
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
