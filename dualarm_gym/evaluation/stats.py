"""Confidence intervals and a rank correlation without scipy: Student-t intervals of a mean, paired
bootstrap intervals, Spearman's rank correlation."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from dualarm_gym.errors import DualArmError

# Two-sided 95 % critical values of Student's t, t_{0.975, df}, for df = 1..30.
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
_Z975 = 1.959963984540054


def t_critical_95(df: int) -> float:
    """``t_{0.975, df}``: half-width factor of a two-sided 95 % interval.

    A table for ``df <= 30``; beyond, the Cornish-Fisher expansion of t about the normal quantile
    (error < 1e-4 there).
    """
    if not (isinstance(df, (int, np.integer)) and df >= 1):
        raise DualArmError(f"df must be an int >= 1, got {df!r}")
    if df <= len(_T975):
        return _T975[df - 1]
    z, v = _Z975, float(df)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
    )


def mean_ci(values: Sequence[float]) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of the finite ``values`` and its 95 % t-interval.

    Non-finite values (the nan metrics of a diverged episode) are left out. With fewer than two
    finite values the interval is undefined: ``lo = hi = nan`` (and ``mean = nan`` for none).
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size == 1:
        return mean, math.nan, math.nan
    half = t_critical_95(x.size - 1) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, mean - half, mean + half


def wilson_ci(successes: int, n: int) -> tuple[float, float, float]:
    """``(rate, lo, hi)``: a success rate and its 95 % Wilson score interval (which stays inside
    [0, 1] and is not empty at 0 or n successes); all nan for ``n = 0``."""
    if n <= 0:
        return math.nan, math.nan, math.nan
    if not 0 <= successes <= n:
        raise DualArmError(f"successes must lie in [0, {n}], got {successes}")
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_ci(
    statistic: Callable[..., float],
    samples: Sequence[Sequence[float]],
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(estimate, lo, hi)``: a statistic of paired samples and its 95 % percentile bootstrap interval.

    Args:
        statistic: ``f(*arrays) -> float``, called on the full samples and on each resample.
        samples: equally long arrays, paired by index (one value per evaluation seed); a resample
            draws the same indices from all of them: resample ``k`` takes the indices of row ``k``
            of ``np.random.default_rng(seed).integers(0, n, size=(n_resamples, n))``.
        n_resamples: bootstrap resamples.
        seed: seed of the resampling generator, so the interval is reproducible.
    """
    arrays = [np.asarray(s, dtype=float) for s in samples]
    n = len(arrays[0])
    if n == 0 or any(len(a) != n for a in arrays):
        raise DualArmError(
            f"samples must be non-empty and equally long, got lengths {[len(a) for a in arrays]}"
        )
    estimate = float(statistic(*arrays))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_resamples, n))
    with np.errstate(divide="ignore", invalid="ignore"):
        stats = np.array([statistic(*(a[i] for a in arrays)) for i in idx], dtype=float)
    stats = stats[np.isfinite(stats)]
    if stats.size == 0:
        return estimate, math.nan, math.nan
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return estimate, float(lo), float(hi)


def _ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``values``, ties at their average rank."""
    order = np.argsort(values, kind="stable")
    ranks = np.empty(len(values))
    ranks[order] = np.arange(1, len(values) + 1)
    for v in np.unique(values):  # ties share the mean of their ranks
        tied = values == v
        if tied.sum() > 1:
            ranks[tied] = ranks[tied].mean()
    return ranks


def rank_correlation(a: Sequence[float], b: Sequence[float]) -> float:
    """Spearman's rank correlation of ``a`` and ``b``: Pearson's of their ranks (ties averaged)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) != len(y) or len(x) < 2 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise DualArmError(f"need two finite samples of one length >= 2, got lengths {len(x)} and {len(y)}")
    rx, ry = _ranks(x) - (len(x) + 1) / 2, _ranks(y) - (len(y) + 1) / 2
    return float(rx @ ry / math.sqrt((rx @ rx) * (ry @ ry)))
