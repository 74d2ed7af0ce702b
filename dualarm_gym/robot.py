"""The robot side of Jamisola et al.'s controller (eqs. 11-13), ideal or as the KUKA LWR 4+ under
FRI: its settings (:class:`RobotConfig`, :data:`ROBOT_PRESETS`), the LWR's joint friction, and
:class:`RobotSide`, which runs at every physics step and models the F/T sensor.

The robot side acts every physics step: it adds its dynamics compensation (MuJoCo's bias forces
``qfrc_bias``: gravity, Coriolis and centrifugal) to the user torque, which it holds between user
updates (zero-order hold). Its joint damping ``D(d_c)`` is the joints' MJCF ``damping``, which
MuJoCo integrates implicitly every physics step (an explicit ``-D q̇`` torque held for 8 ms would
be unstable on the light wrist links).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from dualarm_gym import layout
from dualarm_gym.controller import tool_wrench
from dualarm_gym.errors import (
    ConfigError,
    DualArmError,
    check_integer,
    check_number,
    check_pair,
    parse_settings,
)
from dualarm_gym.kinematics import world_site_jacobian
from dualarm_gym.model import ArmIndices

NOISE_BLOCK = 1024  # sensor readings' random draws made per call to the env's generator
# the conditions (:mod:`dualarm_gym.conditions`) that draw a field of the episode's RobotConfig
ROBOT_FIELDS = ("delay_cycles", "cartesian_damping", "ft_cutoff_hz", "friction_scale", "model_error")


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
        ft_tare_seconds: the F/T tare [s]: the readings of the control cycles that start within
            this time of the episode's start are averaged, and that average is subtracted from
            every reading (docs/fri.md, "F/T tare"); 0: no tare. Shorter than the episode
            (checked by the env, which knows its length).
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
    ft_tare_seconds: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        damping = check_number("robot.cartesian_damping", self.cartesian_damping, 0.0, 2.0)
        set_(self, "cartesian_damping", damping)
        set_(
            self,
            "cartesian_stiffness",
            check_pair("robot.cartesian_stiffness", self.cartesian_stiffness, "(N/m, Nm/rad)"),
        )
        set_(self, "delay_cycles", check_integer("robot.delay_cycles", self.delay_cycles, 0))
        if self.delay_cycles > layout.MAX_DELAY_CYCLES:
            raise ConfigError(
                f"robot.delay_cycles must be at most {layout.MAX_DELAY_CYCLES}, got {self.delay_cycles}"
            )
        set_(self, "jitter_ms", check_integer("robot.jitter_ms", self.jitter_ms, 0))
        set_(self, "ft_cutoff_hz", check_number("robot.ft_cutoff_hz", self.ft_cutoff_hz, 0.0))
        set_(self, "ft_drift", check_number("robot.ft_drift", self.ft_drift, 0.0))
        set_(self, "friction_scale", check_number("robot.friction_scale", self.friction_scale, 0.0))
        set_(self, "model_error", check_number("robot.model_error", self.model_error, 0.0, 0.5))
        set_(self, "com_error", check_number("robot.com_error", self.com_error, 0.0, 0.1))
        set_(self, "ft_tare_seconds", check_number("robot.ft_tare_seconds", self.ft_tare_seconds, 0.0))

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
# "fri" with the F/T tare of a real workflow: the reading zeroed over its first 6 cycles (48 ms), in free
# space at every task's start (docs/fri.md, "F/T tare": the earliest first contact is at 56 ms).
ROBOT_PRESETS["fri_tare"] = dataclasses.replace(ROBOT_PRESETS["fri"], ft_tare_seconds=0.048)


def tip_penetration(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[int, float] | None:
    """The deepest of MuJoCo's contacts of ``geom`` at ``data``'s state (contacts current, as after
    ``mj_forward``): ``(the other geom's id, the depth [m])``; ``None``: ``geom`` (-1: none)
    touches nothing."""
    if geom < 0 or data.ncon == 0:
        return None
    g1, g2, dist = data.contact.geom1, data.contact.geom2, data.contact.dist
    mine = np.flatnonzero((g1 == geom) | (g2 == geom))
    if mine.size == 0:
        return None
    i = mine[np.argmin(dist[mine])]
    return int(g2[i] if g1[i] == geom else g1[i]), float(-dist[i])


# Joint friction of the LWR 4+ as seen at the link under the KRC's torque control, per joint
# A1..A7 (docs/fri.md, section 4: no identified figures are public; these are mid-range values of
# the stated ranges after the torque loop's compensation, and RobotConfig.friction_scale sweeps
# them): Coulomb [Nm], breakaway (static) [Nm], viscous [Nm s/rad]; Stribeck velocity [rad/s].
LWR_FRICTION = {
    "coulomb": (0.3, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1),
    "breakaway": (0.375, 0.375, 0.375, 0.375, 0.125, 0.125, 0.125),
    "viscous": (0.15, 0.15, 0.15, 0.15, 0.05, 0.05, 0.05),
    "stribeck_velocity": 0.05,
}


def _check_lwr_joints(cols: ArmIndices) -> None:
    sizes = [len(dofs) for dofs in cols.arm_dofs]
    if sizes != [7, 7]:
        raise ConfigError(
            f"the joint friction figures are the KUKA LWR 4+'s (7 joints per arm); these arms have "
            f"{sizes[0]} + {sizes[1]}: use friction_scale=0 (and no friction_scale condition)"
        )


def add_joint_friction(model: mujoco.MjModel, cols: ArmIndices, scale: float) -> None:
    """Put the LWR's joint friction (times ``scale``) into ``model``: the breakaway torque as
    MuJoCo's ``frictionloss`` (a constraint: it holds a static load below it exactly and lets go
    above it) and the viscous part as joint ``damping`` (integrated implicitly). The Stribeck
    drop from breakaway to Coulomb friction in motion is :class:`RobotSide`'s explicit term."""
    for arm in cols.arm_dofs:
        model.dof_frictionloss[arm] = scale * np.array(LWR_FRICTION["breakaway"])
        model.dof_damping[arm] += scale * np.array(LWR_FRICTION["viscous"])


