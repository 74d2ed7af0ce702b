"""The dual-arm controller of Jamisola et al. (eqs. 11-14) and the robot side that runs it.

Two rates, stated once:

* the **robot side** (eqs. 11-13) acts every physics step: it adds its dynamics compensation
  (MuJoCo's bias forces ``qfrc_bias``: gravity, Coriolis and centrifugal) to the user torque, which
  it holds between user updates (zero-order hold). Its joint damping ``D(d_c)`` is the joints'
  MJCF ``damping``, which MuJoCo integrates implicitly every physics step (an explicit ``-D q̇``
  torque held for 8 ms would be unstable on the light wrist links);
* the **user side** (eq. 14 with a hybrid force/motion law ``F_R``) runs at the control rate
  (125 Hz as in the paper; 250, 500, 1000 Hz too).

Eq. (14) uses a **dynamically consistent** null-space projector ``N = I - J_Rᵀ Λ_R J_R M⁻¹``:
a null-space torque ``N τ₀`` then produces no relative acceleration (``J_R M⁻¹ N τ₀ = 0``), which is
what "the null space does not disturb the relative task" means for a torque-controlled robot. The
static projector of eq. (14) as printed, ``I - J_Rᵀ J_R⁺ᵀ``, gives zero relative *force* but not
zero relative acceleration (``tests/test_control.py`` measures both).
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import math
import numbers
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from dualarm_gym.errors import ConfigError, DualArmError, choice_error
from dualarm_gym.model import arm_index, other_arm


class JacobianMode(enum.Enum):
    """Which relative Jacobian the controller uses."""

    JR = "JR"  # with the wrench transformation matrix Ψ (eq. 1)
    JR_PRIME = "JR_prime"  # without it (Ψ = I), the earlier literature's J'_R

    @classmethod
    def parse(cls, value: str | JacobianMode) -> JacobianMode:
        if isinstance(value, JacobianMode):
            return value
        for mode in cls:
            if mode.value == value:
                return mode
        raise choice_error("jacobian", value, [m.value for m in cls])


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

    # numpy forms of the tuples
    kp_array = property(lambda self: np.asarray(self.kp, dtype=float))
    kd_array = property(lambda self: np.asarray(self.kd, dtype=float))
    null_kp_array = property(lambda self: np.asarray(self.null_kp, dtype=float))
    null_kd_array = property(lambda self: np.asarray(self.null_kd, dtype=float))
    null_ki_array = property(lambda self: np.asarray(self.null_ki, dtype=float))
    base_kp_array = property(lambda self: np.asarray(self.base_kp, dtype=float))
    base_kd_array = property(lambda self: np.asarray(self.base_kd, dtype=float))
    null_ki_any = property(lambda self: any(self.null_ki), doc="Whether the null space integrates.")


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


def make_gains(value: str | Gains | Mapping[str, Any]) -> Gains:
    """A gain preset by name (:data:`GAIN_PRESETS`: ``"paper"`` or ``"tuned"``), a :class:`Gains`
    passed through, or a mapping of some of its fields, the others the ``"paper"`` preset's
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


