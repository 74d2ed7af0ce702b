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

import dataclasses
import enum
import math

import mujoco
import numpy as np

from dualarm_gym.errors import DualArmError, choice_error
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
        for name in ("kp", "kd", "null_kp", "null_kd", "null_ki", "base_kp", "base_kd"):
            value = np.asarray(getattr(self, name), dtype=float)
            size = 3 if name.startswith("base") else 6
            if value.shape != (size,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise DualArmError(f"Gains.{name} must be {size} finite non-negative numbers, got {value}")
        for name in ("kf", "kf_i", "kd_force", "integral_limit"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise DualArmError(f"Gains.{name} must be a finite non-negative number, got {value!r}")
        # numpy views of the tuples, made once (the dataclass is frozen)
        for name in ("kp", "kd", "null_kp", "null_kd", "null_ki", "base_kp", "base_kd"):
            object.__setattr__(self, f"{name}_array", np.asarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "null_ki_any", bool(np.any(self.null_ki_array)))


GAIN_PRESETS: dict[str, Gains] = {
    # The paper's values ("not optimally tuned"): position 200, orientation 100, force 0.2, a purely
    # proportional force law, and the damping the robot side supplies.
    "paper": Gains(kp=(200.0, 200.0, 200.0, 100.0, 100.0, 100.0), kd=(0.0,) * 6, kf=0.2),
    # Ours: operational-space inertia shaping (Λ_R a), critically damped motion axes, and a force
    # law with feedforward, PI feedback and damping along the normal, which rejects the push that
    # the null-space pose holding adds through the tool (DESIGN.md).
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


def make_gains(name: str | Gains) -> Gains:
    """A gain preset by name (``"paper"`` or ``"tuned"``), or a :class:`Gains` passed through."""
    if isinstance(name, Gains):
        return name
    if name not in GAIN_PRESETS:
        raise choice_error("gains preset", name, GAIN_PRESETS)
    return GAIN_PRESETS[name]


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


class Workspace:
    """Fixed-size buffers and index arrays for one model and reference arm, plus the integrators'
    state. Holds no kinematics between calls: every update recomputes from ``data``.

    On a model with mobile bases (``load_model("mobile_table")``) each side's columns are its base
    (x, y, yaw) then its arm (j1..j7), as in :func:`dualarm_gym.kinematics.relative_jacobian_mobile`,
    and the controller uses ``J_RT`` (eq. 4).
    """

    def __init__(self, model: mujoco.MjModel, reference: str = "left", force_axis: int = 1):
        from dualarm_gym.kinematics import mobile_base_dofs

        ref = arm_index(model, reference)
        tool = arm_index(model, other_arm(reference))
        self.reference = reference
        self.force_axis = force_axis
        self.ref, self.tool = ref, tool
        self.mobile = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{reference}_base_x") >= 0
        sides = []
        for idx in (ref, tool):
            dofs = idx.dof_adr
            if self.mobile:
                base = mobile_base_dofs(model, idx.side)
                dofs = np.concatenate([base, dofs])
                acts = [
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{idx.side}_base_{s}_motor")
                    for s in ("x", "y", "yaw")
                ]
                if min(acts) < 0:
                    raise DualArmError(f"mobile base of {idx.side} arm has no motors {idx.side}_base_*_motor")
                sides.append(
                    (
                        dofs,
                        [
                            (slice(0, 3), _as_slice(np.array(acts)), _as_slice(base)),
                            (slice(3, 10), _as_slice(idx.actuator_ids), _as_slice(idx.dof_adr)),
                        ],
                    )
                )
            else:
                sides.append((dofs, [(slice(0, 7), _as_slice(idx.actuator_ids), _as_slice(idx.dof_adr))]))
        self.n_side = len(sides[0][0])  # columns per side: 7, or 10 with a mobile base
        self.n = 2 * self.n_side
        self.dofs = np.concatenate([sides[0][0], sides[1][0]])
        self.ref_cols = _as_slice(sides[0][0])
        self.tool_cols = _as_slice(sides[1][0])
        # (torque slice, actuator slice, dof slice) triples for the robot side
        n = self.n_side
        self.drive = [(t, a, d) for t, a, d in sides[0][1]] + [
            (slice(t.start + n, t.stop + n), a, d) for t, a, d in sides[1][1]
        ]
        # actuator ids in torque-column order
        self.actuators = np.concatenate([np.arange(a.start, a.stop) for _, a, _ in self.drive])
        # (actuator slice, dof slice) when torque columns, actuators and dofs run in one order
        aligned = np.array_equal(self.actuators, np.arange(self.actuators[0], self.actuators[0] + self.n))
        aligned = aligned and np.array_equal(self.dofs, np.arange(self.dofs[0], self.dofs[0] + self.n))
        self.aligned = (_as_slice(self.actuators), _as_slice(self.dofs)) if aligned else None
        # base columns within the (n,) torque vector (empty without mobile bases)
        self.base_cols = np.array([0, 1, 2, n, n + 1, n + 2]) if self.mobile else np.zeros(0, int)
        self.base_dofs = self.dofs[self.base_cols]
        self.base_qpos = model.jnt_qposadr[model.dof_jntid[self.base_dofs]]
        self.tool_base_cols = self.dofs[self.base_cols[3:]] if self.mobile else np.zeros(0, int)
        self.base_home = np.zeros(len(self.base_cols))
        self.tool_mass = float(model.body_subtreemass[tool.tool_body])
        self.weight = self.tool_mass * model.opt.gravity
        nv = model.nv
        # rows: reference linear, reference angular, tool linear, tool angular (world frame)
        self.jac_world = np.zeros((4, 3, nv))
        self.jac_raw = np.zeros((2, 3, nv))
        self.jac_full = np.zeros((6, nv))
        self.minv_jt = np.zeros((6, nv))
        self.jac = np.zeros((6, self.n))
        self.lam_chol = np.zeros((6, 6))
        self.skew = np.zeros((3, 3))
        self.v3 = np.zeros((4, 3))  # scratch 3-vectors
        self.vec6 = np.zeros(6)
        self.vec6b = np.zeros(6)
        self.integral = 0.0
        self.null_integral = np.zeros(6)

    @property
    def jac_world_ref(self) -> np.ndarray:
        """(6, nv) the reference site's world Jacobian: a view of :attr:`jac_world` (made on access,
        so that a copied workspace views its own buffer)."""
        return self.jac_world[:2].reshape(6, -1)

    def reset(self) -> None:
        self.integral = 0.0
        self.null_integral[:] = 0.0

    @staticmethod
    def base_kp(gains: Gains) -> np.ndarray:
        return np.tile(gains.base_kp_array, 2)

    @staticmethod
    def base_kd(gains: Gains) -> np.ndarray:
        return np.tile(gains.base_kd_array, 2)


def _as_slice(adr: np.ndarray) -> slice:
    if not np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr))):
        raise DualArmError(f"an arm's dofs and actuators must be contiguous, got {adr}")
    return slice(int(adr[0]), int(adr[0]) + len(adr))


