"""One description of an environment step, built once, from which both backends are set up.

:class:`StepSpec` holds what an env's step is: the task, the Jacobian mode, the gains, the
columns, the observation layout, the action map, the rates and the episode length. The numpy
reference (:class:`dualarm_gym.controller.RelativeController`, the :class:`~dualarm_gym.tasks.Task`
hooks, :meth:`dualarm_gym.envs.DualArmEnv._step_numpy`) reads these objects;
:meth:`StepSpec.context_fields` turns them into the compiled step's settings, by the names of the
C context's fields (``DAG_FIELDS`` in ``dualarm_step.c``), which
:class:`dualarm_gym.native.NativeStep` sets by name. The robot side's settings, which change at
each reset, come from :meth:`dualarm_gym.robot.RobotSide.context_fields` the same way; the task's
start orientations and the episode's target table from
:meth:`dualarm_gym.native.NativeStep.set_task_state`. ``tests/test_step_spec.py``
checks that together they fill every setting of the context.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from dualarm_gym import layout, robots
from dualarm_gym.config import EnvConfig
from dualarm_gym.controller import Gains, JacobianMode, make_gains, substeps_per_control
from dualarm_gym.errors import ConfigError
from dualarm_gym.model import ArmIndices
from dualarm_gym.tasks import Task, get_task

MAX_JOINT_SPEED = 20.0  # [rad/s]: beyond this (≈ 6× the LWR's limits) the simulation has diverged


@dataclasses.dataclass(frozen=True, eq=False)
class StepSpec:
    """What one step of an env is, fixed at construction.

    Attributes:
        config: the env's :class:`~dualarm_gym.config.EnvConfig`.
        task: the :class:`~dualarm_gym.tasks.Task`.
        mode: the :class:`~dualarm_gym.controller.JacobianMode` (``J_R`` or ``J'_R``).
        gains: the :class:`~dualarm_gym.controller.Gains`.
        cols: the :class:`~dualarm_gym.model.ArmIndices` of the model.
        obs_layout: the :class:`~dualarm_gym.layout.ObservationLayout`.
        action_map: (N_EFFECTS, n_action) read-only: ``effects = action_map @ a``.
        n_substeps: physics steps per env step; dt: the control period [s].
        max_steps: env steps per episode.
        max_joint_speed: the joint speed beyond which the simulation has diverged [rad/s].
        tool_geom: the stylus tip's geom id; surface_geoms: the task's surfaces' geom ids.
        success_sites: the (site, frame) site ids of the task's success, or ``(-1, -1)``.
    """

    config: EnvConfig
    task: Task
    mode: JacobianMode
    gains: Gains
    cols: ArmIndices
    obs_layout: layout.ObservationLayout
    action_map: np.ndarray
    n_substeps: int
    dt: float
    max_steps: int
    max_joint_speed: float
    tool_geom: int
    surface_geoms: tuple[int, ...]
    success_sites: tuple[int, int]

    @classmethod
    def build(cls, model: mujoco.MjModel, config: EnvConfig) -> StepSpec:
        """The spec of an env of ``config`` on ``model`` (compiled from the task's scene)."""
        task = robots.task_for(get_task(config.task), config.robot_model)
        if config.trajectory is not None:  # another kind of relative trajectory (e.g. a search)
            task = dataclasses.replace(task, trajectory=config.trajectory)
        n_substeps = substeps_per_control(model, config.control_hz)
        dt = n_substeps * model.opt.timestep
        max_steps = int(round(config.episode_seconds / dt))
        if max_steps < 1:
            raise ConfigError(
                f"episode_seconds={config.episode_seconds!r} is shorter than one control period ({dt} s)"
            )
        cols = ArmIndices(model, task.reference)
        if cols.n > layout.MAX_COLUMNS:
            raise ConfigError(f"the step handles at most {layout.MAX_COLUMNS} columns, got {cols.n}")
        action_map = config.action_map(task.force)
        action_map.setflags(write=False)
        return cls(
            config=config,
            task=task,
            mode=JacobianMode.parse(config.jacobian),
            gains=make_gains(config.gains),
            cols=cols,
            obs_layout=layout.ObservationLayout(cols.n),
            action_map=action_map,
            n_substeps=n_substeps,
            dt=dt,
            max_steps=max_steps,
            max_joint_speed=MAX_JOINT_SPEED,
            tool_geom=task.contact_geom(model),
            surface_geoms=tuple(model.geom(name).id for name in task.surfaces),
            success_sites=task.success_site_ids(model),
        )

    @property
    def n_action(self) -> int:
        return self.action_map.shape[1]

    @property
    def loss_steps(self) -> int:
        """Steps out of contact in the scored window that end an episode (0: never)."""
        return self.config.reward.loss_steps(self.dt)

    @property
    def end_penalty(self) -> float:
        """The reward of each step an ended episode no longer has (:meth:`Objective.end_penalty`)."""
        return self.config.reward.end_penalty(self.task, self.config.reward_weights, self.n_action)

    def context_fields(self) -> dict[str, Any]:
        """The compiled step's settings that this spec fixes: C field name -> value(s)."""
        cols, g, task, obs = self.cols, self.gains, self.task, self.obs_layout
        action_map = np.zeros((layout.N_EFFECTS, layout.MAX_ACTION))
        action_map[:, : self.n_action] = self.action_map
        zeros6 = np.zeros(6)
        return {
            # the step
            "n": cols.n,
            "n_substeps": self.n_substeps,
            "dt": self.dt,
            "max_steps": self.max_steps,
            "max_joint_speed": self.max_joint_speed,
            "mode_jr": int(self.mode is JacobianMode.JR),
            "null_static": int(self.config.null_space == "static"),
            # the columns and the sites, sensors and bodies they need
            "mobile": int(cols.mobile),
            "force_axis": cols.force_axis,
            "ref_ee": cols.ref.ee_site,
            "tool_ee": cols.tool.ee_site,
            "tool_ft": cols.tool.ft_site,
            "tool_body": cols.tool.tool_body,
            "force_adr": cols.tool.force_adr,
            "torque_adr": cols.tool.torque_adr,
            "ref_col0": cols.ref_dofs.start,
            "ref_col1": cols.ref_dofs.stop,
            "n_tool_base": len(cols.tool_base_dofs),
            "tool_base_cols": cols.tool_base_dofs,
            "n_base": len(cols.base_dofs),
            "base_dofs": cols.base_dofs,
            "base_qpos": cols.base_qpos,
            "base_home": cols.base_home,
            "dofs": cols.dofs,
            "actuators": cols.actuators,
            "qpos_idx": cols.qpos,
            "weight": cols.weight,
            # the observation and the action
            "n_obs": obs.size,
            "obs_off": obs.offsets(),
            "obs_low": obs.low,
            "obs_high": obs.high,
            "n_action": self.n_action,
            "action_map": action_map,
            # the gains
            "kp": g.kp_array,
            "kd": g.kd_array,
            "kf": g.kf,
            "kf_i": g.kf_i,
            "kd_force": g.kd_force,
            "integral_limit": g.integral_limit,
            "force_feedforward": int(g.force_feedforward),
            "inertia_shaping": int(g.inertia_shaping),
            "null_kp": g.null_kp_array,
            "null_kd": g.null_kd_array,
            "null_ki": g.null_ki_array,
            "null_ki_any": int(g.null_ki_any),
            "base_kp": np.tile(g.base_kp_array, 2) if cols.mobile else zeros6,
            "base_kd": np.tile(g.base_kd_array, 2) if cols.mobile else zeros6,
            "force_law": layout.FORCE_LAWS.index(g.force_law),
            **{f"aim_{f.name}": getattr(g.adaptive, f.name) for f in dataclasses.fields(g.adaptive)},
            **{f"ind_{f.name}": getattr(g.indirect, f.name) for f in dataclasses.fields(g.indirect)},
            # the task
            # (its target table and start orientations come at each reset: set_task_state)
            "success_site": self.success_sites[0],
            "success_frame": self.success_sites[1],
            "success_low": task.success.low if task.success is not None else zeros6[:3],
            "success_high": task.success.high if task.success is not None else zeros6[:3],
            "motion_scale": task.motion_scale,
            "reward_weights": self.config.reward_weights.as_tuple(),
            "reward_contact": int(self.config.reward_force == "contact"),
            "reward_after": self.config.reward.reward_after(task),
            "force_unit": self.config.reward.force_scale(task),
            "force_cap": self.config.reward.force_cap(task),
            "force_limit": self.config.reward.force_limit(task),
            "loss_steps": self.loss_steps,
            "end_penalty": self.end_penalty,
            "tool_geom": self.tool_geom,
            "n_surface": len(self.surface_geoms),
            "surface_geoms": self.surface_geoms,
        }