def set_joint_friction(model: mujoco.MjModel, cols: ArmIndices, scale: float, damping0: np.ndarray) -> None:
    """:func:`add_joint_friction` from the joints' own damping ``damping0`` (nv,) [Nm s/rad], for
    a friction scale drawn anew each episode (:mod:`dualarm_gym.conditions`)."""
    _check_lwr_joints(cols)
    for arm in cols.arm_dofs:
        model.dof_frictionloss[arm] = scale * np.array(LWR_FRICTION["breakaway"])
        model.dof_damping[arm] = damping0[arm] + scale * np.array(LWR_FRICTION["viscous"])


def episode_config(base: RobotConfig, conditions: Mapping[str, Any]) -> RobotConfig:
    """``base`` with the robot fields that the episode's drawn ``conditions`` set."""
    fields = {name: conditions[name] for name in ROBOT_FIELDS if name in conditions}
    return dataclasses.replace(base, **fields) if fields else base


def start_ft_bias(conditions: Mapping[str, Any]) -> np.ndarray:
    """The F/T bias at the episode's start (6,) [N, Nm] in S2 coordinates: the drawn
    ``ft_bias`` condition, else zero."""
    return np.array(conditions["ft_bias"], dtype=float) if "ft_bias" in conditions else np.zeros(6)


