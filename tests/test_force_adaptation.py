"""The indirect adaptive force-tracking law (dualarm_gym.force_adaptation), each check against a
truth computed here: batch least squares, the forgetting time scale, a 1-DOF contact simulation
and the closed-form steady-state error of a plain impedance."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dualarm_gym.errors import ConfigError
from dualarm_gym.force_adaptation import (
    AdaptiveForceGains,
    AdaptiveForceLaw,
    AdaptiveImpedanceGains,
    AdaptiveImpedanceLaw,
)

DT = 0.008  # 125 Hz
K_E, X_E = 4.2e4, 0.2345  # the "unknown" spring [N/m], [m]


def _spring(x: float, k_e: float = K_E, x_e: float = X_E) -> float:
    """The force the tool exerts on a one-sided spring surface (negative pressing, y_R out)."""
    return k_e * (x - x_e) if x < x_e else 0.0


def _feed(law: AdaptiveForceLaw, xs, k_e: float = K_E, x_e: float = X_E) -> None:
    for x in xs:
        law.update(float(x), 0.0, _spring(float(x), k_e, x_e), -20.0)


def _exciting(n: int) -> np.ndarray:
    """Positions in contact, 0.5 to 3.5 mm into the surface (persistently exciting)."""
    return X_E - 2e-3 - 1.5e-3 * np.sin(2 * np.pi * np.arange(n) / 13)


# -- 1. noise-free data: RLS is least squares, and least squares is exact ------------------------


def test_rls_equals_batch_least_squares_with_its_prior():
    """With λ = 1, RLS from θ₀ = [k_prior, 0], P₀ = p0·I is the batch solution of
    (I/p0 + ΦᵀΦ) θ = θ₀/p0 + Φᵀf, φ = [x - x_c, 1], x_c the first contact sample."""
    gains = AdaptiveForceGains(forgetting=1.0)
    law = AdaptiveForceLaw(gains, DT)
    law.reset(X_E + 0.01)
    xs = _exciting(200)
    _feed(law, xs)
    phi = np.stack([xs - xs[0], np.ones(len(xs))], axis=1)
    f = K_E * (xs - X_E)
    theta = np.linalg.solve(
        np.eye(2) / gains.p0 + phi.T @ phi, np.array([gains.k_prior, 0.0]) / gains.p0 + phi.T @ f
    )
    assert law.k_hat == pytest.approx(theta[0], rel=1e-10)
    assert law.x_e_hat == pytest.approx(xs[0] - theta[1] / theta[0], rel=1e-12)


@pytest.mark.parametrize("forgetting", [1.0, 0.99])
def test_estimates_converge_to_the_true_spring_on_noise_free_data(forgetting):
    # the prior's weight 1/p0 is the only bias (relative ~ 1/(p0 Σ(x - x_c)²)); p0 = 1e12 makes it
    # negligible
    law = AdaptiveForceLaw(AdaptiveForceGains(forgetting=forgetting, p0=1e12), DT)
    law.reset(X_E + 0.01)
    _feed(law, _exciting(200))
    assert law.k_hat == pytest.approx(K_E, rel=1e-6)
    assert law.x_e_hat == pytest.approx(X_E, rel=1e-6)


# -- 2. forgetting: a step of k_e is followed on the time scale 1/(1-λ) ---------------------------


def _step_error(forgetting: float, n_before: int, n_after: int) -> list[float]:
    """(k̂ - k_new)/(k_old - k_new) after each sample following a step of k_e, on a position
    that alternates between 0.5 and 2.5 mm into the surface."""
    k_old, k_new = 3.0e4, 6.0e4
    law = AdaptiveForceLaw(AdaptiveForceGains(forgetting=forgetting), DT)
    law.reset(X_E + 0.01)
    xs = X_E - np.where(np.arange(n_before + n_after) % 2 == 0, 0.5e-3, 2.5e-3)
    _feed(law, xs[:n_before], k_e=k_old)
    errors = []
    for x in xs[n_before:]:
        _feed(law, [x], k_e=k_new)
        errors.append((law.k_hat - k_new) / (k_old - k_new))
    return errors


def test_forgetting_follows_a_step_of_stiffness_within_its_time_scale():
    """Expected: with a stationary excitation the information before the step is weighted λⁿ,
    after it 1 - λⁿ, of the same matrix, so the estimate's error is the fraction λⁿ = e^(-n/τ),
    τ = -1/ln λ ≈ 1/(1-λ): within 1 % after n₁ = ln(100)·τ samples (λ = 0.98: τ = 49.5, n₁ = 228)."""
    lam = 0.98
    tau = -1.0 / math.log(lam)
    n_1 = math.ceil(math.log(100.0) * tau)
    assert n_1 == 228
    errors = _step_error(lam, n_before=1000, n_after=n_1)
    for n in (50, 100, 150, 200, n_1):
        assert errors[n - 1] == pytest.approx(lam**n, rel=0.1), n
    assert abs(errors[n_1 - 1]) < 0.011
    # without forgetting the 1000 old samples keep most of their weight: about 1000/(1000 + n)
    no_forgetting = _step_error(1.0, n_before=1000, n_after=n_1)
    assert no_forgetting[-1] == pytest.approx(1000 / (1000 + n_1), rel=0.05)


# -- 3. closed loop: a mass pressing an unknown spring wall --------------------------------------

M, KE3, XE3, F_D = 2.0, 5.0e4, 0.0123, -20.0


def _press(gains: AdaptiveForceGains, x_e_prior: float | None, seconds: float = 6.0):
    """A mass M, starting at rest 1 mm above the wall, under the law at 125 Hz (the caller
    applies M·accel + force), integrated by semi-implicit Euler at 80 inner steps per update.

    Returns:
        the law, and the contact force at each update [N].
    """
    law = AdaptiveForceLaw(gains, DT)
    x, v, inner = XE3 + 1e-3, 0.0, 80
    h = DT / inner
    law.reset(x, x_e_prior)
    forces = []
    for _ in range(round(seconds / DT)):
        f = _spring(x, KE3, XE3)
        forces.append(f)
        accel, force = law.update(x, v, f, F_D)
        command = M * accel + force
        for _ in range(inner):
            v += h * (command - _spring(x, KE3, XE3)) / M
            x += h * v
    return law, np.array(forces)


@pytest.mark.parametrize("x_e_prior", [None, XE3 + 5e-3], ids=["approach", "wrong-prior"])
def test_adaptive_law_tracks_the_force_with_zero_steady_state_error(x_e_prior):
    gains = AdaptiveForceGains(k_prior=2.0e4)  # 2.5 times too soft
    law, forces = _press(gains, x_e_prior)
    r_true = XE3 + F_D / KE3  # where the wall gives F_D
    assert abs(forces[-1] - F_D) < 1e-6
    assert np.all(np.abs(forces[-125:] - F_D) < 1e-3)  # the last second: in contact, settled
    assert law.reference == pytest.approx(r_true, abs=1e-9)


def test_plain_impedance_toward_the_prior_reference_keeps_the_closed_form_error():
    """Adaptation off: the reference stays r₀ = x_e,prior + f_d/k_prior. At rest,
    M kp (r₀ - x) + f_d = k_e (x - x_e), so f - f_d = k_s (r₀ - r) with r = x_e + f_d/k_e and
    k_s = M kp k_e / (M kp + k_e), the series stiffness of the impedance and the wall."""
    x_e_prior = XE3 + 5e-3
    fixed = AdaptiveForceGains(k_prior=2.0e4, adapt=False)
    _, forces = _press(fixed, x_e_prior)
    r_0 = x_e_prior + F_D / fixed.k_prior
    r_true = XE3 + F_D / KE3
    k_s = M * fixed.kp * KE3 / (M * fixed.kp + KE3)
    expected = k_s * (r_0 - r_true)
    assert expected == pytest.approx(3.4646, abs=1e-4)  # 4.4 mm × 787.4 N/m: presses too little
    assert forces[-1] - F_D == pytest.approx(expected, rel=1e-6)
    _, adaptive = _press(dataclasses.replace(fixed, adapt=True), x_e_prior)
    assert abs(adaptive[-1] - F_D) < 1e-6 < abs(expected)


# -- 4. contact gating, bounds, the approach and the gains' checks ---------------------------------


def test_no_update_out_of_contact_and_the_approach_before_it():
    gains = AdaptiveForceGains()
    law = AdaptiveForceLaw(gains, DT)
    law.reset(X_E + 0.01)
    for f in (0.0, -0.5 * gains.contact_threshold, 5.0):  # free, below threshold, pulling
        accel, force = law.update(X_E + 0.01, 0.0, f, -20.0)
        assert not law.in_contact and not law.has_estimate and force == 0.0
    assert math.isnan(law.x_e_hat) and law.k_hat == gains.k_prior
    # the reference has moved into the surface by approach_speed·dt per update
    assert law.reference == pytest.approx(X_E + 0.01 - 3 * gains.approach_speed * DT, rel=1e-12)
    assert accel == pytest.approx(gains.kp * (law.reference - (X_E + 0.01)))
    _feed(law, _exciting(50))
    state = (law.k_hat, law.x_e_hat, law.p00, law.p01, law.p11)
    accel, force = law.update(X_E + 0.001, 0.0, 0.0, -20.0)  # contact lost
    assert (law.k_hat, law.x_e_hat, law.p00, law.p01, law.p11) == state
    assert force == -20.0 and law.reference == pytest.approx(law.x_e_hat - 20.0 / law.k_hat)


def test_a_prior_location_gives_the_prior_reference_at_once():
    gains = AdaptiveForceGains()
    law = AdaptiveForceLaw(gains, DT)
    law.reset(0.5, x_e_prior=0.4)
    assert law.has_estimate and law.x_e_hat == 0.4
    accel, force = law.update(0.5, 0.1, 0.0, -20.0)
    r_0 = 0.4 - 20.0 / gains.k_prior
    assert force == -20.0 and law.reference == pytest.approx(r_0)
    assert accel == pytest.approx(gains.kp * (r_0 - 0.5) - gains.kd * 0.1)


def test_covariance_does_not_wind_up_in_unexciting_contact():
    """Resting in contact (x constant) excites only φ = [x - x_c, 1]; forgetting alone would grow
    P along the other direction by 1/λ per sample (1/0.99²⁰⁰⁰ ≈ 5e8 here). The diagonal stays
    at most p0 and P positive definite."""
    gains = AdaptiveForceGains()
    law = AdaptiveForceLaw(gains, DT)
    law.reset(X_E + 0.01)
    _feed(law, _exciting(200))
    _feed(law, [X_E - 1e-3] * 2000)
    assert law.p00 <= gains.p0 and law.p11 <= gains.p0
    assert law.p00 > 0 and law.p00 * law.p11 - law.p01**2 > 0
    assert law.k_hat == pytest.approx(K_E, rel=1e-4)


@pytest.mark.parametrize("k_e, depth, bound", [(1e8, 1e-3, "k_max"), (1e2, 2e-2, "k_min")])
def test_stiffness_estimate_stays_within_its_bounds(k_e, depth, bound):
    """A wall stiffer than k_max (softer than k_min): k̂ stays in [k_min, k_max] at every sample
    and ends at the bound."""
    gains = AdaptiveForceGains()
    law = AdaptiveForceLaw(gains, DT)
    law.reset(X_E + 0.01)
    xs = X_E - depth * (1 + np.arange(100) % 3)  # pressing 1 N or more
    estimates = []
    for x in xs:
        _feed(law, [x], k_e=k_e)
        estimates.append(law.k_hat)
    assert gains.k_min <= min(estimates) and max(estimates) <= gains.k_max
    assert law.k_hat == getattr(gains, bound)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("forgetting", 0.0, r"forgetting must be a finite number in \(0, 1\], got 0.0"),
        ("forgetting", 1.01, r"forgetting must be a finite number in \(0, 1\], got 1.01"),
        ("forgetting", float("nan"), r"forgetting must be a finite number in \(0, 1\], got nan"),
        ("k_prior", float("nan"), r"k_prior must be a finite number > 0, got nan"),
        ("k_min", 0.0, r"k_min must be a finite number > 0, got 0.0"),
        ("k_min", 2e6, r"k_min must be <= k_max, got k_min=2000000.0, k_max=1000000.0"),
        ("k_prior", 1e7, r"k_prior must be in \[k_min, k_max\] = \[1000.0, 1000000.0\], got 10000000.0"),
        ("p0", -1.0, r"p0 must be a finite number > 0, got -1.0"),
        ("kp", -1.0, r"kp must be a finite number >= 0.0, got -1.0"),
        ("kd", float("inf"), r"kd must be a finite number >= 0.0, got inf"),
        ("contact_threshold", -0.1, r"contact_threshold must be a finite number >= 0.0"),
        ("approach_speed", "fast", r"approach_speed must be a finite number >= 0.0, got 'fast'"),
        ("adapt", 1, r"adapt must be True or False, got 1"),
    ],
)
def test_bad_gains_name_the_field_and_the_allowed_range(field, value, message):
    with pytest.raises(ConfigError, match=r"AdaptiveForceGains\." + message):
        AdaptiveForceGains(**{field: value})


def test_bad_period_or_gains_object_is_an_error():
    with pytest.raises(ConfigError, match=r"dt must be a finite number > 0, got 0.0"):
        AdaptiveForceLaw(AdaptiveForceGains(), 0.0)
    with pytest.raises(ConfigError, match=r"gains must be an AdaptiveForceGains"):
        AdaptiveForceLaw({"kp": 1.0}, DT)  # type: ignore[arg-type]
    assert AdaptiveForceGains(forgetting=np.float32(0.5), adapt=np.bool_(False)).adapt is False


# -- 5. the adaptive impedance (Jung, Hsia & Bonitz 2004): a mass pressing a moving wall -----------


K_WALL = 5.0e3  # [N/m]: the contact mode M, K_WALL (50 rad/s) well below the 125 Hz rate


def _press_moving_wall(gains: AdaptiveImpedanceGains, u: float, seconds: float = 20.0):
    """A mass M (its own operational-space inertia, Λ = M) pressing a wall of stiffness K_WALL that
    moves along the axis at velocity ``u`` [m/s], under F = M·accel + force at 125 Hz;
    semi-implicit Euler at 80 inner steps per update. Returns the law and the contact force at
    each update."""
    law = AdaptiveImpedanceLaw(gains, DT)
    x_e, x, v, inner = XE3, XE3 + F_D / K_WALL, u, 80  # pressing with F_D, moving with the wall
    h = DT / inner
    forces = []
    for _ in range(round(seconds / DT)):
        f = _spring(x, K_WALL, x_e)
        forces.append(f)
        accel, force = law.update(v, f, F_D)
        command = M * accel + force
        for _ in range(inner):
            v += h * (command - _spring(x, K_WALL, x_e)) / M
            x += h * v
            x_e += h * u
    return law, np.array(forces)


@pytest.mark.parametrize("u", [0.0, 0.01, -0.02])
def test_adaptive_impedance_tracks_the_force_on_a_moving_wall_where_the_plain_one_cannot(u):
    gains = AdaptiveImpedanceGains(force_gain=0.5, damping=30.0, rate=0.1)  # integral M β γ = 6/s
    law, forces = _press_moving_wall(gains, u)
    assert law.phi == pytest.approx(u, abs=1e-6)  # Φ converges to the wall's velocity
    assert np.all(np.abs(forces[-125:] - F_D) < 1e-3)
    # the plain impedance's closed-form error: f_d - f = Λ β u / (1 + κ)
    _, plain = _press_moving_wall(dataclasses.replace(gains, rate=0.0), u)
    expected = M * gains.damping * u / (1.0 + gains.force_gain)
    assert F_D - plain[-1] == pytest.approx(expected, abs=1e-6)


def test_adaptive_impedance_update_is_the_published_law():
    """One update by hand: accel = β (Φ - v), force = f + (1 + κ)(f_d - f), then
    Φ ← Φ + γ λ (f_d - f); the action's factors scale κ, β and γ."""
    gains = AdaptiveImpedanceGains(force_gain=0.7, damping=20.0, rate=0.3)
    law = AdaptiveImpedanceLaw(gains, DT)
    law.phi = 0.01
    accel, force = law.update(0.004, -25.0, -20.0, 2.0, 0.5, 4.0)
    assert accel == pytest.approx(20.0 * 0.5 * (0.01 - 0.004))
    assert force == pytest.approx(-25.0 + (1.0 + 0.7 * 2.0) * 5.0)
    assert law.phi == pytest.approx(0.01 + 0.3 * 4.0 * DT * 5.0)
    law.reset()
    assert law.phi == 0.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("force_gain", -0.1, "force_gain"),
        ("damping", 0.0, "damping must be a finite number > 0"),
        ("rate", float("nan"), "rate"),
    ],
)
def test_bad_adaptive_impedance_gains_name_the_field(field, value, message):
    with pytest.raises(ConfigError, match=message):
        AdaptiveImpedanceGains(**{field: value})
