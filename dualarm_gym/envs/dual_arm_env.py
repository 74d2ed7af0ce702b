"""Gymnasium environments: the paper's experiments with the analytic controller as base action layer.

The action is a residual on the analytic controller's gains: ``a ∈ [-1, 1]⁶``, the first five
entries scale the motion stiffness of the relative axes ``x, z, rx, ry, rz`` and the sixth the force
gains, each by ``2 ** (residual_scale · a)``. The all-zero action is exactly the analytic
controller. The policy acts at ``control_hz``; between its actions the robot side holds the torque
(zero-order hold) while physics runs at 1 kHz.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from dualarm_gym import kinematics, native
from dualarm_gym.control import (
    JacobianMode,
    Target,
    Workspace,
    apply_robot_side,
    dual_arm_torque,
    make_gains,
    relative_state,
    rotation_error,
    substeps_per_control,
    tool_wrench,
)
from dualarm_gym.errors import DualArmError, choice_error
from dualarm_gym.model import load_model
from dualarm_gym.tasks import TaskSpec, get_task, start, surface_contact_force, target_at

MOTION_AXES = np.array([0, 2, 3, 4, 5])  # relative axes whose stiffness the action scales


def observation_bounds(n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """Finite observation bounds (far outside anything a non-diverged run reaches); observations
    are clipped into them so they always lie in the space."""
    high = np.concatenate(
        [
            np.full(3, 10.0),
            np.full(3, np.pi),  # relative pose error [m, rad]
            np.full(6, 100.0),  # relative twist [m/s, rad/s]
            np.full(6, 1e4),  # measured wrench [N, Nm]
            [1e4],  # desired force [N]
            [1.0, 1.0, 1.0],  # sin, cos of the trajectory phase, episode fraction
            np.full(n_joints, 10.0),  # joint positions [rad] (base slides [m])
            np.full(n_joints, 100.0),  # joint velocities [rad/s] ([m/s])
        ]
    ).astype(np.float32)
    low = -high
    low[21] = 0.0  # the episode fraction
    return low, high


MAX_JOINT_SPEED = 20.0  # [rad/s]: beyond this (≈ 6× the LWR's limits) the simulation has diverged
NOISE_BLOCK = 1024  # sensor-noise readings drawn per call to the env's generator
BACKENDS = ("auto", "native", "numpy")
_FALLBACK_WARNED = False


def _make_camera() -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.0, 0.45, 0.95)
    camera.distance = 2.4
    camera.azimuth = -90.0
    camera.elevation = -25.0
    return camera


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


class DualArmEnv(gym.Env):
    """One of the paper's experiments under the analytic controller, with residual-gain actions.

    Args:
        task: ``"table"`` (experiment I), ``"cabinet"`` (experiment II) or ``"mobile_table"``
            (experiment I on mobile bases, through ``J_RT``).
        jacobian: ``"JR"`` (with the wrench transformation matrix) or ``"JR_prime"`` (without).
        control_hz: user-controller and policy rate [Hz]; must divide the 1 kHz physics rate.
        gains: gain preset, ``"paper"`` or ``"tuned"``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        episode_seconds: episode length [s].
        residual_scale: k in the ``2 ** (k · a)`` gain factors (k = 2: factors in [1/4, 4]).
        friction_range: contact friction of stylus and surface, drawn per episode [-].
        force_noise: standard deviation of the F/T sensor's force noise [N] (moment noise is
            this times 0.05 m).
        reward_weights: weights of the force, motion and action terms.
        width, height: rendered image size [px].
        backend: ``"native"`` (the compiled step of :mod:`dualarm_gym.native`; an error if it
            cannot be built), ``"numpy"`` (the reference implementation in
            :mod:`dualarm_gym.control`) or ``"auto"`` (native where it builds, else numpy with a
            warning). Both compute the same equations; the tests hold them to each other.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        task: str = "table",
        jacobian: str = "JR",
        control_hz: float = 125,
        gains: str = "paper",
        render_mode: str | None = None,
        episode_seconds: float = 10.0,
        residual_scale: float = 2.0,
        friction_range: tuple[float, float] = (0.25, 0.35),
        force_noise: float = 0.2,
        reward_weights: tuple[float, float, float] = (1.0, 1.0, 0.01),
        width: int = 480,
        height: int = 360,
        backend: str = "auto",
    ):
        self.spec_task: TaskSpec = get_task(task)
        self._mode = JacobianMode.parse(jacobian)
        self._gains = make_gains(gains)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise choice_error("render_mode", render_mode, self.metadata["render_modes"])
        if not (isinstance(episode_seconds, (int, float)) and episode_seconds > 0):
            raise DualArmError(f"episode_seconds must be a positive number, got {episode_seconds!r}")
        if not (isinstance(residual_scale, (int, float)) and 0 <= residual_scale <= 8):
            raise DualArmError(f"residual_scale must be in [0, 8], got {residual_scale!r}")
        lo, hi = friction_range
        if not 0 <= lo <= hi:
            raise DualArmError(f"friction_range must be (lo, hi) with 0 <= lo <= hi, got {friction_range!r}")
        if force_noise < 0:
            raise DualArmError(f"force_noise must be >= 0, got {force_noise!r}")
        self.render_mode = render_mode
        self._residual_scale = float(residual_scale)
        self.friction_range = (float(lo), float(hi))
        self._force_noise = float(force_noise)
        self._reward_weights = tuple(float(w) for w in reward_weights)

        self.model = load_model(self.spec_task.scene)
        self.data = mujoco.MjData(self.model)
        self._n_substeps = substeps_per_control(self.model, control_hz)
        self._control_hz = float(control_hz)
        self._dt = self.n_substeps * self.model.opt.timestep
        self._max_steps = int(round(episode_seconds / self.dt))
        if self._max_steps < 1:
            raise DualArmError(
                f"episode_seconds={episode_seconds!r} is shorter than one control period ({self.dt} s)"
            )
        self.ws = Workspace(self.model, self.spec_task.reference)
        self._friction_geoms = [self.model.geom(f"{self.spec_task.tool}_tip").id] + [
            self.model.geom(name).id for name in self.spec_task.surfaces
        ]
        if self.ws.mobile:
            self.relative_jacobian_joints = kinematics.relative_jacobian_mobile_joints(
                self.model, self.spec_task.reference
            )
        else:
            self.relative_jacobian_joints = kinematics.relative_jacobian_joints(
                self.model, self.spec_task.reference
            )
        self._obs_low, self._obs_high = observation_bounds(self.ws.n)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)

        self._state = None
        self._target: Target | None = None
        self._tau = np.zeros(self.ws.n)
        self._step_count = 0
        self._fresh = False
        self._rel = None
        n = self.ws.n
        self._scale_motion = np.ones(6)
        self._obs_buf = np.zeros(22 + 2 * n)
        self._qpos_idx = self.model.jnt_qposadr[self.model.dof_jntid[self.ws.dofs]]
        self._last_obs = np.zeros(22 + 2 * n, dtype=np.float32)
        self._wrench = np.zeros(6)
        self._renderer = None
        self._viewer = None
        self._camera = _make_camera()
        self._width, self._height = int(width), int(height)
        self._noise_block = np.zeros((NOISE_BLOCK, 6))
        self._native = self._make_native(backend)

    def _make_native(self, backend: str) -> native.NativeStep | None:
        if backend not in BACKENDS:
            raise choice_error("backend", backend, BACKENDS)
        if backend == "numpy":
            return None
        try:
            return native.NativeStep(
                self.model,
                self.data,
                self.ws,
                self.gains,
                self.mode is JacobianMode.JR,
                self.spec_task,
                self.n_substeps,
                self.residual_scale,
                self.reward_weights,
                self._obs_low,
                self._obs_high,
                self.max_steps,
                MAX_JOINT_SPEED,
                self._noise_block if self.force_noise > 0 else None,
            )
        except native.NativeUnavailable as exc:
            if backend == "native":
                raise
            _warn_numpy_fallback(str(exc))
            return None

    # -- settings, fixed at construction (the compiled step holds a copy of them) ---------------
    gains = property(lambda self: self._gains, doc="The :class:`~dualarm_gym.control.Gains`.")
    mode = property(lambda self: self._mode, doc="The :class:`~dualarm_gym.control.JacobianMode`.")
    residual_scale = property(lambda self: self._residual_scale, doc="k in the ``2 ** (k a)`` factors.")
    reward_weights = property(lambda self: self._reward_weights, doc="Force, motion, action weights.")
    force_noise = property(lambda self: self._force_noise, doc="F/T force noise std [N].")
    n_substeps = property(lambda self: self._n_substeps, doc="Physics steps per env step.")
    dt = property(lambda self: self._dt, doc="Control period [s].")
    max_steps = property(lambda self: self._max_steps, doc="Env steps per episode.")
    control_hz = property(lambda self: self._control_hz, doc="Control rate [Hz].")
    backend = property(
        lambda self: "numpy" if self._native is None else "native",
        doc='The step this env runs: ``"native"`` (compiled) or ``"numpy"`` (the reference).',
    )

    # -- copies and pickles ----------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # The compiled step points into this env's model and data; a copy gets its own, made
        # from its copied model and data, carrying the episode's state over.
        state["_native"] = None
        state["_native_snapshot"] = None if self._native is None else self._native.snapshot()
        state["_renderer"] = state["_viewer"] = state["_camera"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        snapshot = state.pop("_native_snapshot", None)
        self.__dict__.update(state)
        self._camera = _make_camera()
        if snapshot is not None:
            self._native = self._make_native("native")
            self._native.restore(snapshot)

    # -- the env's relative-task interface -------------------------------------------------
    def relative_jacobian(self) -> np.ndarray:
        """(6, n) relative Jacobian of this env's mode at the current state (n = 14; 20 for the
        mobile task, ``J_RT`` of eq. 4), columns as :attr:`relative_jacobian_joints`."""
        fn = kinematics.relative_jacobian_mobile if self.ws.mobile else kinematics.relative_jacobian
        return fn(self.model, self.data, self.spec_task.reference, self.mode is JacobianMode.JR)

    def relative_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p, R)`` of the tool end-effector in the reference end-effector frame."""
        return kinematics.relative_pose(self.model, self.data, self.spec_task.reference)

    @property
    def native(self) -> native.NativeStep | None:
        """The compiled step this env runs, or ``None`` on the numpy path (:attr:`backend`)."""
        return self._native

    @property
    def time(self) -> float:
        return self._step_count * self.dt

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        friction = self.np_random.uniform(*self.friction_range)
        self.model.geom_friction[self._friction_geoms, 0] = friction
        self._state = start(self.model, self.data, self.spec_task, None, 0.0)
        self._noise_i = NOISE_BLOCK  # used up: the first reading draws a fresh block
        # The robot side holds the arm from the first instant: settle the sensors on it.
        apply_robot_side(self.data, self.ws, np.zeros(self.ws.n))
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True
        self.ws.reset()
        self._step_count = 0
        if self._native is not None:
            nat = self._native
            nat.set_task_state(self._state)
            self._refill_noise()
            nat.reset()
            return nat.obs.copy(), {"friction": friction, "diverged": False}
        self._target = target_at(self.spec_task, self._state, 0.0)
        self._wrench = self._measure_wrench()
        obs = self._observation()
        self._last_obs = obs
        return obs.copy(), {"friction": friction, "diverged": False}

    def step(self, action):
        if self._state is None:
            raise DualArmError("step() called before reset(); call env.reset() first")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise DualArmError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if self._native is not None:
            return self._step_native(action)
        if not math.isfinite(float(action.sum())):
            raise DualArmError(f"action must be finite, got {action}")
        action = np.minimum(np.maximum(action, -1.0), 1.0)  # the Box convention: clip
        factors = np.exp2(self.residual_scale * action)
        scale_motion = self._scale_motion
        scale_motion[MOTION_AXES] = factors[:5]

        m, d, ws = self.model, self.data, self.ws
        t = self.time
        target_at(self.spec_task, self._state, t, self._target)
        diverged = False
        for k in range(self.n_substeps):
            if k > 0 or not self._fresh:
                mujoco.mj_step1(m, d)
            if k == 0:
                rel = None
                if not self._fresh:
                    self._wrench = self._measure_wrench()
                else:  # the state the last observation was made at: reuse its measurements
                    rel = self._rel
                self._tau = dual_arm_torque(
                    m,
                    d,
                    ws,
                    self.gains,
                    self.mode,
                    self._target,
                    self._wrench,
                    self.dt,
                    scale_motion,
                    float(factors[5]),
                    rel,
                )
                if not math.isfinite(float(self._tau.sum())):
                    diverged = True
                    break
            apply_robot_side(d, ws, self._tau)
            mujoco.mj_step2(m, d)
        self._step_count += 1
        self._fresh = False
        if not diverged:
            # NaN fails every comparison, so this also catches a non-finite state
            diverged = not (
                float(np.abs(d.qvel).max()) < MAX_JOINT_SPEED and math.isfinite(float(d.qpos.sum()))
            )
        if diverged:
            info = self._info(0.0, float(self._target.force), np.zeros(3), 0.0, {}, diverged=True)
            return self._last_obs.copy(), -10.0, False, True, info

        # MuJoCo's contact force of the last physics step, read while its constraint forces are
        # current (the next mj_step1 rebuilds the contacts and leaves efc_force stale), in that
        # step's reference frame: the same instant as the F/T reading, an acceleration-stage sensor.
        contact = surface_contact_force(m, d, self._state)
        contact_normal = float(d.site_xmat[ws.ref.ee_site].reshape(3, 3)[:, ws.force_axis] @ contact)
        # Position and velocity stages of the new state (no integration): the observation reads
        # them, and the next step's first physics step reuses them.
        mujoco.mj_step1(m, d)
        self._fresh = True
        self._wrench = self._measure_wrench()
        target_at(self.spec_task, self._state, self.time, self._target)
        obs = self._observation()
        self._last_obs = obs
        rel_err = self._obs_buf[0:3].copy()
        reward, terms = self._get_rew(rel_err, action)
        normal = float(self._wrench[ws.force_axis])
        info = self._info(normal, float(self._target.force), rel_err, contact_normal, terms, diverged=False)
        truncated = self._step_count >= self.max_steps
        if self.render_mode == "human":
            self.render()
        return obs.copy(), reward, False, truncated, info

    def _step_native(self, action: np.ndarray):
        """:meth:`step` through the compiled step (``action``: float64, shape checked)."""
        nat = self._native
        nat.action[:] = action
        status = nat.step()
        if status == native.NEED_NOISE:
            self._refill_noise()
            status = nat.step()
        if status == native.BAD_ACTION:
            raise DualArmError(f"action must be finite, got {action}")
        self._step_count += 1
        o = nat.out.tolist()
        if status == native.DIVERGED:
            info = self._info(0.0, o[native.OUT_DESIRED], np.zeros(3), 0.0, {}, diverged=True)
            return nat.obs.copy(), -10.0, False, True, info
        terms = {
            "reward_force": o[native.OUT_REW_FORCE],
            "reward_motion": o[native.OUT_REW_MOTION],
            "reward_action": o[native.OUT_REW_ACTION],
        }
        rel_err = o[native.OUT_REL_ERR : native.OUT_REL_ERR + 3]
        info = self._info(
            o[native.OUT_NORMAL], o[native.OUT_DESIRED], rel_err, o[native.OUT_CONTACT], terms, diverged=False
        )
        truncated = self._step_count >= self.max_steps
        if self.render_mode == "human":
            self.render()
        return nat.obs.copy(), o[native.OUT_REWARD], False, truncated, info

    def _refill_noise(self) -> None:
        """Draw the next block of sensor noise from the env's seeded generator (one call per
        :data:`NOISE_BLOCK` readings instead of one per reading)."""
        if self.force_noise > 0:
            self._noise_block[:] = self.np_random.normal(0.0, self.force_noise, (NOISE_BLOCK, 6))
            self._noise_block[:, 3:] *= 0.05
        self._noise_i = 0
        if self._native is not None:
            self._native.noise_index = 0

    def _measure_wrench(self) -> np.ndarray:
        wrench = tool_wrench(self.model, self.data, self.ws)
        if self.force_noise > 0:
            if self._noise_i >= NOISE_BLOCK:
                self._refill_noise()
            wrench += self._noise_block[self._noise_i]
            self._noise_i += 1
        return wrench

    def _observation(self) -> np.ndarray:
        """The observation at the current (fresh) state; also caches the relative state."""
        m, d, ws = self.model, self.data, self.ws
        self._rel = jac, p_rel, r_rel, _ = relative_state(m, d, ws, self.mode)
        tgt = self._target
        buf = self._obs_buf
        np.subtract(tgt.p_rel, p_rel, out=buf[0:3])
        buf[3:6] = rotation_error(tgt.r_rel, r_rel)
        np.matmul(jac, d.qvel[ws.dofs], out=buf[6:12])
        buf[12:18] = self._wrench
        buf[18] = tgt.force
        phase = self.spec_task.omega * self.time
        buf[19], buf[20], buf[21] = math.sin(phase), math.cos(phase), self._step_count / self.max_steps
        n = ws.n
        buf[22 : 22 + n] = d.qpos[self._qpos_idx]
        buf[22 + n :] = d.qvel[ws.dofs]
        if not math.isfinite(float(buf.sum())):
            np.nan_to_num(buf, copy=False, nan=0.0, posinf=1e6, neginf=-1e6)
        return np.clip(buf, self._obs_low, self._obs_high).astype(np.float32)

    def _get_rew(self, rel_err: np.ndarray, action: np.ndarray) -> tuple[float, dict[str, float]]:
        w_force, w_motion, w_action = self.reward_weights
        f_err = self._target.force - self._wrench[self.ws.force_axis]
        scale_f = max(abs(self.spec_task.force), 1.0)
        motion_err = math.hypot(rel_err[0], rel_err[2])
        terms = {
            "reward_force": -w_force * min((f_err / scale_f) ** 2, 4.0),
            "reward_motion": -w_motion * min((motion_err / 0.02) ** 2, 4.0),
            "reward_action": -w_action * float(action @ action),
        }
        return float(sum(terms.values())), terms

    def _info(self, normal, desired, rel_err, contact_normal, terms, diverged: bool) -> dict[str, Any]:
        """The step's ``info``; a diverged step reports zeros for what it could not measure."""
        return {
            "normal_force": normal,
            "desired_force": desired,
            "force_error": desired - normal if not diverged else 0.0,
            "contact_normal_force": contact_normal,
            "in_contact": bool(contact_normal < -0.1),
            "rel_pos_error": np.array(rel_err, dtype=float),
            "time": self.time,
            "diverged": diverged,
            **terms,
        }

    # -- rendering -------------------------------------------------------------------------
    def render(self):
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, self._height, self._width)
            self._renderer.update_scene(self.data, camera=self._camera)
            return self._renderer.render()
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer

                self._viewer = viewer.launch_passive(self.model, self.data)
            self._viewer.sync()
        return None

    def close(self):
        if self._native is not None:
            self._native.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