class RobotSide:
    """The robot side of eqs. (11)-(13) at every physics step, ideal or as the KUKA LWR under FRI.

    Per control cycle the user side hands it a torque (:meth:`command`); per physics step it sets
    the motors (:meth:`apply`): the held user torque plus its dynamics compensation
    ``f_dynamics`` (its own model's bias forces), minus its Cartesian damping ``D(d_c)``, plus the
    Stribeck part of the joint friction; after each physics step its F/T sensor filters its raw
    reading (:meth:`sense`). With an ideal :class:`RobotConfig` this is
    exactly ``ctrl = τ_user + qfrc_bias``. This is the numpy reference of
    ``robot_side``, ``robot_command`` and ``sense`` in ``dualarm_step.c``.

    Two terms depend on the configuration only slowly and are evaluated once per control cycle,
    at the state the user side measured: the joint-space damping matrix ``Jᵀ D J`` of each arm
    (applied to the joint velocity of every physics step) and the error of the robot's model,
    ``f_dynamics,model - f_dynamics,true`` (added to the true bias forces of every physics step).
    Over one 8 ms cycle the configuration moves by about a milliradian, so both change by about
    a thousandth of themselves within it.

    The F/T sensor's random parts (force and torque noise, the bias's random walk) and the
    command jitter are drawn in blocks of :data:`NOISE_BLOCK` readings from the env's generator
    (:meth:`refill_noise`); :meth:`measure_wrench` turns a reading into the user side's wrench.

    Args:
        model: the env's model (joint friction already added, :func:`add_joint_friction`).
        cols: its :class:`~dualarm_gym.model.ArmIndices`.
        config: the :class:`RobotConfig`.
        dynamics_model: keep the robot's own dynamics model even where ``config`` has no model
            error (an episode's config, :meth:`reset`, may have one).
        force_noise: standard deviation of the F/T sensor's force noise [N] (moments: 0.05 m
            times it).
        reading_dt: time between two F/T readings, the control period [s] (the bias's random
            walk steps once per reading); ``None``: one physics step.
        start_bias: the episodes draw an F/T bias at the start (a condition), added to every
            reading.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cols: ArmIndices,
        config: RobotConfig,
        dynamics_model: bool = False,
        *,
        force_noise: float = 0.0,
        reading_dt: float | None = None,
        start_bias: bool = False,
    ) -> None:
        self.model, self.cols, self.config = model, cols, config
        self.base_config = config
        self.model_dyn: mujoco.MjModel | None = None
        self.data_dyn: mujoco.MjData | None = None
        if config.model_error > 0 or config.com_error > 0 or dynamics_model:
            self.model_dyn = copy.deepcopy(model)
            self.data_dyn = mujoco.MjData(self.model_dyn)
        # the bodies the robot's own model knows: each arm's links and its tool (the payload), with
        # their nominal masses and centres of mass (a drawn tool mass is not the robot's payload)
        links = [model.jnt_bodyid[model.dof_jntid[d]] for arm in cols.arm_dofs for d in arm]
        self.model_bodies = np.array(links + [cols.ref.tool_body, cols.tool.tool_body])
        self.nominal_mass = model.body_mass[self.model_bodies].copy()
        self.nominal_ipos = model.body_ipos[self.model_bodies].copy()
        k_lin, k_rot = config.cartesian_stiffness
        self.stiffness = np.array([k_lin] * 3 + [k_rot] * 3)
        self.force_noise = force_noise
        self.reading_dt = model.opt.timestep if reading_dt is None else reading_dt
        # per sensor reading: force/torque noise (6), bias-drift steps (6), command jitter (1)
        self.noise_block = np.zeros((NOISE_BLOCK, layout.NOISE_COLUMNS))
        self.random_readings = force_noise > 0 or config.ft_drift > 0 or config.jitter_ms > 0
        self.start_bias = start_bias  # added to every reading
        # the tare averages the readings of the control cycles that start within its window
        self.tare_readings = math.ceil(config.ft_tare_seconds / self.reading_dt - 1e-9)
        self.reset(None)

    def reset(
        self,
        rng: np.random.Generator | None,
        data: mujoco.MjData | None = None,
        conditions: Mapping[str, Any] | None = None,
        context: Any = None,
    ) -> dict[str, np.ndarray]:
        """Start an episode: this episode's robot, drawn and applied, at ``data``'s start state.

        Forgets the commands and the sensor's state; takes the episode's
        :class:`RobotConfig` and start F/T bias from the drawn ``conditions``; draws the dynamics
        model's errors from ``rng`` (only where they are on); with ``data``, evaluates the
        per-cycle terms there, holds the arm (:meth:`apply`), forwards the model and settles the
        sensor on it; with ``rng``, draws the sensor's first block of random parts; and tells the
        compiled step's ``context`` (a :class:`~dualarm_gym.native.NativeStep`) all of it.

        Args:
            rng: the env's generator; ``None``: nothing drawn.
            data: the env's data at the episode's start state (kinematics current).
            conditions: the episode's drawn conditions
                (:meth:`~dualarm_gym.conditions.Randomizer.draw`); ``None``: none.
            context: the env's compiled step, or ``None`` (the numpy reference).

        Returns:
            What was drawn of the dynamics model (for the reset ``info``).
        """
        self.config = episode_config(self.base_config, conditions or {})
        if self.model_dyn is None and (self.config.model_error > 0 or self.config.com_error > 0):
            raise DualArmError(
                "this RobotSide was made without a dynamics model of its own (dynamics_model=True)"
            )
        n = self.cols.n
        self.active = np.zeros(n)  # the torque applied at this physics step
        self.next = np.zeros(n)  # the one that takes over at substep `switch_at`
        self.queue = [np.zeros(n) for _ in range(self.config.delay_cycles)]
        self.switch_at = 0
        self.ft_state: np.ndarray | None = None
        self.ft_bias = start_ft_bias(conditions or {})
        self.damping = [np.zeros((len(d), len(d))) for d in self.cols.arm_dofs]
        self.bias_error = np.zeros(n)
        self.noise_i = NOISE_BLOCK  # used up: the first reading draws a fresh block
        self.jitter = 0
        self.tare_sum = np.zeros(6)  # the tare's sum of readings, and how many
        self.tare_count = 0
        drawn: dict[str, np.ndarray] = {}
        if self.model_dyn is not None and rng is not None:
            nb = len(self.model_bodies)
            mass = rng.uniform(-self.config.model_error, self.config.model_error, nb)
            com = rng.uniform(-self.config.com_error, self.config.com_error, (nb, 3))
            self.model_dyn.body_mass[self.model_bodies] = self.nominal_mass * (1 + mass)
            self.model_dyn.body_ipos[self.model_bodies] = self.nominal_ipos + com
            drawn = {"robot_mass_error": mass, "robot_com_error": com}
        if data is not None:
            self._update_cycle_terms(data)
            # The robot side holds the arm from the first instant: settle the sensors on it.
            self.apply(data, 0)
            mujoco.mj_forward(self.model, data)
            self.start_sensor(data)
            if self.tare_readings > 0:
                self._check_tare_start(data)
        if context is not None:
            context.set_fields(self.context_fields())
        if rng is not None:
            self.refill_noise(rng, context)
        return drawn

    def _check_tare_start(self, data: mujoco.MjData) -> None:
        """A tare must start in free space: the tool's tip in contact at the start would put the
        contact force into the tare, and every reading would be off by it."""
        touching = tip_penetration(self.model, data, self.cols.tool.tip_geom)
        if touching is None:
            return
        geom, depth = touching
        name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom)
        raise ConfigError(
            f"the F/T tare (robot.ft_tare_seconds={self.config.ft_tare_seconds!r} s) would start with the "
            f"{self.cols.tool.side} arm's tip in contact with geom {name!r} ({1e3 * depth:.2f} mm deep): "
            "it would take the contact force for the sensor's offset and subtract it from every "
            "reading. Start the tool off the surface (its start pose; a smaller surface offset) "
            "or set robot.ft_tare_seconds=0"
        )

    def context_fields(self) -> dict[str, Any]:
        """What the compiled step's context holds of the robot side (``robot_side``,
        ``robot_command`` and ``sense`` of ``dualarm_step.c``): name -> value(s)."""
        cols, rc = self.cols, self.config
        drop = rc.friction_scale * (np.array(LWR_FRICTION["breakaway"]) - np.array(LWR_FRICTION["coulomb"]))
        # per arm, padded to the compiled step's layout.MAX_ARM_JOINTS
        arm_dofs = np.zeros((2, layout.MAX_ARM_JOINTS), int)
        arm_cols = np.zeros((2, layout.MAX_ARM_JOINTS), int)
        for arm, (dofs, places) in enumerate(zip(cols.arm_dofs, cols.arm_cols, strict=True)):
            arm_dofs[arm, : len(dofs)] = dofs
            arm_cols[arm, : len(places)] = places
        return {
            "arm_site": (cols.ref.ee_site, cols.tool.ee_site),
            "arm_n": [len(dofs) for dofs in cols.arm_dofs],
            "arm_dofs": arm_dofs,
            "arm_cols": arm_cols,
            "cart_k": self.stiffness,
            "fric_vs": LWR_FRICTION["stribeck_velocity"],
            "delay": rc.delay_cycles,
            "cart_xi": rc.cartesian_damping,
            "ft_alpha": self.ft_alpha if rc.ft_cutoff_hz > 0 else 0.0,
            "fric_on": int(rc.friction_scale > 0),
            "fric_drop": drop,
            "ft_bias0": self.ft_bias,
            # the start bias is added to every reading, noise or not
            "bias_on": int(self.start_bias and not self.random_readings),
            "tare_n": self.tare_readings,
        }

    def refill_noise(self, rng: np.random.Generator, context: Any = None) -> None:
        """Draw the next block of the sensor readings' random parts from ``rng`` (one call per
        :data:`NOISE_BLOCK` readings instead of one per reading): force and torque noise, the F/T
        bias's random-walk steps, the command jitter [physics steps]; the compiled step's
        ``context`` reads it from its start."""
        block, rc = self.noise_block, self.base_config
        if self.force_noise > 0:
            block[:, 0:6] = rng.normal(0.0, self.force_noise, (NOISE_BLOCK, 6))
            block[:, 3:6] *= 0.05
        if rc.ft_drift > 0:
            block[:, 6:12] = rng.normal(0.0, rc.ft_drift * math.sqrt(self.reading_dt), (NOISE_BLOCK, 6))
            block[:, 9:12] *= 0.05
        if rc.jitter_ms > 0:
            block[:, 12] = rng.integers(0, rc.jitter_ms + 1, NOISE_BLOCK)
        self.noise_i = 0
        if context is not None:
            context.noise_index = 0

    def measure_wrench(
        self, data: mujoco.MjData, rng: np.random.Generator, frames: mujoco.MjData | None = None
    ) -> np.ndarray:
        """The F/T reading the user side gets (:func:`~dualarm_gym.controller.tool_wrench`): the
        (filtered) sensor, gravity-compensated, plus its bias (from the start value, a random
        walk, one step per reading) and its noise, less the tare (the average of the readings
        in the tare window so far); sets the next command's :attr:`jitter`.

        Args:
            frames: the controller's own kinematic model's data at ``data``'s joint positions (a
                base calibration error), or ``None``: ``data``'s frames.
        """
        reading = self.ft_reading(data)
        if frames is None:
            wrench = tool_wrench(self.model, data, self.cols, reading)
        else:  # the sensor's reading, turned into a wrench through the controller's own frames
            reading = self.raw_reading(data) if reading is None else reading
            wrench = tool_wrench(self.model, data, self.cols, reading, frames)
        if self.random_readings:
            if self.noise_i >= NOISE_BLOCK:
                self.refill_noise(rng)
            row = self.noise_block[self.noise_i]
            self.noise_i += 1
            self.ft_bias = self.ft_bias + row[6:12]
            wrench = wrench + row[0:6] + self.ft_bias
            self.jitter = int(row[12])
        elif self.start_bias:
            wrench = wrench + self.ft_bias
        if self.tare_readings > 0:
            # A real tare is taken at rest before the task: within the window the user side gets
            # the reading less the running average (about zero, so it holds its start), after it
            # the reading less the window's average.
            if self.tare_count < self.tare_readings:
                self.tare_sum = self.tare_sum + wrench
                self.tare_count += 1
            wrench = wrench - self.tare_sum / self.tare_count
        return wrench

    def command(self, data: mujoco.MjData, tau_user: np.ndarray, jitter_steps: int = 0) -> None:
        """The next user torque, at a control tick (``data`` at the measured state): applied at once
        (no delay), or queued for ``delay_cycles`` cycles and then applied from substep
        ``jitter_steps`` of its cycle."""
        self._update_cycle_terms(data)
        if not self.queue:
            self.active = tau_user.copy()
            return
        self.queue.append(tau_user.copy())
        self.next = self.queue.pop(0)
        self.switch_at = jitter_steps

    def apply(self, data: mujoco.MjData, substep: int) -> None:
        """Set the actuators for physics step ``substep`` of the cycle (between ``mj_step1``, which
        computed ``qfrc_bias`` for this state, and ``mj_step2``)."""
        cols, cfg = self.cols, self.config
        if self.queue and substep == self.switch_at:
            self.active = self.next
        tau = self.active + data.qfrc_bias[cols.dofs]
        if self.model_dyn is not None:
            tau = tau + self.bias_error
        if cfg.cartesian_damping > 0:
            for arm, (dofs, places) in enumerate(zip(cols.arm_dofs, cols.arm_cols, strict=True)):
                tau[places] = tau[places] - self.damping[arm] @ data.qvel[dofs]
        if cfg.friction_scale > 0:
            tau = tau + self._stribeck(data)
        data.ctrl[cols.actuators] = tau

    def _update_cycle_terms(self, data: mujoco.MjData) -> None:
        if self.config.cartesian_damping > 0:
            self._cartesian_damping_matrices(data)
        if self.model_dyn is not None:
            self.bias_error = self._model_bias(data) - data.qfrc_bias[self.cols.dofs]

    def _model_bias(self, data: mujoco.MjData) -> np.ndarray:
        """``f_dynamics`` of the robot's own model: its gravity, Coriolis and centrifugal forces."""
        m2, d2 = self.model_dyn, self.data_dyn
        assert m2 is not None and d2 is not None
        d2.qpos[:] = data.qpos
        d2.qvel[:] = data.qvel
        mujoco.mj_kinematics(m2, d2)
        mujoco.mj_comPos(m2, d2)
        mujoco.mj_comVel(m2, d2)
        bias = np.zeros(m2.nv)
        mujoco.mj_rne(m2, d2, 0, bias)
        return bias[self.cols.dofs]

    def _cartesian_damping_matrices(self, data: mujoco.MjData) -> None:
        """Each arm's ``Jᵀ D J`` at its tool-centre point, ``D = diag(2 ξ sqrt(k Λ_ii))`` with
        ``Λ = (J M_arm⁻¹ Jᵀ)⁻¹``, ``J`` in the tool-centre-point frame."""
        model, cols = self.model, self.cols
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass)
        for arm, dofs in enumerate(cols.arm_dofs):
            site = (cols.ref, cols.tool)[arm].ee_site
            jac = world_site_jacobian(model, data, site)[:, dofs]
            r = data.site_xmat[site].reshape(3, 3)
            jac = np.vstack([r.T @ jac[:3], r.T @ jac[3:]])
            lam = np.linalg.inv(jac @ np.linalg.solve(mass[np.ix_(dofs, dofs)], jac.T))
            damping = 2.0 * self.config.cartesian_damping * np.sqrt(self.stiffness * np.diag(lam))
            self.damping[arm] = jac.T @ (damping[:, None] * jac)

    def _stribeck(self, data: mujoco.MjData) -> np.ndarray:
        """The drop of the joint friction from breakaway to Coulomb in motion:
        ``(F_s - F_c) (1 - exp(-(v / v_s)²)) sign(v)`` (the breakaway part is MuJoCo's
        ``frictionloss``, so the net friction is ``F_c + (F_s - F_c) exp(-(v/v_s)²)``)."""
        tau = np.zeros(self.cols.n)
        drop = self.config.friction_scale * (
            np.array(LWR_FRICTION["breakaway"]) - np.array(LWR_FRICTION["coulomb"])
        )
        for dofs, places in zip(self.cols.arm_dofs, self.cols.arm_cols, strict=True):
            v = data.qvel[dofs]
            tau[places] = drop * (1.0 - np.exp(-((v / LWR_FRICTION["stribeck_velocity"]) ** 2))) * np.sign(v)
        return tau

    def sense(self, data: mujoco.MjData) -> None:
        """After a physics step: the F/T sensor's first-order low-pass filter takes in MuJoCo's
        raw reading (``sensordata`` is current right after ``mj_step2``)."""
        if self.config.ft_cutoff_hz <= 0:
            return
        raw = self.raw_reading(data)
        if self.ft_state is None:
            self.ft_state = raw
        else:
            self.ft_state = self.ft_state + self.ft_alpha * (raw - self.ft_state)

    @property
    def ft_alpha(self) -> float:
        """The filter's coefficient per physics step, ``1 - exp(-2π f_c Δt)``."""
        return 1.0 - math.exp(-2.0 * math.pi * self.config.ft_cutoff_hz * self.model.opt.timestep)

    def start_sensor(self, data: mujoco.MjData) -> None:
        """At reset: the filter starts settled on the current reading."""
        self.ft_state = self.raw_reading(data) if self.config.ft_cutoff_hz > 0 else None

    def raw_reading(self, data: mujoco.MjData) -> np.ndarray:
        """MuJoCo's own F/T reading at this instant (force, torque; sensor frame)."""
        tool = self.cols.tool
        return np.concatenate(
            [
                data.sensordata[tool.force_adr : tool.force_adr + 3],
                data.sensordata[tool.torque_adr : tool.torque_adr + 3],
            ]
        )

    def ft_reading(self, data: mujoco.MjData) -> np.ndarray | None:
        """The sensor's own (filtered) force and torque for :func:`tool_wrench`, or ``None`` for
        MuJoCo's unfiltered ``sensordata``."""
        return self.ft_state