def rotation_error(r_des: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Orientation error ``0.5 Σ rᵢ × dᵢ`` (≈ axis·angle taking ``r`` to ``r_des``), same frame.

    Equals ``0.5 vee(D Rᵀ - R Dᵀ)``, computed from one 3×3 product.
    """
    m = r_des @ r.T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def tool_wrench(model: mujoco.MjModel, data: mujoco.MjData, ws: Workspace) -> np.ndarray:
    """The wrench the tool exerts on its surroundings, from its F/T sensor, gravity-compensated.

    The sensor (site ``*_ft``) reads the force and torque that the flange exerts on the tool, in the
    sensor frame. Removing the tool's own weight ``m g`` (acting at its centre of mass) leaves the
    wrench from contacts; it is returned as the force [N] and the moment [Nm] about the tool
    end-effector (S3's origin) that the tool exerts, in S2 (reference end-effector) coordinates.

    Returns:
        (6,) ``[f; m]``.
    """
    tool = ws.tool
    sens = data.sensordata
    mat_s = data.site_xmat[tool.ft_site]
    p_s = data.site_xpos[tool.ft_site]
    force_w, moment, lever, tmp = ws.v3
    mujoco.mju_mulMatVec3(force_w, mat_s, sens[tool.force_adr : tool.force_adr + 3])
    force_w += ws.weight
    mujoco.mju_mulMatVec3(moment, mat_s, sens[tool.torque_adr : tool.torque_adr + 3])
    np.subtract(data.xipos[tool.tool_body], p_s, out=lever)
    mujoco.mju_cross(tmp, lever, ws.weight)
    moment += tmp
    np.subtract(p_s, data.site_xpos[tool.ee_site], out=lever)
    mujoco.mju_cross(tmp, lever, force_w)
    moment += tmp
    out = np.empty(6)
    mat_2 = data.site_xmat[ws.ref.ee_site]
    mujoco.mju_mulMatTVec3(out[:3], mat_2, force_w)
    mujoco.mju_mulMatTVec3(out[3:], mat_2, moment)
    return out


def relative_state(model: mujoco.MjModel, data: mujoco.MjData, ws: Workspace, mode: JacobianMode):
    """The relative Jacobian of ``mode`` and the relative pose, from world-frame site Jacobians.

    ``²Ω₁ J_A = blockdiag(R₂ᵀ) J_A,world`` and ``²Ω₄ J_B = blockdiag(R₂ᵀ) J_B,world`` for fixed
    bases, so this equals :func:`dualarm_gym.kinematics.relative_jacobian` (a test checks it) at a
    fraction of its cost. The two arms are separate kinematic chains, so ``J'_R`` over all of the
    model's dofs is simply ``blockdiag(R₂ᵀ) (J_B,world - J_A,world)``, and ``J_R`` adds
    ``S(²p₃) R₂ᵀ J_ω,A`` to the reference columns' linear rows (``-Ψ``).

    With mobile bases the world Jacobians carry the base columns too: the reference side's are
    taken at p₂ (``J_bA``), the tool side's at p₃ (``²Ψ₃ ²Ω₀ J_bB`` with ``J_bB`` at p₂, exactly
    eq. 4's block; without ``Ψ`` the tool-base columns are moved back to p₂).

    Returns:
        ``(jac_rel (6, n), p_rel (3,), r_rel (3, 3), r_2 (3, 3))`` with n = 14, or 20 with mobile
        bases, columns as :attr:`Workspace.dofs`. ``jac_rel`` is a buffer of ``ws``, as is
        ``ws.jac_full``, the same Jacobian over all ``nv`` dofs in model order; both are
        overwritten by the next call.
    """
    ref, tool = ws.ref, ws.tool
    jw = ws.jac_world
    mujoco.mj_jacSite(model, data, jw[0], jw[1], ref.ee_site)
    mujoco.mj_jacSite(model, data, jw[2], jw[3], tool.ee_site)
    r_2 = data.site_xmat[ref.ee_site].reshape(3, 3)
    r_2t = r_2.T
    p_rel = r_2t @ (data.site_xpos[tool.ee_site] - data.site_xpos[ref.ee_site])
    r_rel = r_2t @ data.site_xmat[tool.ee_site].reshape(3, 3)
    full = ws.jac_full
    np.subtract(jw[2:], jw[:2], out=ws.jac_raw)
    np.matmul(r_2t, ws.jac_raw, out=full.reshape(2, 3, -1))
    if mode is JacobianMode.JR or ws.mobile:
        sk = ws.skew
        sk[0, 1], sk[0, 2], sk[1, 2] = -p_rel[2], p_rel[1], -p_rel[0]
        sk[1, 0], sk[2, 0], sk[2, 1] = p_rel[2], -p_rel[1], p_rel[0]
        if mode is JacobianMode.JR:
            # -Ψ Ω J_A: the linear rows gain +S(²p₃) R₂ᵀ J_ω,A = -S(²p₃) (angular rows), the
            # reference base's columns too.
            rc = ws.ref_cols
            full[:3, rc] -= sk @ full[3:, rc]
        else:
            # Without Ψ, eq. (4)'s tool-base block is ²Ω₀ J_bB with J_bB taken at p₂ (not p₃):
            # v(p₂) = v(p₃) + S(p₃ - p₂) ω.
            bc = ws.tool_base_cols
            full[:3, bc] += sk @ full[3:, bc]
    np.take(full, ws.dofs, axis=1, out=ws.jac)
    return ws.jac, p_rel, r_rel, r_2


def dual_arm_torque(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    ws: Workspace,
    gains: Gains,
    mode: JacobianMode,
    target: Target,
    wrench: np.ndarray,
    dt: float,
    scale_motion: np.ndarray | None = None,
    scale_force: float = 1.0,
    rel: tuple | None = None,
) -> np.ndarray:
    """Eq. (14): ``τ = J_Rᵀ F_R + N [J_A 0]ᵀ F_N`` for one user-controller update.

    Args:
        model, data: the dual-arm model and its data (kinematics and ``qM`` factor up to date, e.g.
            right after ``mj_step1``).
        ws: the :class:`Workspace` (its force integrator advances by ``dt``).
        gains: the gains.
        mode: ``J_R`` or ``J'_R``.
        target: the relative and null-space targets.
        wrench: (6,) measured tool wrench in the relative frame (:func:`tool_wrench`).
        dt: control period [s].
        scale_motion: (6,) multiplicative factors on the motion stiffness (damping scales with their
            square root, keeping the damping ratio); ``None`` is all ones.
        scale_force: multiplicative factor on the force gains ``kf`` and ``kf_i``.
        rel: the output of :func:`relative_state` for this very state and ``ws``, if the caller
            has it already (its buffers in ``ws`` must be untouched since); ``None`` computes it.

    Returns:
        (n,) joint torques [Nm] (forces [N] on base slides), in the column order of
        :func:`relative_state`: reference side, then tool side.
    """
    _, p_rel, r_rel, r_2 = rel if rel is not None else relative_state(model, data, ws, mode)
    jac = ws.jac_full  # (6, nv), model order: no scatter or gather on the way
    qvel = data.qvel
    twist = jac @ qvel

    # M⁻¹ J_Rᵀ (rows of ws.minv_jt) and a Cholesky factor of Λ_R⁻¹ = J M⁻¹ Jᵀ: Λ_R is only ever
    # applied to vectors, so it is never formed.
    minv_jt = ws.minv_jt
    mujoco.mj_solveM(model, data, minv_jt, jac)
    chol = ws.lam_chol
    np.matmul(minv_jt, jac.T, out=chol)
    mujoco.mju_cholFactor(chol, 1e-10)

    kp = gains.kp_array
    kd = gains.kd_array
    if scale_motion is not None:
        kp = kp * scale_motion
        kd = kd * np.sqrt(scale_motion)
    err = np.empty(6)
    err[:3] = target.p_rel - p_rel
    err[3:] = rotation_error(target.r_rel, r_rel)
    derr = -twist
    derr[:3] += target.v_rel

    fa = ws.force_axis
    f_err = target.force - wrench[fa]
    kf = gains.kf * scale_force
    kf_i = gains.kf_i * scale_force
    if kf_i > 0:
        ws.integral = min(max(ws.integral + kf_i * f_err * dt, -gains.integral_limit), gains.integral_limit)
    f_cmd = kf * f_err + ws.integral + (target.force if gains.force_feedforward else 0.0)

    accel = kp * err + kd * derr
    if gains.inertia_shaping:
        accel[fa] = -gains.kd_force * twist[fa]
        wrench_cmd = ws.vec6
        mujoco.mju_cholSolve(wrench_cmd, chol, accel)  # Λ_R a
        wrench_cmd[fa] += f_cmd
    else:
        wrench_cmd = accel
        wrench_cmd[fa] = f_cmd - gains.kd_force * twist[fa]

    # Null space: hold the reference end-effector's absolute (world) pose; [J_A 0]ᵀ F_N is the
    # transpose of the reference site's world Jacobian (zero outside the reference chain).
    jref = ws.jac_world_ref
    f_null = np.empty(6)
    f_null[:3] = target.p_null - data.site_xpos[ws.ref.ee_site]
    f_null[3:] = rotation_error(target.r_null, r_2)
    if gains.null_ki_any:
        ws.null_integral += gains.null_ki_array * f_null * dt
        f_null += ws.null_integral
    f_null = gains.null_kp_array * f_null - gains.null_kd_array * (jref @ qvel)
    tau0 = jref.T @ f_null
    if ws.mobile:
        # The bases' own null-space task: stay at their start pose (joint-space PD).
        bd = ws.base_dofs
        tau0[bd] += (
            ws.base_kp(gains) * (ws.base_home - data.qpos[ws.base_qpos]) - ws.base_kd(gains) * qvel[bd]
        )
    # τ = Jᵀ F_R + N τ₀ with N τ₀ = τ₀ - Jᵀ Λ (J M⁻¹ τ₀), in one product.
    mujoco.mju_cholSolve(ws.vec6b, chol, minv_jt @ tau0)
    tau = jac.T @ (wrench_cmd - ws.vec6b)
    tau += tau0
    return tau[ws.dofs]


def _project_null(
    tau0: np.ndarray, jac: np.ndarray, chol: np.ndarray, minv_jt: np.ndarray, buf: np.ndarray
) -> np.ndarray:
    """``N τ₀ = τ₀ - Jᵀ Λ (J M⁻¹ τ₀)``, the dynamically consistent projection (no matrix formed).

    ``chol`` is the Cholesky factor of ``Λ⁻¹ = J M⁻¹ Jᵀ`` (``mju_cholFactor``).
    """
    mujoco.mju_cholSolve(buf, chol, minv_jt @ tau0)
    return tau0 - jac.T @ buf


def null_space_projector(
    model: mujoco.MjModel, data: mujoco.MjData, ws: Workspace, mode: JacobianMode, kind: str = "dynamic"
) -> np.ndarray:
    """The (n, n) torque projector of eq. (14), as a matrix (for analysis and tests).

    Args:
        kind: ``"dynamic"`` (``I - J_Rᵀ Λ_R J_R M⁻¹``, what :func:`dual_arm_torque` applies) or
            ``"static"`` (``I - J_Rᵀ J_R⁺ᵀ`` with the Moore-Penrose pseudo-inverse, eq. 14 as printed).
    """
    jac, _, _, _ = relative_state(model, data, ws, mode)
    jac = jac.copy()
    if kind == "static":
        return np.eye(ws.n) - jac.T @ np.linalg.pinv(jac).T
    if kind != "dynamic":
        raise choice_error("projector kind", kind, ["dynamic", "static"])
    minv_jt = np.zeros((6, model.nv))
    mujoco.mj_solveM(model, data, minv_jt, ws.jac_full)
    minv_jt = minv_jt[:, ws.dofs]
    chol = minv_jt @ jac.T
    mujoco.mju_cholFactor(chol, 1e-10)
    return np.column_stack([_project_null(e, jac, chol, minv_jt, np.zeros(6)) for e in np.eye(ws.n)])


def apply_robot_side(data: mujoco.MjData, ws: Workspace, tau_user: np.ndarray) -> None:
    """The robot's own controller (eq. 13) for one physics step: user torque plus compensation.

    Call between ``mj_step1`` (which computes ``qfrc_bias`` for the current state) and
    ``mj_step2``. The joint damping ``D(d_c)`` is the MJCF joint damping, integrated by MuJoCo.
    """
    ctrl, bias = data.ctrl, data.qfrc_bias
    if ws.aligned is not None:  # torque columns, actuators and dofs in one order: one add
        act, dofs = ws.aligned
        np.add(tau_user, bias[dofs], out=ctrl[act])
        return
    for tau_cols, act, dofs in ws.drive:
        np.add(tau_user[tau_cols], bias[dofs], out=ctrl[act])
