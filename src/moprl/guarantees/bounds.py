"""Concentration bounds (formulas in :mod:`moprl.guarantees`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from moprl.errors import MoprlError

# Lazy imports: scipy.stats is imported where an exact interval is computed.


@dataclass(frozen=True)
class Interval:
    """A confidence interval.

    :param low: lower end.
    :param high: upper end.
    :param confidence: probability that the true value lies inside.
    """

    low: float
    high: float
    confidence: float


def _check_n(n: int) -> None:
    if n < 1:
        raise MoprlError("a bound needs at least one sample")


def hoeffding_delta(n: int, eps: float, width: float = 1.0) -> float:
    """``delta = 2 exp(-2 n eps^2 / width^2)`` (capped at 1): two-sided Hoeffding."""
    _check_n(n)
    if eps <= 0 or width <= 0:
        raise MoprlError("eps and the range width must be positive")
    return min(1.0, 2.0 * math.exp(-2.0 * n * eps * eps / (width * width)))


def hoeffding_epsilon(n: int, delta: float, width: float = 1.0) -> float:
    """The eps with ``2 exp(-2 n eps^2 / width^2) = delta``."""
    _check_n(n)
    if not 0 < delta < 1:
        raise MoprlError("delta must lie in (0, 1)")
    return width * math.sqrt(math.log(2.0 / delta) / (2.0 * n))


def hoeffding_episodes(eps: float, delta: float) -> int:
    """Episodes needed for ``P(|p̂ - p| >= eps) <= delta``: ``ceil(ln(2/delta) / (2 eps^2))``."""
    if eps <= 0 or not 0 < delta < 1:
        raise MoprlError("need eps > 0 and delta in (0, 1)")
    return math.ceil(math.log(2.0 / delta) / (2.0 * eps * eps) - 1e-9)


def hoeffding_interval(mean: float, n: int, eps: float, low: float = 0.0,
                       high: float = 1.0) -> Interval:
    """``[mean - eps, mean + eps]`` clipped to ``[low, high]``, at confidence
    ``1 - hoeffding_delta(n, eps, high - low)``."""
    delta = hoeffding_delta(n, eps, high - low)
    return Interval(max(low, mean - eps), min(high, mean + eps), 1.0 - delta)


def hoeffding_cost_delta(n: int, a: float, b: float, eps: float) -> float:
    """The thesis's cost bound: ``delta`` for costs in ``[a, b]``."""
    return hoeffding_delta(n, eps, b - a)


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> Interval:
    """The exact (Clopper-Pearson) interval for a binomial proportion."""
    from scipy.stats import beta

    _check_n(n)
    if not 0 <= k <= n:
        raise MoprlError("successes must lie in 0..n")
    if not 0.0 < confidence < 1.0:
        raise MoprlError(f"the confidence must lie in (0, 1), not {confidence!r}")
    alpha = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return Interval(lo, hi, confidence)


def empirical_bernstein(samples: Sequence[float], a: float, b: float, delta: float,
                        ) -> Interval:
    """Two-sided empirical-Bernstein interval for the mean of variables in ``[a, b]``."""
    n = len(samples)
    if n < 2:
        raise MoprlError("the empirical-Bernstein bound needs at least two samples")
    if not 0.0 < delta < 1.0:
        raise MoprlError(f"delta must lie in (0, 1), not {delta!r}")
    mean = sum(samples) / n
    var = sum((x - mean) ** 2 for x in samples) / (n - 1)
    log = math.log(4.0 / delta)
    half = math.sqrt(2.0 * var * log / n) + 7.0 * (b - a) * log / (3.0 * (n - 1))
    return Interval(max(a, mean - half), min(b, mean + half), 1.0 - delta)
