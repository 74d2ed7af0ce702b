"""Indirect adaptive force tracking along one axis (Seraji & Colbaugh, "Force Tracking in Impedance
Control", The International Journal of Robotics Research 16(1):97-117, 1997): estimate the
environment's stiffness and location online, and place the impedance's reference where the
estimated spring gives the desired force.

**Sign convention** (that of :mod:`dualarm_gym.controller`): ``x`` is the tool's position along the
force axis ``y_R`` [m] (``²p₃`` along ``y_R``), which points *out of* the surface, so "into the
surface" is decreasing ``x``. The force ``f`` is the one the tool exerts on the surface, read along
``y_R`` (``wrench[force_axis]``), negative when pressing; the desired force ``f_d`` is negative too.
The surface is the one-sided spring

    f = k_e (x - x_e)  for x < x_e,    f = 0  for x >= x_e,

with stiffness ``k_e > 0`` [N/m] and location ``x_e`` [m] unknown. The force it gives is ``f_d`` at

    r = x_e + f_d / k_e   (below x_e, as f_d < 0).

**Estimator.** In contact ``f = k_e (x - x_c) + b``, linear in ``θ = [k_e, b]`` with regressor
``φ = [x - x_c, 1]``; the origin ``x_c`` (the first contact sample's position, or the prior location)
keeps the regression well conditioned, and ``b = k_e (x_c - x_e)`` [N], so ``x̂_e = x_c - b̂ / k̂``.
Recursive least squares with exponential forgetting ``λ`` estimates ``θ``; the 2×2 covariance ``P``
(written out by elements) starts at ``p0·I``, its diagonal is kept at most ``p0`` (no wind-up while
the position does not excite it) and ``k̂`` is clipped to ``[k_min, k_max]``. Only samples in
contact, ``f < -contact_threshold`` (pressing: a spring does not pull), update it.

**Law.** With an estimate, ``r = x̂_e + f_d / k̂``, and the axis command is the impedance toward
``r`` plus the desired force as feed-forward, ``F = Λ (kp (r - x) - kd v) + f_d``: at rest at
``x = r`` on the true spring ``F = f_d`` balances ``f = f_d``. Before any estimate (no contact yet,
no prior location) the reference is a guarded approach: it starts at ``x0`` and moves into the
surface at ``approach_speed`` (``r ← r - approach_speed·dt`` per update), with no feed-forward, until
contact (the caller bounds it). ``reset(x0, x_e_prior)`` starts from the prior spring instead.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from dualarm_gym.errors import ConfigError, check_number


def _positive(name: str, value) -> float:
    """``value`` as a finite float ``> 0``."""
    try:
        number = check_number(name, value, 0.0)
    except ConfigError:
        number = 0.0
    if number <= 0.0:
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
    return number


@dataclasses.dataclass(frozen=True)
class AdaptiveForceGains:
    """Settings of :class:`AdaptiveForceLaw`; defaults for a stiff contact (1e4 to 1e5 N/m) at the
    125 Hz control rate (docs/adaptive.md says why).

    Attributes:
        forgetting: RLS forgetting factor ``λ`` in (0, 1] [-]; memory ``1/(1-λ)`` samples
            (100 samples, 0.8 s at 125 Hz); 1 forgets nothing.
        k_prior: initial stiffness estimate [N/m], within ``[k_min, k_max]``.
        k_min, k_max: bounds on the stiffness estimate [N/m], ``0 < k_min <= k_max``.
        p0: initial covariance ``P = p0·I`` and bound on its diagonal [1/m² on ``k``]: the
            prior weighs as much about ``k`` as one sample ``1/√p0`` [m] from ``x_c``.
        kp: stiffness of the impedance toward ``r`` [1/s²] (times ``Λ``); [N/m] for a plain force.
        kd: damping [1/s] (times ``Λ``); [N s/m] for a plain force.
        contact_threshold: contact when the force is below ``-contact_threshold`` [N], >= 0.
        approach_speed: speed of the reference into the surface before any estimate [m/s], >= 0.
        adapt: update the estimate in contact; ``False`` holds ``k_prior`` and the prior location
            (or the first contact position): a plain impedance toward a fixed reference.
    """

    forgetting: float = 0.99
    k_prior: float = 3.0e4
    k_min: float = 1.0e3
    k_max: float = 1.0e6
    p0: float = 1.0e8
    kp: float = 400.0
    kd: float = 40.0
    contact_threshold: float = 1.0
    approach_speed: float = 0.02
    adapt: bool = True

    def __post_init__(self):
        set_ = object.__setattr__
        try:
            lam = check_number("AdaptiveForceGains.forgetting", self.forgetting, 0.0, 1.0)
        except ConfigError:
            lam = 0.0
        if lam <= 0.0:
            raise ConfigError(
                f"AdaptiveForceGains.forgetting must be a finite number in (0, 1], got {self.forgetting!r}"
            )
        set_(self, "forgetting", lam)
        for name in ("k_min", "k_max", "k_prior", "p0"):
            set_(self, name, _positive(f"AdaptiveForceGains.{name}", getattr(self, name)))
        for name in ("kp", "kd", "contact_threshold", "approach_speed"):
            set_(self, name, check_number(f"AdaptiveForceGains.{name}", getattr(self, name), 0.0))
        if self.k_min > self.k_max:
            raise ConfigError(
                f"AdaptiveForceGains.k_min must be <= k_max, got k_min={self.k_min!r}, k_max={self.k_max!r}"
            )
        if not self.k_min <= self.k_prior <= self.k_max:
            raise ConfigError(
                f"AdaptiveForceGains.k_prior must be in [k_min, k_max] = [{self.k_min}, {self.k_max}], "
                f"got {self.k_prior!r}"
            )
        if not isinstance(self.adapt, (bool, np.bool_)):
            raise ConfigError(f"AdaptiveForceGains.adapt must be True or False, got {self.adapt!r}")
        set_(self, "adapt", bool(self.adapt))


class AxisCommand(NamedTuple):
    """The force axis's command: the caller applies ``Λ·accel + force`` along ``y_R`` (with inertia
    shaping; ``accel + force`` with gains in N/m and N s/m otherwise).

    Attributes:
        accel: impedance term ``kp (r - x) - kd v`` [m/s²].
        force: feed-forward ``f_d`` [N] (0 before any estimate).
    """

    accel: float
    force: float


class AdaptiveForceLaw:
    """The indirect adaptive force-tracking law of the module's docstring, one axis, scalars only.

    Args:
        gains: the :class:`AdaptiveForceGains`.
        dt: the control period [s] (0.008 at 125 Hz).

    Attributes:
        k_hat: stiffness estimate [N/m] (``k_prior`` before any estimate).
        x_e_hat: surface location estimate [m] (NaN before any estimate).
        reference: the reference ``r`` of the last update [m].
        has_estimate: whether the estimate exists (after the first contact sample, or a prior).
        in_contact: whether the last update's force was a contact.
    """

    def __init__(self, gains: AdaptiveForceGains, dt: float):
        if not isinstance(gains, AdaptiveForceGains):
            raise ConfigError(f"gains must be an AdaptiveForceGains, got {gains!r}")
        self.gains, self.dt = gains, _positive("dt", dt)
        self.reset()

    def reset(self, x0: float | None = None, x_e_prior: float | None = None) -> None:
        """Start anew at position ``x0`` [m] (``None``: the position of the first update); with
        ``x_e_prior`` [m], start from the prior spring ``(k_prior, x_e_prior)`` instead of
        approaching."""
        g = self.gains
        self.th_k, self.th_b = g.k_prior, 0.0  # θ = [k_e, b]
        self.p00, self.p01, self.p11 = g.p0, 0.0, g.p0  # P, symmetric
        self.in_contact = False
        self.has_estimate = x_e_prior is not None
        self.started = x0 is not None
        start = 0.0 if x0 is None else float(x0)
        self.x_c = start if x_e_prior is None else float(x_e_prior)
        self.reference = start
        self._estimates()

    def _estimates(self) -> None:
        self.k_hat = self.th_k
        self.x_e_hat = self.x_c - self.th_b / self.th_k if self.has_estimate else math.nan

    def _rls(self, x: float, f: float) -> None:
        """One RLS step with forgetting on ``f = θ·φ``, ``φ = [x - x_c, 1]``."""
        g = self.gains
        lam = g.forgetting
        ph0, ph1 = x - self.x_c, 1.0
        pp0 = self.p00 * ph0 + self.p01 * ph1  # P φ
        pp1 = self.p01 * ph0 + self.p11 * ph1
        den = lam + ph0 * pp0 + ph1 * pp1
        g0, g1 = pp0 / den, pp1 / den  # gain
        err = f - (self.th_k * ph0 + self.th_b * ph1)
        self.th_k += g0 * err
        self.th_b += g1 * err
        self.p00 = (self.p00 - g0 * pp0) / lam  # P = (P - g φᵀ P) / λ
        self.p01 = (self.p01 - g0 * pp1) / lam
        self.p11 = (self.p11 - g1 * pp1) / lam
        if self.p00 > g.p0:  # P <- D P D, D = diag(s, 1): p00 = p0, P stays positive definite
            self.p01 *= math.sqrt(g.p0 / self.p00)
            self.p00 = g.p0
        if self.p11 > g.p0:  # the same with D = diag(1, s)
            self.p01 *= math.sqrt(g.p0 / self.p11)
            self.p11 = g.p0
        k = min(max(self.th_k, g.k_min), g.k_max)  # clip k, keeping the prediction at this sample
        self.th_b += (self.th_k - k) * ph0
        self.th_k = k

    def update(
        self, x: float, v: float, f_meas: float, f_des: float, kp_factor: float = 1.0, kd_factor: float = 1.0
    ) -> AxisCommand:
        """One control update.

        Args:
            x: position along the force axis [m] (``²p₃`` along ``y_R``).
            v: velocity along it [m/s] (``(J_R q̇)`` along ``y_R``).
            f_meas: measured force the tool exerts [N] (``wrench[force_axis]``, negative pressing).
            f_des: desired force [N] (negative presses).
            kp_factor, kd_factor: factors on ``kp`` and ``kd`` for this update (a residual action).

        Returns:
            The :class:`AxisCommand` ``(accel, force)``.
        """
        g = self.gains
        if not self.started:  # the first update after reset(None) starts at x
            self.started, self.reference = True, x
            if not self.has_estimate:
                self.x_c = x
        self.in_contact = -f_meas > g.contact_threshold
        if self.in_contact and not self.has_estimate:  # first contact: the regression's origin
            self.has_estimate, self.x_c = True, x
        if self.in_contact and g.adapt:
            self._rls(x, f_meas)
        self._estimates()
        if self.has_estimate:
            self.reference = self.x_e_hat + f_des / self.k_hat
            force = f_des
        else:  # guarded approach into the surface
            self.reference -= g.approach_speed * self.dt
            force = 0.0
        return AxisCommand(g.kp * kp_factor * (self.reference - x) - g.kd * kd_factor * v, force)


# -- adaptive impedance (Jung, Hsia & Bonitz 2004) ---------------------------------------------------


@dataclasses.dataclass(frozen=True)
class AdaptiveImpedanceGains:
    """Settings of :class:`AdaptiveImpedanceLaw` (docs/adaptive.md says why these defaults).

    Attributes:
        force_gain: ``κ`` [-]: the target mass is ``Λ/(1 + κ)``, so the measured force's error
            enters the command as ``κ (f_d - f)`` beyond the desired force, as ``kf`` does in the
            PI law.
        damping: ``β = b/m`` [1/s], the target damping per unit of target mass, > 0.
        rate: ``γ`` [m/(N s²)], >= 0: ``Φ`` changes by ``γ (f_d - f) dt`` per update (0: a plain
            impedance, no adaptation).
    """

    force_gain: float = 0.5  # kf of the tuned preset
    damping: float = 30.0  # kd_force of the tuned preset; with rate, chosen by scripts/tune_adaptive.py
    rate: float = 0.4

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "force_gain", check_number("AdaptiveImpedanceGains.force_gain", self.force_gain, 0.0))
        set_(self, "damping", _positive("AdaptiveImpedanceGains.damping", self.damping))
        set_(self, "rate", check_number("AdaptiveImpedanceGains.rate", self.rate, 0.0))


class AdaptiveImpedanceLaw:
    """Force tracking by adaptive impedance, after S. Jung, T. C. Hsia and R. G. Bonitz, "Force
    Tracking Impedance Control of Robot Manipulators Under Unknown Environment", IEEE Transactions
    on Control Systems Technology 12(3):474-483, 2004.

    Along the force axis the target impedance has no stiffness, so its rest is the desired force
    whatever the surface's location and stiffness: ``m v̇ + b (v - Φ) = f_d - f`` in this package's
    signs (``v`` the velocity along ``y_R``, out of the surface; ``f``, ``f_d`` negative pressing),
    with ``Φ`` adapted from the force error, ``Φ(t) = Φ(t - λ) + η (f_d(t - λ) - f(t - λ)) / b``
    (λ the control period). Realised with the operational-space inertia ``Λ`` of the relative task
    and the measured force (impedance control with force feedback, the command ``F = Λ v̇ + f``),
    and the target mass ``m = Λ/(1 + κ)``, ``b = m β`` and ``η = γ λ b``:

        F = f + (1 + κ) (f_d - f) + Λ β (Φ - v),    Φ ← Φ + γ λ (f_d - f).

    On a surface that moves at velocity ``u`` along the axis ``Φ`` converges to ``u``, where the
    plain impedance (``γ = 0``) keeps the force error ``f_d - f = Λ β u / (1 + κ)``.

    Args:
        gains: the :class:`AdaptiveImpedanceGains`.
        dt: the control period λ [s].

    Attributes:
        phi: the adaptive term ``Φ`` [m/s].
    """

    def __init__(self, gains: AdaptiveImpedanceGains, dt: float):
        if not isinstance(gains, AdaptiveImpedanceGains):
            raise ConfigError(f"gains must be an AdaptiveImpedanceGains, got {gains!r}")
        self.gains, self.dt = gains, _positive("dt", dt)
        self.reset()

    def reset(self) -> None:
        self.phi = 0.0

    def update(
        self, v: float, f_meas: float, f_des: float, force_factor: float = 1.0, damping_factor: float = 1.0,
        rate_factor: float = 1.0,
    ) -> AxisCommand:  # fmt: skip
        """One control update.

        Args:
            v: velocity along the force axis [m/s] (``(J_R q̇)`` along ``y_R``).
            f_meas: measured force the tool exerts [N] (negative pressing).
            f_des: desired force [N] (negative presses).
            force_factor, damping_factor, rate_factor: factors on ``κ``, ``β`` and ``γ`` for this
                update (a residual action).

        Returns:
            The :class:`AxisCommand` ``(accel, force)``: ``accel = β (Φ - v)`` (the controller
            multiplies it by ``Λ``), ``force = f + (1 + κ) (f_d - f)``.
        """
        g = self.gains
        err = f_des - f_meas
        accel = g.damping * damping_factor * (self.phi - v)
        force = f_meas + (1.0 + g.force_gain * force_factor) * err
        self.phi += g.rate * rate_factor * self.dt * err
        return AxisCommand(accel, force)