class Columns:
    """Which model dofs, actuators, sites and sensors the dual-arm controller uses: indices only.

    The controlled columns are the reference side's, then the tool side's. On a model with mobile
    bases (``load_model("mobile_table")``) each side's columns are its base (x, y, yaw) then its arm
    (j1..j7), as in :func:`dualarm_gym.kinematics.relative_jacobian_mobile`, and the controller uses
    ``J_RT`` (eq. 4).

    Attributes:
        reference: the reference arm (``"left"`` or ``"right"``); its end-effector is S2.
        ref, tool: the two arms' :class:`~dualarm_gym.model.ArmIndex`.
        force_axis: the relative axis that is force-controlled (1: ``y_R``).
        mobile: whether the arms ride on mobile bases.
        n: controlled columns (14, or 20 with mobile bases).
        dofs, actuators, qpos: (n,) model dof, actuator and qpos address of each column.
        ref_dofs: slice of the model dofs of the reference side (contiguous).
        tool_base_dofs: model dofs of the tool side's base (empty without mobile bases).
        base_dofs, base_qpos: both bases' dofs and qpos addresses (empty without mobile bases).
        base_home: (len(base_dofs),) the bases' null-space home pose.
        weight: (3,) the tool's weight ``m g`` [N], world frame.
    """

    def __init__(self, model: mujoco.MjModel, reference: str = "left", force_axis: int = 1):
        from dualarm_gym.kinematics import mobile_base_dofs

        self.reference = reference
        self.force_axis = force_axis
        self.ref = ref = arm_index(model, reference)
        self.tool = tool = arm_index(model, other_arm(reference))
        self.mobile = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{reference}_base_x") >= 0
        dofs, actuators, base_dofs = [], [], []
        for idx in (ref, tool):
            if self.mobile:
                base = mobile_base_dofs(model, idx.side)
                motors = [
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{idx.side}_base_{s}_motor")
                    for s in ("x", "y", "yaw")
                ]
                if min(motors) < 0:
                    raise DualArmError(f"mobile base of {idx.side} arm has no motors {idx.side}_base_*_motor")
                dofs += list(base)
                actuators += motors
                base_dofs.append(np.asarray(base))
            dofs += list(idx.dof_adr)
            actuators += list(idx.actuator_ids)
        self.dofs = np.array(dofs, dtype=int)
        self.actuators = np.array(actuators, dtype=int)
        self.n = len(self.dofs)
        self.qpos = model.jnt_qposadr[model.dof_jntid[self.dofs]]
        ref_dofs = self.dofs[: self.n // 2]
        if not np.array_equal(ref_dofs, np.arange(ref_dofs[0], ref_dofs[0] + len(ref_dofs))):
            raise DualArmError(f"the reference side's dofs must be contiguous, got {ref_dofs}")
        self.ref_dofs = slice(int(ref_dofs[0]), int(ref_dofs[-1]) + 1)
        self.tool_base_dofs = base_dofs[1] if self.mobile else np.zeros(0, int)
        self.base_dofs = np.concatenate(base_dofs) if self.mobile else np.zeros(0, int)
        self.base_qpos = model.jnt_qposadr[model.dof_jntid[self.base_dofs]]
        self.base_home = np.zeros(len(self.base_dofs))
        self.weight = float(model.body_subtreemass[tool.tool_body]) * model.opt.gravity
        # each arm's 7 joints: their model dofs and their places among the columns
        self.arm_dofs = np.array([ref.dof_adr, tool.dof_adr])
        self.arm_cols = np.array([[list(self.dofs).index(d) for d in arm] for arm in self.arm_dofs])


def rotation_error(r_des: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Orientation error ``0.5 Σ rᵢ × dᵢ`` (≈ axis·angle taking ``r`` to ``r_des``), same frame.

    Equals ``0.5 vee(D Rᵀ - R Dᵀ)``, computed from one 3×3 product.
    """
    m = r_des @ r.T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def tool_wrench(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    cols: Columns,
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
            ``sensordata`` of this instant (a filtered sensor: :meth:`Robot.ft_reading`).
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


@dataclasses.dataclass
class RelativeState:
    """The relative kinematics at one state (:func:`relative_state`).

    Attributes:
        jac_full: (6, nv) the relative Jacobian over all model dofs, model order.
        jac: (6, n) the same on the controlled columns (:attr:`Columns.dofs`).
        jac_ref: (6, nv) the reference end-effector's world Jacobian ``[J_A 0]`` (lin; ang).
        p_rel: (3,) ``²p₃`` [m]; r_rel: (3, 3) ``²R₃``.
        p_2: (3,) world position of S2 [m]; r_2: (3, 3) its world orientation.
    """

    jac_full: np.ndarray
    jac: np.ndarray
    jac_ref: np.ndarray
    p_rel: np.ndarray
    r_rel: np.ndarray
    p_2: np.ndarray
    r_2: np.ndarray


def _site_jacobian(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> np.ndarray:
    jac = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
    return jac


def relative_state(
    model: mujoco.MjModel, data: mujoco.MjData, cols: Columns, mode: JacobianMode
) -> RelativeState:
    """The relative Jacobian of ``mode`` and the relative pose, from world-frame site Jacobians.

    ``²Ω₁ J_A = blockdiag(R₂ᵀ) J_A,world`` and ``²Ω₄ J_B = blockdiag(R₂ᵀ) J_B,world`` for fixed
    bases, so this equals :func:`dualarm_gym.kinematics.relative_jacobian` (a test checks it). The
    two arms are separate kinematic chains, so ``J'_R`` over all of the model's dofs is simply
    ``blockdiag(R₂ᵀ) (J_B,world - J_A,world)``, and ``J_R`` adds ``S(²p₃) R₂ᵀ J_ω,A`` to the
    reference columns' linear rows (``-Ψ``).

    With mobile bases the world Jacobians carry the base columns too: the reference side's are
    taken at p₂ (``J_bA``), the tool side's at p₃ (``²Ψ₃ ²Ω₀ J_bB`` with ``J_bB`` at p₂, exactly
    eq. 4's block; without ``Ψ`` the tool-base columns are moved back to p₂).
    """
    jac_ref = _site_jacobian(model, data, cols.ref.ee_site)
    jac_tool = _site_jacobian(model, data, cols.tool.ee_site)
    r_2 = data.site_xmat[cols.ref.ee_site].reshape(3, 3).copy()
    p_2 = data.site_xpos[cols.ref.ee_site].copy()
    p_rel = r_2.T @ (data.site_xpos[cols.tool.ee_site] - p_2)
    r_rel = r_2.T @ data.site_xmat[cols.tool.ee_site].reshape(3, 3)
    diff = jac_tool - jac_ref
    full = np.vstack([r_2.T @ diff[:3], r_2.T @ diff[3:]])
    s = skew(p_rel)
    if mode is JacobianMode.JR:
        # -Ψ Ω J_A: the reference columns' linear rows lose S(²p₃) times their angular rows (the
        # reference base's columns too).
        rc = cols.ref_dofs
        full[:3, rc] -= s @ full[3:, rc]
    elif cols.mobile:
        # Without Ψ, eq. (4)'s tool-base block is ²Ω₀ J_bB with J_bB taken at p₂ (not p₃):
        # v(p₂) = v(p₃) + S(p₃ - p₂) ω.
        bc = cols.tool_base_dofs
        full[:3, bc] += s @ full[3:, bc]
    return RelativeState(full, full[:, cols.dofs], jac_ref, p_rel, r_rel, p_2, r_2)


def skew(p: np.ndarray) -> np.ndarray:
    """``S(p)`` with ``S(p) w = p × w``."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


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
        from dualarm_gym.layout import EFFECT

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
        cols: its :class:`Columns`.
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
        cols: Columns,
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
        """Zero the force and null-space integrators (at the start of an episode)."""
        self.integral = 0.0
        self.null_integral = np.zeros(6)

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
            rel: :func:`relative_state` at this very state, if the caller has it already.

        Returns:
            (n,) joint torques [Nm] (forces [N] on base slides), columns as :attr:`Columns.dofs`.
        """
        model, cols, g = self.model, self.cols, self.gains
        rel = rel if rel is not None else relative_state(model, data, cols, self.mode)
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
        if kf_i > 0:
            self.integral = float(
                np.clip(self.integral + kf_i * f_err * self.dt, -g.integral_limit, g.integral_limit)
            )
        f_cmd = kf * f_err + self.integral + (force if g.force_feedforward else 0.0)

        accel = kp * err + kd * derr
        if g.inertia_shaping:
            accel[fa] = -kd_force * twist[fa]
            wrench_cmd = np.linalg.solve(lam_inv, accel)  # Λ_R a
            wrench_cmd[fa] += f_cmd
        else:
            wrench_cmd = accel
            wrench_cmd[fa] = f_cmd - kd_force * twist[fa]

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
    model: mujoco.MjModel, data: mujoco.MjData, cols: Columns, mode: JacobianMode, kind: str = "dynamic"
) -> np.ndarray:
    """The (n, n) torque projector of eq. (14), as a matrix (for analysis).

    Args:
        kind: ``"dynamic"`` (``I - J_Rᵀ Λ_R J_R M⁻¹``, what :class:`RelativeController` applies) or
            ``"static"`` (``I - J_Rᵀ J_R⁺ᵀ`` with the Moore-Penrose pseudo-inverse, eq. 14 as printed).
    """
    rel = relative_state(model, data, cols, mode)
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


def add_joint_friction(model: mujoco.MjModel, cols: Columns, scale: float) -> None:
    """Put the LWR's joint friction (times ``scale``) into ``model``: the breakaway torque as
    MuJoCo's ``frictionloss`` (a constraint: it holds a static load below it exactly and lets go
    above it) and the viscous part as joint ``damping`` (integrated implicitly). The Stribeck
    drop from breakaway to Coulomb friction in motion is :class:`Robot`'s explicit term."""
    for arm in cols.arm_dofs:
        model.dof_frictionloss[arm] = scale * np.array(LWR_FRICTION["breakaway"])
        model.dof_damping[arm] += scale * np.array(LWR_FRICTION["viscous"])


def set_joint_friction(model: mujoco.MjModel, cols: Columns, scale: float, damping0: np.ndarray) -> None:
    """:func:`add_joint_friction` from the joints' own damping ``damping0`` (nv,) [Nm s/rad], for
    a friction scale drawn anew each episode (:mod:`dualarm_gym.conditions`)."""
    for arm in cols.arm_dofs:
        model.dof_frictionloss[arm] = scale * np.array(LWR_FRICTION["breakaway"])
        model.dof_damping[arm] = damping0[arm] + scale * np.array(LWR_FRICTION["viscous"])


class Robot:
    """The robot side of eqs. (11)-(13) at every physics step, ideal or as the KUKA LWR under FRI.

    Per control cycle the user side hands it a torque (:meth:`command`); per physics step it sets
    the motors (:meth:`apply`): the held user torque plus its dynamics compensation
    ``f_dynamics`` (its own model's bias forces), minus its Cartesian damping ``D(d_c)``, plus the
    Stribeck part of the joint friction; after each physics step its F/T sensor filters its raw
    reading (:meth:`sense`). With an ideal :class:`~dualarm_gym.config.RobotConfig` this is
    exactly ``ctrl = τ_user + qfrc_bias``. This is the numpy reference of
    ``robot_side`` and ``sense`` in ``dualarm_step.c``.

    Two terms depend on the configuration only slowly and are evaluated once per control cycle,
    at the state the user side measured: the joint-space damping matrix ``Jᵀ D J`` of each arm
    (applied to the joint velocity of every physics step) and the error of the robot's model,
    ``f_dynamics,model - f_dynamics,true`` (added to the true bias forces of every physics step).
    Over one 8 ms cycle the configuration moves by about a milliradian, so both change by about
    a thousandth of themselves within it.

    Args:
        model: the env's model (joint friction already added, :func:`add_joint_friction`).
        cols: its :class:`Columns`.
        config: the :class:`~dualarm_gym.config.RobotConfig`.
        dynamics_model: keep the robot's own dynamics model even where ``config`` has no model
            error (an episode's config, :meth:`reset`, may have one).
    """

    def __init__(self, model: mujoco.MjModel, cols: Columns, config, dynamics_model: bool = False) -> None:
        self.model, self.cols, self.config = model, cols, config
        self.base_config = config
        self.model_dyn = self.data_dyn = None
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
        self.reset(None)

    def reset(
        self,
        rng: np.random.Generator | None,
        data: mujoco.MjData | None = None,
        config=None,
        ft_bias: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """Forget the commands and the sensor's state; draw the dynamics model's errors from
        ``rng`` (only where they are on) and evaluate the per-cycle terms at ``data``'s state.
        Returns what was drawn (for the reset ``info``).

        Args:
            config: this episode's :class:`~dualarm_gym.config.RobotConfig` (drawn by a
                condition); ``None``: the one it was made with.
            ft_bias: (6,) the F/T bias at the start [N, Nm], S2 coordinates; ``None``: zero.
        """
        self.config = self.base_config if config is None else config
        if self.model_dyn is None and (self.config.model_error > 0 or self.config.com_error > 0):
            raise DualArmError(
                "this Robot was made without a dynamics model of its own (dynamics_model=True)"
            )
        n = self.cols.n
        self.active = np.zeros(n)  # the torque applied now
        self.next = np.zeros(n)  # the one that takes over at substep `switch_at`
        self.queue = [np.zeros(n) for _ in range(self.config.delay_cycles)]
        self.switch_at = 0
        self.ft_state: np.ndarray | None = None
        self.ft_bias = np.zeros(6) if ft_bias is None else np.array(ft_bias, dtype=float)
        self.damping = np.zeros((2, 7, 7))
        self.bias_error = np.zeros(n)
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
        return drawn

    def command(self, data: mujoco.MjData, tau_user: np.ndarray, jitter_steps: int = 0) -> None:
        """A new user torque at a control tick (``data`` at the measured state): applied at once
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
            jac = _site_jacobian(model, data, site)[:, dofs]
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
