"""The user side of Jamisola et al.'s dual-arm controller (eq. 14): gains, targets, the tool
wrench, what an action changes, and :class:`RelativeController`.

Two rates, stated once:

* the **robot side** (eqs. 11-13, :mod:`dualarm_gym.robot`) acts every physics step, holding the
  user torque between user updates (zero-order hold);
* the **user side** (eq. 14 with a hybrid force/motion law ``F_R``, this module) runs at the
  control rate (125 Hz as in the paper; 250, 500, 1000 Hz too), :func:`substeps_per_control`
  physics steps apart. Its relative Jacobian is :func:`dualarm_gym.kinematics.relative_state`'s.

Eq. (14) uses a **dynamically consistent** null-space projector ``N = I - J_Rᵀ Λ_R J_R M⁻¹``:
a null-space torque ``N τ₀`` then produces no relative acceleration (``J_R M⁻¹ N τ₀ = 0``), which is
what "the null space does not disturb the relative task" means for a torque-controlled robot. The
static projector of eq. (14) as printed, ``I - J_Rᵀ J_R⁺ᵀ``, gives zero relative *force* but not
zero relative acceleration (``tests/test_control.py`` measures both).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from dualarm_gym.errors import ConfigError, DualArmError, choice_error
from dualarm_gym.force_adaptation import (
    AdaptiveForceGains,
    AdaptiveForceLaw,
    AdaptiveImpedanceGains,
    AdaptiveImpedanceLaw,
)
from dualarm_gym.kinematics import RelativeState, relative_state
from dualarm_gym.layout import EFFECT, FORCE_LAWS
from dualarm_gym.model import ArmIndices


class JacobianMode(enum.Enum):
    """Which relative Jacobian the controller uses."""

    JR = "JR"  # with the wrench transformation matrix Ψ (eq. 1)
    JR_PRIME = "JR_prime"  # without it (Ψ = I), the earlier literature's J'_R

    @property
    def wrench_transform(self) -> bool:
        """Whether the Jacobian includes ``Ψ`` (the ``wrench_transform`` of :mod:`dualarm_gym.kinematics`)."""
        return self is JacobianMode.JR

    @classmethod
    def parse(cls, value: str | JacobianMode) -> JacobianMode:
        if isinstance(value, JacobianMode):
            return value
        for mode in cls:
            if mode.value == value:
                return mode
        raise choice_error("jacobian", value, [m.value for m in cls])


# the Jacobian switch's values, in the order of every table (J_R, then J'_R)
JACOBIANS: tuple[str, ...] = tuple(mode.value for mode in JacobianMode)
CONTROL_RATES_HZ = (125, 250, 500, 1000)
NULL_SPACES = ("dynamic", "static")  # the null-space projector of eq. (14)


def substeps_per_control(model: mujoco.MjModel, control_hz: float) -> int:
    """Physics steps per control period; a period that is not a whole number of them is an error."""
    if not isinstance(control_hz, (int, float)) or isinstance(control_hz, bool) or not control_hz > 0:
        raise DualArmError(f"control_hz must be a positive number, got {control_hz!r}")
    physics_hz = 1.0 / model.opt.timestep
    ratio = physics_hz / control_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        divisors = [int(physics_hz / k) for k in range(1, 41) if physics_hz % k == 0]
        raise DualArmError(
            f"control_hz={control_hz!r} is not a whole fraction of the physics rate "
            f"{physics_hz:g} Hz (timestep {model.opt.timestep} s); allowed rates include {divisors[:12]}"
        )
    return n


@dataclasses.dataclass(frozen=True)
class Gains:
    """Gains of the hybrid force/motion law ``F_R`` and of the null-space law ``F_N``.

    Axes are the relative frame's ``[x, y, z, rx, ry, rz]`` (S2 coordinates); the force axis's
    entries of ``kp``/``kd`` are unused.

    Attributes:
        kp: motion stiffness. Without inertia shaping [N/m ×3, Nm/rad ×3]; with it, [1/s²].
        kd: motion damping. Without inertia shaping [N s/m, Nm s/rad]; with it, [1/s].
        kf: proportional force gain [-] on ``F_des - F_meas``.
        kf_i: integral force gain [1/s].
        force_feedforward: add ``F_des`` to the force command (the paper's law has none).
        kd_force: damping along the force axis, [N s/m], or [1/s] with inertia shaping.
        inertia_shaping: command ``Λ_R a`` (operational-space inertia) instead of a plain wrench.
        integral_limit: bound on the integral term [N].
        null_kp: null-space stiffness on the reference end-effector's absolute pose [N/m, Nm/rad].
        null_kd: null-space damping [N s/m, Nm s/rad].
        base_kp, base_kd: mobile bases only: null-space PD holding each base at its start pose
            (x, y [N/m, N s/m], yaw [Nm/rad, Nm s/rad]).
        null_ki: null-space integral rate [1/s]: ``F_N = kp (e + ki ∫e) - kd v``. It removes the
            steady tilt of the reference frame that the tool's reaction moment ``²p₃ × f`` (the
            very term that ``Ψ`` adds) would otherwise cause against the proportional hold.
        force_law: the law along the force axis (:data:`dualarm_gym.layout.FORCE_LAWS`,
            docs/adaptive.md): ``"pi"`` (``kf``, ``kf_i``, feedforward and ``kd_force`` above),
            ``"adaptive"`` (Jung, Hsia & Bonitz's adaptive impedance, settings ``adaptive``; the
            action's ``kf``, ``kd_force`` and ``kf_i`` factors scale its ``κ``, ``β`` and ``γ``)
            or ``"indirect"`` (Seraji & Colbaugh's indirect adaptive law, settings ``indirect``;
            the ``kf`` and ``kd_force`` factors scale its ``kp`` and ``kd``). Both adaptive laws
            need ``inertia_shaping``.
        adaptive: the :class:`~dualarm_gym.force_adaptation.AdaptiveImpedanceGains`.
        indirect: the :class:`~dualarm_gym.force_adaptation.AdaptiveForceGains`.
    """

    kp: tuple[float, ...]
    kd: tuple[float, ...]
    kf: float
    kf_i: float = 0.0
    force_feedforward: bool = False
    kd_force: float = 0.0
    inertia_shaping: bool = False
    integral_limit: float = 30.0
    null_kp: tuple[float, ...] = (1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0)
    null_kd: tuple[float, ...] = (60.0, 60.0, 60.0, 5.0, 5.0, 5.0)
    null_ki: tuple[float, ...] = (0.0,) * 6
    base_kp: tuple[float, ...] = (400.0, 400.0, 100.0)
    base_kd: tuple[float, ...] = (400.0, 400.0, 60.0)
    force_law: str = "pi"
    adaptive: AdaptiveImpedanceGains = AdaptiveImpedanceGains()
    indirect: AdaptiveForceGains = AdaptiveForceGains()

    def __post_init__(self):
        # each field is checked, then stored in its declared type (a list becomes a tuple, so a
        # Gains stays hashable)
        set_ = object.__setattr__
        for name in ("kp", "kd", "null_kp", "null_kd", "null_ki", "base_kp", "base_kd"):
            given = getattr(self, name)
            size = 3 if name.startswith("base") else 6
            try:
                value = np.asarray(given, dtype=float)
            except (TypeError, ValueError):
                value = np.full(0, np.nan)
            if (
                isinstance(given, (str, bytes))
                or value.shape != (size,)
                or not np.all(np.isfinite(value))
                or np.any(value < 0)
            ):
                raise ConfigError(f"Gains.{name} must be {size} finite non-negative numbers, got {given!r}")
            set_(self, name, tuple(value.tolist()))
        for name in ("kf", "kf_i", "kd_force", "integral_limit"):
            given = getattr(self, name)
            if (
                isinstance(given, (bool, np.bool_))
                or not isinstance(given, numbers.Real)
                or not math.isfinite(given)
                or given < 0
            ):
                raise ConfigError(f"Gains.{name} must be a finite non-negative number, got {given!r}")
            set_(self, name, float(given))
        for name in ("force_feedforward", "inertia_shaping"):
            given = getattr(self, name)
            if not isinstance(given, (bool, np.bool_)):
                raise ConfigError(f"Gains.{name} must be True or False, got {given!r}")
            set_(self, name, bool(given))
        if self.force_law not in FORCE_LAWS:
            raise choice_error("Gains.force_law", self.force_law, FORCE_LAWS)
        for name, kind in (("adaptive", AdaptiveImpedanceGains), ("indirect", AdaptiveForceGains)):
            given = getattr(self, name)
            if isinstance(given, Mapping):
                set_(self, name, _law_gains(kind, name, given))
            elif not isinstance(given, kind):
                raise ConfigError(
                    f"Gains.{name} must be an {kind.__name__} or a mapping of its fields, got {given!r}"
                )
        if self.force_law != "pi" and not self.inertia_shaping:
            raise ConfigError(f"Gains.force_law={self.force_law!r} needs inertia_shaping=True")

    # numpy forms of the tuples
    kp_array = property(lambda self: np.asarray(self.kp, dtype=float))
    kd_array = property(lambda self: np.asarray(self.kd, dtype=float))
    null_kp_array = property(lambda self: np.asarray(self.null_kp, dtype=float))
    null_kd_array = property(lambda self: np.asarray(self.null_kd, dtype=float))
    null_ki_array = property(lambda self: np.asarray(self.null_ki, dtype=float))
    base_kp_array = property(lambda self: np.asarray(self.base_kp, dtype=float))
    base_kd_array = property(lambda self: np.asarray(self.base_kd, dtype=float))
    null_ki_any = property(lambda self: any(self.null_ki), doc="Whether the null space integrates.")


def _law_gains(kind, name: str, value: Mapping[str, Any]):
    names = [f.name for f in dataclasses.fields(kind)]
    unknown = [key for key in value if key not in names]
    if unknown:
        raise ConfigError(f"unknown Gains.{name} fields {unknown}; valid names: {names}")
    return kind(**value)


GAIN_PRESETS: dict[str, Gains] = {
    # The paper's values ("not optimally tuned"): position 200, orientation 100, force 0.2, a purely
    # proportional force law, and the damping the robot side supplies.
    "paper": Gains(kp=(200.0, 200.0, 200.0, 100.0, 100.0, 100.0), kd=(0.0,) * 6, kf=0.2),
    # Ours: operational-space inertia shaping (Λ_R a), critically damped motion axes, and a force
    # law with feedforward, PI feedback and damping along the normal, which rejects the push that
    # the null-space pose holding adds through the tool (docs/design.md#hybrid-law-and-gain-presets).
    "tuned": Gains(
        kp=(400.0, 400.0, 400.0, 400.0, 400.0, 400.0),
        kd=(40.0, 40.0, 40.0, 40.0, 40.0, 40.0),
        kf=0.5,
        kf_i=8.0,
        force_feedforward=True,
        kd_force=30.0,
        inertia_shaping=True,
    ),
}
# The tuned preset with the force axis under the adaptive impedance (Jung, Hsia & Bonitz 2004).
GAIN_PRESETS["adaptive"] = dataclasses.replace(GAIN_PRESETS["tuned"], force_law="adaptive")
# ... and under the indirect adaptive law (Seraji & Colbaugh 1997), for the comparison.
GAIN_PRESETS["indirect"] = dataclasses.replace(GAIN_PRESETS["tuned"], force_law="indirect")


def make_gains(value: str | Gains | Mapping[str, Any]) -> Gains:
    """A gain preset by name (:data:`GAIN_PRESETS`: ``"paper"``, ``"tuned"``, ``"adaptive"`` or
    ``"indirect"``),
    a :class:`Gains` passed through, or a mapping of some of its fields, the others the ``"paper"`` preset's
    (``{"kf": 0.3}``).

    Raises:
        ConfigError: an unknown preset or field name, a field value that :class:`Gains` does not
            allow, or a value of another type.
    """
    if isinstance(value, Gains):
        return value
    if isinstance(value, str):  # np.str_ too
        if str(value) not in GAIN_PRESETS:
            raise choice_error("gains preset", value, GAIN_PRESETS)
        return GAIN_PRESETS[str(value)]
    if isinstance(value, Mapping):
        names = [f.name for f in dataclasses.fields(Gains)]
        unknown = [key for key in value if key not in names]
        if unknown:
            raise ConfigError(f"unknown gains {unknown}; valid names: {names}")
        return dataclasses.replace(GAIN_PRESETS["paper"], **value)
    raise ConfigError(
        f"gains must be one of {sorted(GAIN_PRESETS)}, a Gains or a mapping of its fields, got {value!r}"
    )


@dataclasses.dataclass
class Target:
    """What the controller tracks at one update (filled by a task).

    Attributes:
        p_rel: (3,) desired ``²p₃`` [m] (S2 coordinates).
        r_rel: (3, 3) desired ``²R₃``.
        v_rel: (3,) desired relative velocity [m/s] (feedforward, S2 coordinates).
        force: desired normal force along the force axis [N] (negative presses).
        p_null: (3,) desired world position of the reference end-effector [m].
        r_null: (3, 3) desired world orientation of the reference end-effector.
    """

    p_rel: np.ndarray
    r_rel: np.ndarray
    v_rel: np.ndarray
    force: float
    p_null: np.ndarray
    r_null: np.ndarray


def rotation_error(r_des: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Orientation error ``0.5 Σ rᵢ × dᵢ`` (≈ axis·angle taking ``r`` to ``r_des``), same frame.

    Equals ``0.5 vee(D Rᵀ - R Dᵀ)``, computed from one 3×3 product.
    """
    m = r_des @ r.T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def tool_wrench(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    cols: ArmIndices,
    reading: np.ndarray | None = None,
    frames: mujoco.MjData | None = None,
) -> np.ndarray:
    """The wrench the tool exerts on its surroundings, from its F/T sensor, gravity-compensated.

    The sensor (site ``*_ft``) reads the force and torque that the flange exerts on the tool, in the
    sensor frame. Removing the tool's own weight ``m g`` (acting at its centre of mass) leaves the
    wrench from contacts; it is returned as the force [N] and the moment [Nm] about the tool
    end-effector (S3's origin) that the tool exerts, in S2 (reference end-effector) coordinates.

    Args:
        reading: (6,) the sensor's own force and torque in its frame, if not MuJoCo's
            ``sensordata`` of this instant (a filtered sensor:
            :meth:`~dualarm_gym.robot.RobotSide.ft_reading`).
        frames: where the controller believes the frames are, if not at ``data``'s poses: its
            own kinematic model's data at the same joint positions (a base calibration error,
            :mod:`dualarm_gym.conditions`); the reading is still ``data``'s.

    Returns:
        (6,) ``[f; m]``.
    """
    tool = cols.tool
    if reading is None:
        reading = np.concatenate(
            [
                data.sensordata[tool.force_adr : tool.force_adr + 3],
                data.sensordata[tool.torque_adr : tool.torque_adr + 3],
            ]
        )
    at = data if frames is None else frames
    r_sensor = at.site_xmat[tool.ft_site].reshape(3, 3)
    p_sensor = at.site_xpos[tool.ft_site]
    force = r_sensor @ reading[:3] + cols.weight
    moment = r_sensor @ reading[3:]
    moment = moment + np.cross(at.xipos[tool.tool_body] - p_sensor, cols.weight)
    moment = moment + np.cross(p_sensor - at.site_xpos[tool.ee_site], force)
    r_2 = at.site_xmat[cols.ref.ee_site].reshape(3, 3)
    return np.concatenate([r_2.T @ force, r_2.T @ moment])


@dataclasses.dataclass(frozen=True)
class Residual:
    """What one action changes in one update of the law: gain factors and target shifts.

    Made from the effect vector ``M a`` of :data:`dualarm_gym.layout.EFFECTS` (the env's action
    map times the clipped action); the zero vector is the analytic law.

    Attributes:
        kp: (6,) factors on the motion stiffness per relative axis (the damping follows with
            their square root, keeping the damping ratio).
        kd: (6,) further factors on the motion damping.
        kf, kf_i, kd_force: factors on the force law's gains.
        pose_offset: (6,) shift of the relative target, S2 [m ×3, rad ×3]; the rotation part is
            added to the orientation error.
        force_offset: shift of the force set-point [N].
    """

    kp: np.ndarray
    kd: np.ndarray
    kf: float
    kf_i: float
    kd_force: float
    pose_offset: np.ndarray
    force_offset: float

    @classmethod
    def from_effects(cls, effect: np.ndarray) -> Residual:
        e = {name: np.asarray(effect[sl], dtype=float) for name, sl in EFFECT.items()}
        return cls(
            kp=np.exp2(e["log2_kp"]),
            kd=np.exp2(e["log2_kd"]),
            kf=float(np.exp2(e["log2_kf"][0])),
            kf_i=float(np.exp2(e["log2_kf_i"][0])),
            kd_force=float(np.exp2(e["log2_kd_force"][0])),
            pose_offset=e["pose_offset"],
            force_offset=float(e["force_offset"][0]),
        )


NO_RESIDUAL = Residual(np.ones(6), np.ones(6), 1.0, 1.0, 1.0, np.zeros(6), 0.0)


class RelativeController:
    """Eq. (14), ``τ = J_Rᵀ F_R + N [J_A 0]ᵀ F_N``, as one object: the numpy reference.

    The compiled step (:mod:`dualarm_gym.native`) runs the same law in C; this class is its plainly
    written oracle (the tests hold the two together) and the step of ``backend="numpy"``.

    Args:
        model: the dual-arm model.
        cols: its :class:`~dualarm_gym.model.ArmIndices`.
        gains: the :class:`Gains`.
        mode: ``J_R`` or ``J'_R``.
        dt: the control period [s] (the integrators advance by it at each update).
        null_space: ``"dynamic"`` (``N = I - J_Rᵀ Λ_R J_R M⁻¹``: null-space torque causes no
            relative acceleration) or ``"static"`` (eq. 14 as printed, ``N = I - J_Rᵀ J_R⁺ᵀ``:
            it causes no relative force ``J_R⁺ᵀ τ``, but does accelerate the relative task).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cols: ArmIndices,
        gains: Gains,
        mode: JacobianMode,
        dt: float,
        null_space: str = "dynamic",
    ):
        if null_space not in NULL_SPACES:
            raise choice_error("null_space", null_space, NULL_SPACES)
        self.model, self.cols, self.gains, self.mode, self.dt = model, cols, gains, mode, dt
        self.null_space = null_space
        self.reset()

    def reset(self) -> None:
        """Zero the force and null-space integrators (at the start of an episode); the adaptive
        force law starts anew at its first update."""
        self.integral = 0.0
        self.null_integral = np.zeros(6)
        self.adaptive_impedance = AdaptiveImpedanceLaw(self.gains.adaptive, self.dt)
        self.indirect_law = AdaptiveForceLaw(self.gains.indirect, self.dt)
        self._x_prev = 0.0

    def indirect_position(self, rel: RelativeState, target: Target) -> float:
        """The indirect law's position [m]: the tool end-effector's world position along the
        force axis's start direction (the reference end-effector's target orientation), where the
        surface, fixed in the world, stays put while the reference arm gives way; its velocity is
        the backward difference over one control period, as a robot's controller forms it."""
        fa = self.cols.force_axis
        p, r = rel.p_rel, rel.r_2
        p_3 = [rel.p_2[i] + r[i, 0] * p[0] + r[i, 1] * p[1] + r[i, 2] * p[2] for i in range(3)]
        return float(sum(target.r_null[i, fa] * p_3[i] for i in range(3)))

    def torque(
        self,
        data: mujoco.MjData,
        target: Target,
        wrench: np.ndarray,
        residual: Residual = NO_RESIDUAL,
        rel: RelativeState | None = None,
    ) -> np.ndarray:
        """One user-controller update at the current state.

        Args:
            data: the model's data, kinematics and ``qM`` current (e.g. right after ``mj_step1``).
            target: the relative and null-space targets.
            wrench: (6,) measured tool wrench in the relative frame (:func:`tool_wrench`).
            residual: what the action changes in this update (:class:`Residual`); the default
                is none, the analytic law.
            rel: :func:`~dualarm_gym.kinematics.relative_state` at this very state, if the caller
                has it already.

        Returns:
            (n,) joint torques [Nm] (forces [N] on base slides), columns as
            :attr:`~dualarm_gym.model.ArmIndices.dofs`.
        """
        model, cols, g = self.model, self.cols, self.gains
        rel = rel if rel is not None else relative_state(model, data, cols, self.mode.wrench_transform)
        jac = rel.jac_full  # (6, nv), model order
        qvel = data.qvel
        twist = jac @ qvel
        # Λ_R⁻¹ = J M⁻¹ Jᵀ; Λ_R is only applied to vectors (solved, never inverted).
        minv_jt = np.zeros((6, model.nv))
        mujoco.mj_solveM(model, data, minv_jt, jac)  # rows: (M⁻¹ Jᵀ)ᵀ
        lam_inv = minv_jt @ jac.T

        res = residual
        kp = g.kp_array * res.kp
        kd = g.kd_array * np.sqrt(res.kp) * res.kd
        err = np.concatenate([target.p_rel - rel.p_rel, rotation_error(target.r_rel, rel.r_rel)])
        err = err + res.pose_offset  # the shifted target
        derr = np.concatenate([target.v_rel, np.zeros(3)]) - twist

        fa = cols.force_axis
        force = target.force + res.force_offset  # the shifted set-point
        f_err = force - wrench[fa]
        kf, kf_i, kd_force = g.kf * res.kf, g.kf_i * res.kf_i, g.kd_force * res.kd_force
        if g.force_law == "adaptive":
            axis = self.adaptive_impedance.update(
                twist[fa], wrench[fa], force, res.kf, res.kd_force, res.kf_i
            )
            f_cmd, axis_accel = axis.force, axis.accel
        elif g.force_law == "indirect":
            law = self.indirect_law
            x = self.indirect_position(rel, target)
            v = (x - self._x_prev) / self.dt if law.started else 0.0
            self._x_prev = x
            axis = law.update(x, v, wrench[fa], force, res.kf, res.kd_force)
            f_cmd, axis_accel = axis.force, axis.accel
        else:
            if kf_i > 0:
                self.integral = float(
                    np.clip(self.integral + kf_i * f_err * self.dt, -g.integral_limit, g.integral_limit)
                )
            f_cmd = kf * f_err + self.integral + (force if g.force_feedforward else 0.0)
            axis_accel = -kd_force * twist[fa]

        accel = kp * err + kd * derr
        if g.inertia_shaping:
            accel[fa] = axis_accel
            wrench_cmd = np.linalg.solve(lam_inv, accel)  # Λ_R a
            wrench_cmd[fa] += f_cmd
        else:
            wrench_cmd = accel
            wrench_cmd[fa] = f_cmd + axis_accel

        # Null space: hold the reference end-effector's world pose; [J_A 0]ᵀ F_N is the transpose
        # of the reference site's world Jacobian (zero outside the reference chain).
        pose_err = np.concatenate([target.p_null - rel.p_2, rotation_error(target.r_null, rel.r_2)])
        if g.null_ki_any:
            self.null_integral = self.null_integral + g.null_ki_array * pose_err * self.dt
            pose_err = pose_err + self.null_integral
        f_null = g.null_kp_array * pose_err - g.null_kd_array * (rel.jac_ref @ qvel)
        tau0 = rel.jac_ref.T @ f_null
        if cols.mobile:  # the bases' own null-space task: stay at their start pose (joint PD)
            bd = cols.base_dofs
            kp_b, kd_b = np.tile(g.base_kp_array, 2), np.tile(g.base_kd_array, 2)
            tau0[bd] += kp_b * (cols.base_home - data.qpos[cols.base_qpos]) - kd_b * qvel[bd]
        if self.null_space == "static":  # eq. (14) as printed: N τ₀ = τ₀ - Jᵀ (J Jᵀ)⁻¹ J τ₀
            tau = jac.T @ wrench_cmd + tau0 - jac.T @ np.linalg.solve(jac @ jac.T, jac @ tau0)
        else:  # dynamically consistent: N τ₀ = τ₀ - Jᵀ Λ_R J M⁻¹ τ₀
            tau = jac.T @ wrench_cmd + tau0 - jac.T @ np.linalg.solve(lam_inv, minv_jt @ tau0)
        return tau[cols.dofs]


def null_space_projector(
    model: mujoco.MjModel, data: mujoco.MjData, cols: ArmIndices, mode: JacobianMode, kind: str = "dynamic"
) -> np.ndarray:
    """The (n, n) torque projector of eq. (14), as a matrix (for analysis).

    Args:
        kind: ``"dynamic"`` (``I - J_Rᵀ Λ_R J_R M⁻¹``, what :class:`RelativeController` applies) or
            ``"static"`` (``I - J_Rᵀ J_R⁺ᵀ`` with the Moore-Penrose pseudo-inverse, eq. 14 as printed).
    """
    rel = relative_state(model, data, cols, mode.wrench_transform)
    jac = rel.jac
    if kind == "static":
        return np.eye(cols.n) - jac.T @ np.linalg.pinv(jac).T
    if kind != "dynamic":
        raise choice_error("projector kind", kind, ["dynamic", "static"])
    minv_jt = np.zeros((6, model.nv))
    mujoco.mj_solveM(model, data, minv_jt, rel.jac_full)
    minv_jt = minv_jt[:, cols.dofs]
    lam = np.linalg.inv(minv_jt @ jac.T)
    return np.eye(cols.n) - jac.T @ lam @ minv_jt
