"""Gymnasium environments: the paper's experiments with the analytic controller as base action layer.

By default the action is a residual on the analytic controller's gains: ``a ∈ [-1, 1]⁶``, the
first five entries scale the motion stiffness of the relative axes ``x, z, rx, ry, rz`` and the
sixth the force gains, each by ``2 ** (residual_scale · a)`` (:data:`dualarm_gym.layout.ACTION`);
``action_mode`` picks a VICES-style variable impedance or a delta-pose action instead
(:data:`dualarm_gym.layout.ACTION_MODES`). The all-zero action is exactly the analytic controller.
The policy acts at ``control_hz``; between its actions the robot side holds the torque
(zero-order hold) while physics runs at 1 kHz.

The env composes its parts; it does not contain them:

* :class:`~dualarm_gym.config.EnvConfig`: the settings, validated once;
* :class:`~dualarm_gym.tasks.Task`: start state, target, reward, contact metric;
* :class:`~dualarm_gym.controller.RelativeController` (eq. 14) and
  :class:`~dualarm_gym.robot.RobotSide` (the robot side and its F/T sensor, ideal or FRI:
  :class:`~dualarm_gym.robot.RobotConfig`);
* :class:`~dualarm_gym.conditions.Randomizer`: the randomised conditions drawn at each reset
  (:class:`~dualarm_gym.conditions.Conditions`; none by default);
* :mod:`dualarm_gym.layout`: the observation and step-output tables;
* :class:`~dualarm_gym.native.NativeStep`: the compiled step, the product. ``backend="numpy"``
  runs :meth:`DualArmEnv._step_numpy`, the plainly written reference that the tests hold the
  compiled step to.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from dualarm_gym import description, kinematics, layout, native, robots
from dualarm_gym.conditions import Conditions, Randomizer
from dualarm_gym.config import EnvConfig
from dualarm_gym.controller import (
    Gains,
    JacobianMode,
    RelativeController,
    Residual,
    Target,
    rotation_error,
)
from dualarm_gym.envs.copies import CopiedWithItsStep
from dualarm_gym.envs.rendering import make_camera, render
from dualarm_gym.envs.step_info import check_tare, step_info
from dualarm_gym.errors import ConfigError, InvalidAction, StateError
from dualarm_gym.kinematics import RelativeState, relative_state
from dualarm_gym.robot import RobotConfig, RobotSide, add_joint_friction
from dualarm_gym.step_spec import StepSpec
from dualarm_gym.tasks import Objective, RewardWeights, Task, TaskState, get_task

_OUT_REWARD = layout.OUT["reward"].start  # index into the step outputs, resolved once
_OUT_CONTACT_LOST = layout.OUT["contact_lost"].start
_OUT_SUCCESS = layout.OUT["success"].start
_OUT_END = layout.OUT["reward_end"].start
_FALLBACK_WARNED = False


def _warn_numpy_fallback(reason: str) -> None:
    global _FALLBACK_WARNED
    if not _FALLBACK_WARNED:
        _FALLBACK_WARNED = True
        warnings.warn(
            f"dualarm_gym: the compiled step is unavailable ({reason}); using the numpy reference "
            "path, which computes the same but is several times slower. Pass backend='numpy' to "
            "choose it explicitly.",
            RuntimeWarning,
            stacklevel=4,
        )


class DualArmEnv(CopiedWithItsStep, gym.Env):
    """One of the paper's experiments under the analytic controller, with residual-gain actions.

    Args:
        task: ``"table"`` (experiment I), ``"cabinet"`` (experiment II) or ``"mobile_table"``
            (experiment I on mobile bases, through ``J_RT``).
        jacobian: ``"JR"`` (with the wrench transformation matrix) or ``"JR_prime"`` (without).
        control_hz: user-controller and policy rate [Hz]; must divide the 1 kHz physics rate.
        gains: gain preset, ``"paper"``, ``"tuned"``, ``"adaptive"`` or ``"indirect"`` (the tuned
            preset with an adaptive force law, docs/adaptive.md), a :class:`~dualarm_gym.controller.Gains`,
            or a mapping of some of its fields, the others the ``"paper"`` preset's
            (:func:`~dualarm_gym.controller.make_gains`).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        episode_seconds: episode length [s].
        residual_scale: k in the ``2 ** (k · a)`` gain factors (k = 2: factors in [1/4, 4]).
        friction_range: contact friction of stylus and surface, drawn per episode [-].
        force_noise: standard deviation of the F/T sensor's force noise [N] (moment noise is
            this times 0.05 m).
        reward_weights: the reward's weights by name, a
            :class:`~dualarm_gym.tasks.RewardWeights` or a mapping such as
            ``{"force": 1.0, "motion": 4.0, "action": 0.01}`` (missing names keep their default).
        width, height: rendered image size [px].
        backend: ``"native"`` (the compiled step of :mod:`dualarm_gym.native`; an error if it
            cannot be built), ``"numpy"`` (the reference implementation) or ``"auto"`` (native
            where it builds, else numpy with a warning). Both compute the same equations; the
            tests hold them to each other.
        null_space: the null-space projector of eq. (14): ``"dynamic"`` (dynamically consistent,
            ``I - J_Rᵀ Λ_R J_R M⁻¹``: the null-space task does not accelerate the relative task)
            or ``"static"`` (eq. 14 exactly as printed, ``I - J_Rᵀ J_R⁺ᵀ``).
        robot: the robot side: ``"ideal"`` (an ideal torque source with exact gravity
            compensation), ``"fri"`` (the KUKA LWR under FRI: Cartesian damping, one cycle of
            command delay, a filtered and drifting F/T sensor, joint friction, an imperfect
            dynamics model; docs/fri.md), a :class:`~dualarm_gym.robot.RobotConfig`, or a dict
            of its fields (those effects alone, for ablations).
        conditions: randomised conditions drawn at each reset and reported in its
            ``info["conditions"]``: ``None`` (none: the env is exactly as without them),
            ``"all"`` (every condition over its documented range, docs/conditions.md), a
            :class:`~dualarm_gym.conditions.Conditions`, or a dict of some of its ranges, e.g.
            ``{"surface_friction": (0.1, 0.8), "tool_mass": (-0.3, 0.3)}``.
        split: which part of each condition's range is drawn: ``"train"`` (the inner part),
            ``"heldout"`` (the outer parts, disjoint from it) or ``None`` (the whole range).
        action_mode: what the action is (:data:`dualarm_gym.layout.ACTION_MODES`): ``"gains"``
            (6: a residual on the stiffness of the five motion axes and on the force gains),
            ``"impedance"`` (19, VICES-style: stiffness and damping of each motion axis, the
            force law's kf, kf_i and damping, and shifts of the target pose and force set-point)
            or ``"delta_pose"`` (6: shifts of the target pose on the motion axes and of the force
            set-point, gains fixed). The zero action is the analytic controller in each.
        target_scale: (position [m], rotation [rad]) shift of the relative target at ``a = ±1``.
        force_target_scale: force set-point shift at ``a = ±1``, as a fraction of the task's
            desired force [-].
        reward_force: the force the reward's force term scores: ``"reading"`` (the F/T reading,
            what the robot senses) or ``"contact"`` (MuJoCo's contact force, ``info``'s
            ``contact_normal_force``: a privileged training signal; the observation is the same).
        robot_model: the dual-arm robot (:func:`dualarm_gym.robots.robot_models`): ``"lwr"``
            (the paper's KUKA LWR 4+ pair), ``"panda"``, ``"iiwa"`` (the LBR iiwa 7 R800),
            ``"ur5e"`` (6 joints per arm) or ``"iiwa_ur5e"`` (7 + 6), each mounted in the LWR
            pair's place (docs/robots.md); the table, cabinet and insertion tasks. The joint friction
            of ``robot="fri"`` is the LWR's, so the other arms take the FRI robot side without
            it. A :class:`~dualarm_gym.robots.DualArmRobot` of your own is registered
            (:func:`~dualarm_gym.robots.register_robot`) and then named by its ``name``.
        reward: what the return counts (:data:`dualarm_gym.tasks.OBJECTIVES`): ``"dense"`` (every
            step: force, motion and action terms) or ``"score"`` (the squared force error [N²] after
            the 1 s ramp only, a contact lost for 0.25 s ending the episode; with
            ``reward_force="contact"`` it is the evaluation's score), ``"insert"`` (-1 a step until
            a task's success ends the episode: minus the steps it took), or an ``Objective``.
        trajectory: the kind of relative trajectory (:data:`dualarm_gym.tasks.TRAJECTORIES`) in
            place of the task's own, ``None``: the task's; e.g. ``"spiral"``, the classical search
            of industrial insertion (a spiral across the pressing axis, from the force ramp's end).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        task: str = "table",
        jacobian: str = "JR",
        control_hz: float = 125,
        gains: str | Gains | Mapping[str, Any] = "paper",
        render_mode: str | None = None,
        episode_seconds: float = 10.0,
        residual_scale: float = 2.0,
        friction_range: tuple[float, float] = (0.25, 0.35),
        force_noise: float = 0.2,
        reward_weights: RewardWeights | dict[str, float] | None = None,
        width: int = 480,
        height: int = 360,
        backend: str = "auto",
        null_space: str = "dynamic",
        robot: str | RobotConfig | dict[str, Any] = "ideal",
        conditions: str | Conditions | dict[str, Any] | None = None,
        split: str | None = None,
        action_mode: str = "gains",
        target_scale: tuple[float, float] = (0.02, 0.05),
        force_target_scale: float = 0.25,
        reward_force: str = "reading",
        robot_model: str | robots.DualArmRobot = "lwr",
        reward: str | Objective = "dense",
        trajectory: str | None = None,
    ):
        self._config = config = EnvConfig(
            task=task,
            jacobian=jacobian,
            control_hz=control_hz,
            gains=gains,
            render_mode=render_mode,
            episode_seconds=episode_seconds,
            residual_scale=residual_scale,
            friction_range=friction_range,
            force_noise=force_noise,
            reward_weights=reward_weights,  # type: ignore[arg-type]
            width=width,
            height=height,
            backend=backend,
            null_space=null_space,
            robot=robot,
            conditions=conditions,
            split=split,
            action_mode=action_mode,
            target_scale=target_scale,
            force_target_scale=force_target_scale,
            reward_force=reward_force,
            robot_model=robot_model,
            reward=reward,
            trajectory=trajectory,
        )
        self.render_mode = config.render_mode
        self.model = robots.scene_model(config.robot_model, get_task(config.task).scene)
        # which parts make each arm; kept so that a copy's model (a new MjModel) gets it too
        self._description = description.of(self.model)
        self.data = mujoco.MjData(self.model)
        self.step_spec = spec = StepSpec.build(self.model, config)
        self.cols = spec.cols
        self.controller = RelativeController(
            self.model, self.cols, self.gains, self.mode, self.dt, config.null_space
        )
        # the conditions keep the model's nominal values, so they come before the joint friction
        self._randomizer: Randomizer | None = None
        if config.conditions.enabled:
            self._randomizer = Randomizer(self.model, self.cols, self.task, config.conditions, config.split)
        if config.robot.friction_scale > 0 and config.conditions.friction_scale is None:
            add_joint_friction(self.model, self.cols, config.robot.friction_scale)
        rz = self._randomizer
        self.robot = RobotSide(
            self.model,
            self.cols,
            config.robot,
            rz is not None and rz.needs_dynamics_model,
            force_noise=config.force_noise,
            reading_dt=self.dt,
            start_bias=config.conditions.ft_bias is not None,
        )
        # The user side's own kinematic model of the robot: the physics model itself, or, with a
        # base calibration error, a copy whose tool-arm base sits where the controller believes it.
        self._kin: tuple[mujoco.MjModel, mujoco.MjData] | None = None
        if rz is not None and rz.calibrates:
            model_kin = copy.deepcopy(self.model)
            self._kin = (model_kin, mujoco.MjData(model_kin))
        self.obs_layout = spec.obs_layout
        self._friction_geoms = [self.task.contact_geom(self.model)] + [
            self.model.geom(name).id for name in self.task.surfaces
        ]
        joints = (
            kinematics.relative_jacobian_mobile_joints
            if self.cols.mobile
            else kinematics.relative_jacobian_joints
        )
        self.relative_jacobian_joints = joints(self.model, self.task.reference)

        self._action_map = spec.action_map  # (N_EFFECTS, n_action)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(spec.n_action,), dtype=np.float32)
        self.observation_space = spaces.Box(self.obs_layout.low, self.obs_layout.high, dtype=np.float32)

        self._state: TaskState | None = None
        self._target: Target | None = None
        self._targets = np.zeros((1, layout.N_TARGET))  # the episode's target table (reset's)
        self._tau = np.zeros(self.cols.n)
        self._counter = np.zeros(1, dtype=np.int64)  # _step_count's; a batched env's envs share its counts
        self._loss_count = 0  # the numpy step's steps out of contact in the scored window
        self._fresh = False
        self._rel: RelativeState | None = None
        self._last_obs = np.zeros(self.obs_layout.size, dtype=np.float32)
        self._wrench = np.zeros(6)
        self._renderer = None
        self._viewer = None
        self._closed = False
        self._camera = make_camera()
        self._native = self._make_native(config.backend)

    def _make_native(self, backend: str) -> native.NativeStep | None:
        if backend == "numpy":
            return None
        refusal = self.task.native_refusal()
        if refusal is not None:
            if backend == "native":
                raise ConfigError(refusal)
            _warn_numpy_fallback(refusal)
            return None
        try:
            return native.NativeStep(self.model, self.data, self.step_spec, self.robot, self._kin)
        except native.NativeUnavailable as exc:
            if backend == "native":
                raise
            _warn_numpy_fallback(str(exc))
            return None

    # -- settings, fixed at construction (the compiled step holds a copy of them) ---------------
    config = property(lambda self: self._config, doc="The :class:`~dualarm_gym.config.EnvConfig`.")
    task = property(lambda self: self.step_spec.task, doc="The :class:`~dualarm_gym.tasks.Task`.")
    gains = property(lambda self: self.step_spec.gains, doc="The :class:`~dualarm_gym.controller.Gains`.")
    mode = property(
        lambda self: self.step_spec.mode, doc="The :class:`~dualarm_gym.controller.JacobianMode`."
    )
    residual_scale = property(
        lambda self: self._config.residual_scale, doc="k in the ``2 ** (k a)`` factors."
    )
    reward_weights = property(lambda self: self._config.reward_weights, doc="The reward's weights.")
    force_noise = property(lambda self: self._config.force_noise, doc="F/T force noise std [N].")
    friction_range = property(lambda self: self._config.friction_range, doc="Contact friction range [-].")
    n_substeps = property(lambda self: self.step_spec.n_substeps, doc="Physics steps per env step.")
    dt = property(lambda self: self.step_spec.dt, doc="Control period [s].")
    max_steps = property(lambda self: self.step_spec.max_steps, doc="Env steps per episode.")
    control_hz = property(lambda self: self._config.control_hz, doc="Control rate [Hz].")
    backend = property(
        lambda self: "numpy" if self._native is None else "native",
        doc='The step this env runs: ``"native"`` (compiled) or ``"numpy"`` (the reference).',
    )

    @property
    def observation_structure(self) -> OrderedDict[str, int]:
        """Ordered ``name -> size`` of the observation's entries (Gymnasium v5 convention)."""
        return OrderedDict(self.obs_layout.structure)

    @property
    def task_state(self) -> TaskState | None:
        """What the task remembers from the episode's start (``None`` before the first reset)."""
        return self._state

    # -- the env's relative-task interface -------------------------------------------------
    def relative_jacobian(self) -> np.ndarray:
        """(6, n) relative Jacobian of this env's mode at the current state (n = 14; 20 for the
        mobile task, ``J_RT`` of eq. 4), columns as :attr:`relative_jacobian_joints`."""
        fn = kinematics.relative_jacobian_mobile if self.cols.mobile else kinematics.relative_jacobian
        return fn(self.model, self.data, self.task.reference, self.mode is JacobianMode.JR)

    def relative_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p, R)`` of the tool end-effector in the reference end-effector frame."""
        return kinematics.relative_pose(self.model, self.data, self.task.reference)

    @property
    def native(self) -> native.NativeStep | None:
        """The compiled step this env runs, or ``None`` on the numpy path (:attr:`backend`)."""
        return self._native

    @property
    def time(self) -> float:
        return self._step_count * self.dt

    @property
    def _step_count(self) -> int:  # control cycles since the reset
        return int(self._counter[0])

    @_step_count.setter
    def _step_count(self, value: int) -> None:
        self._counter[0] = value

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rz = self._randomizer
        conditions = rz.draw(self.np_random) if rz is not None else {}
        if "surface_friction" in conditions:
            friction = conditions["surface_friction"]
        else:
            friction = self.np_random.uniform(*self.friction_range)
        self.model.geom_friction[self._friction_geoms, 0] = friction
        if rz is not None:
            rz.apply_model(self.model, conditions)
        self._state = self.task.initialize_episode(self.model, self.data)
        if rz is not None:
            rz.apply_surface(self.model, self.data, conditions)
            if self._kin is not None:
                rz.apply_calibration(self._kin[0], conditions)
                self._state = self._controller_start(self._state)
        drawn = self.robot.reset(self.np_random, self.data, conditions, self._native)
        self._fresh = True
        self.controller.reset()
        self._step_count = 0
        self._loss_count = 0
        info = {"friction": friction, "diverged": False, **drawn}
        if rz is not None:
            info["conditions"] = {
                k: v.copy() if isinstance(v, np.ndarray) else v for k, v in conditions.items()
            }
        self._targets = self.task.target_table(self._state, np.arange(self.max_steps + 1) * self.dt)
        if self._native is not None:
            nat = self._native
            nat.set_task_state(self._state, self._targets)
            nat.reset()
            return nat.obs.copy(), info
        self._target = self._target_now()
        self._wrench = self._measure_wrench()
        self._last_obs = self._observation_numpy()
        return self._last_obs.copy(), info

    def step(self, action):
        if self._state is None:
            raise StateError("step() called before reset(); call env.reset() first")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise InvalidAction(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if self._native is not None:
            reward, diverged, out = self._step_native(action)
            obs = self._native.obs.copy()
        else:
            reward, diverged, out = self._step_numpy(action)
            obs = self._last_obs.copy()
        terminated = diverged or bool(out[_OUT_CONTACT_LOST]) or bool(out[_OUT_SUCCESS])
        truncated = not terminated and self._step_count >= self.max_steps
        info = step_info(out, diverged, self.time, self.task.success is not None)
        check_tare(self.config.robot.ft_tare_seconds, info["time"], info["in_contact"])
        if self.render_mode == "human" and not diverged:
            self.render()
        return obs, reward, terminated, truncated, info

    def diverged_reward(self) -> float:
        """A diverged step's reward: ``end_penalty`` for it and each step the episode loses."""
        return self.step_spec.end_penalty * (self.max_steps - self._step_count + 1)

    def _step_native(self, action: np.ndarray) -> tuple[float, bool, np.ndarray]:
        """One step through the compiled step; returns ``(reward, diverged, step outputs)``."""
        nat = self._native
        assert nat is not None
        nat.action[:] = action
        return self._finish_native_step(nat.step())

    def _finish_native_step(self, status: int, count: bool = True) -> tuple[float, bool, np.ndarray]:
        """What follows a compiled step that returned ``status`` (here, and for each env of the
        batched :class:`~dualarm_gym.envs.vector.DualArmVectorEnv`, which counts the step itself:
        ``count=False``): a used-up noise block is refilled and the step made again; returns
        ``(reward, diverged, step outputs)``."""
        nat = self._native
        assert nat is not None
        if status == layout.NEED_NOISE:
            self.robot.refill_noise(self.np_random, nat)
            status = nat.step()
        if status == layout.BAD_ACTION:
            raise InvalidAction(f"action must be finite, got {nat.action}")
        self._step_count += count
        if status == layout.DIVERGED:
            return self.diverged_reward(), True, nat.out
        return float(nat.out[_OUT_REWARD]), False, nat.out

    def _step_numpy(self, action: np.ndarray) -> tuple[float, bool, np.ndarray]:
        """The reference step, in plain numpy: what ``dag_step`` in ``dualarm_step.c`` computes.

        Returns ``(reward, diverged, step outputs)``, the outputs laid out as
        :data:`dualarm_gym.layout.STEP_OUTPUTS`.
        """
        if not np.all(np.isfinite(action)):
            raise InvalidAction(f"action must be finite, got {action}")
        action = np.clip(action, -1.0, 1.0)  # the Box convention: clip
        residual = Residual.from_effects(self._action_map @ action)

        m, d = self.model, self.data
        out = np.zeros(layout.N_OUT)
        self._target = self._target_now()
        diverged = False
        for k in range(self.n_substeps):
            if k > 0 or not self._fresh:
                mujoco.mj_step1(m, d)
            if k == 0:
                # at a fresh state (right after the last observation) its measurements are reused
                rel = self._rel if self._fresh else None
                if not self._fresh:
                    self._wrench = self._measure_wrench()
                    if self._kin is not None:
                        rel = self._relative_state()
                self._tau = self.controller.torque(d, self._target, self._wrench, residual, rel)
                if not np.all(np.isfinite(self._tau)):
                    diverged = True
                    break
                self.robot.command(d, self._tau, self.robot.jitter)
            self.robot.apply(d, k)
            mujoco.mj_step2(m, d)
            self.robot.sense(d)
        self._step_count += 1
        self._fresh = False
        # NaN fails every comparison, so this also catches a non-finite state
        diverged = diverged or not (
            np.abs(d.qvel).max() < self.step_spec.max_joint_speed and np.all(np.isfinite(d.qpos))
        )
        if diverged:
            out[layout.OUT["desired_force"]] = self._target.force
            return self.diverged_reward(), True, out

        # MuJoCo's contact force of the last physics step, read while its constraint forces are
        # current (the next mj_step1 rebuilds the contacts and leaves efc_force stale), in that
        # step's reference frame: the same instant as the F/T reading, an acceleration-stage sensor.
        contact = self.task.contact_force(m, d, self._state)
        r_2 = d.site_xmat[self.cols.ref.ee_site].reshape(3, 3)
        contact_normal = float(r_2[:, self.cols.force_axis] @ contact)
        # Position and velocity stages of the new state (no integration): the observation reads
        # them, and the next step's first physics step reuses them.
        mujoco.mj_step1(m, d)
        self._fresh = True
        self._wrench = self._measure_wrench()
        self._target = self._target_now()
        self._last_obs = self._observation_numpy()
        assert self._rel is not None  # made by _observation_numpy
        rel_err = self._target.p_rel - self._rel.p_rel
        normal = float(self._wrench[self.cols.force_axis])
        scored = contact_normal if self.config.reward_force == "contact" else normal
        objective = self.config.reward
        reward, terms = self.task.reward(
            self.reward_weights,
            self._target.force - scored,
            rel_err,
            action,
            objective,
            self.time,
            -contact_normal,
        )
        for name, value in terms.items():
            out[layout.OUT[name]] = value
        spec = self.step_spec
        if spec.loss_steps > 0 and self.time > objective.reward_after(self.task):
            self._loss_count = 0 if contact_normal < layout.IN_CONTACT_FORCE else self._loss_count + 1
            if self._loss_count >= spec.loss_steps:  # the episode ends, its missing steps at worst
                out[_OUT_CONTACT_LOST] = 1.0
                out[_OUT_END] = spec.end_penalty * (self.max_steps - self._step_count)
        if self.task.succeeded(d, self._state):  # ends the episode well, whatever else it did
            out[_OUT_SUCCESS] = 1.0
            out[_OUT_CONTACT_LOST] = out[_OUT_END] = 0.0
        reward = reward + float(out[_OUT_END])
        out[layout.OUT["reward"]] = reward
        out[layout.OUT["normal_force"]] = normal
        out[layout.OUT["desired_force"]] = self._target.force
        out[layout.OUT["contact_normal_force"]] = contact_normal
        out[layout.OUT["rel_pos_error"]] = rel_err
        return reward, False, out

    def _controller_kinematics(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The model and data the user side's kinematics come from: the physics' own, or (with a
        base calibration error) its own kinematic model brought to the physics' joint positions."""
        if self._kin is None:
            return self.model, self.data
        model_kin, data_kin = self._kin
        data_kin.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(model_kin, data_kin)
        mujoco.mj_comPos(model_kin, data_kin)
        return model_kin, data_kin

    def _relative_state(self) -> RelativeState:
        """The relative state the controller measures (through its own kinematics)."""
        return relative_state(*self._controller_kinematics(), self.cols, self.mode.wrench_transform)

    def _controller_start(self, state: TaskState) -> TaskState:
        """``state`` with the start's relative pose as the controller measures it (its own
        kinematics): what it then holds and moves from."""
        _, d = self._controller_kinematics()
        r_2 = d.site_xmat[self.cols.ref.ee_site].reshape(3, 3)
        p_2 = d.site_xpos[self.cols.ref.ee_site]
        return dataclasses.replace(
            state,
            p_rel0=r_2.T @ (d.site_xpos[self.cols.tool.ee_site] - p_2),
            r_rel0=r_2.T @ d.site_xmat[self.cols.tool.ee_site].reshape(3, 3),
        )

    def _measure_wrench(self) -> np.ndarray:
        """The F/T reading the user side gets (:meth:`~dualarm_gym.robot.RobotSide.measure_wrench`),
        through the controller's own frames where it has its own kinematic model."""
        frames = None if self._kin is None else self._controller_kinematics()[1]
        return self.robot.measure_wrench(self.data, self.np_random, frames)

    def _observation_numpy(self) -> np.ndarray:
        """The observation at the current (fresh) state, entry by entry as
        :data:`dualarm_gym.layout.OBSERVATION`; also caches the relative state."""
        d = self.data
        self._rel = rel = self._relative_state()
        tgt = self._target
        assert tgt is not None
        values = {
            "rel_pos_error": tgt.p_rel - rel.p_rel,
            "rel_rot_error": rotation_error(tgt.r_rel, rel.r_rel),
            "rel_twist": rel.jac @ d.qvel[self.cols.dofs],
            "wrench": self._wrench,
            "desired_force": tgt.force,
            "phase": self._targets[min(self._step_count, len(self._targets) - 1), layout.TARGET["phase"]],
            "episode_fraction": self._step_count / self.max_steps,
            "joint_pos": d.qpos[self.cols.qpos],
            "joint_vel": d.qvel[self.cols.dofs],
        }
        obs = np.empty(self.obs_layout.size)
        for name, where in self.obs_layout.slices.items():
            obs[where] = values[name]
        obs = np.nan_to_num(obs, nan=0.0)
        return np.clip(obs, self.obs_layout.low, self.obs_layout.high).astype(np.float32)

    def _target_now(self) -> Target:
        """The target of the current control step: its row of the episode's target table (the
        last row past the table's end), the rows the compiled step reads too."""
        row = self._targets[min(self._step_count, len(self._targets) - 1)]
        assert self._state is not None  # made by reset
        return Task.target_row(self._state, row)

    # -- rendering -------------------------------------------------------------------------
    def render(self):
        if self._closed:
            raise StateError("the environment is closed; make a new one")
        return render(self)

    def close(self):
        if self._native is not None:
            self._native.close()
        self._closed = True  # render() then says so instead of opening another GL context
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
