"""PAC bounds against known values; the thesis's obstacle-free task costs."""

from __future__ import annotations

import math

import pytest

from moprl.control.controller import Simulation
from moprl.guarantees import (
    clopper_pearson,
    empirical_bernstein,
    hoeffding_delta,
    hoeffding_episodes,
    hoeffding_epsilon,
)
from moprl.tasks import compile
from moprl.world import load_world


def test_hoeffding_thesis_values() -> None:
    d = hoeffding_delta(600, 0.05)
    assert 0.0995 <= d <= 0.0997
    assert hoeffding_episodes(0.05, 0.1) == 600  # 599.15 rounded up
    assert hoeffding_epsilon(600, d) == pytest.approx(0.05)


def test_clopper_pearson_known_values() -> None:
    ci = clopper_pearson(0, 10, 0.95)
    assert ci.low == 0.0 and ci.high == pytest.approx(0.30850, abs=1e-4)
    ci = clopper_pearson(10, 10, 0.95)
    assert ci.high == 1.0 and ci.low == pytest.approx(0.69150, abs=1e-4)
    ci = clopper_pearson(480, 600, 0.95)
    assert ci.low == pytest.approx(0.7656, abs=5e-4) and ci.high == pytest.approx(0.8312,
                                                                                    abs=5e-4)


def test_empirical_bernstein_contains_mean_and_shrinks() -> None:
    xs = [10.0 + (i % 5) for i in range(400)]
    ci = empirical_bernstein(xs, 8.0, 40.0, 0.1)
    mean = sum(xs) / len(xs)
    assert ci.low < mean < ci.high
    wide = empirical_bernstein(xs[:40], 8.0, 40.0, 0.1)
    assert wide.high - wide.low > ci.high - ci.low
    assert not math.isnan(ci.low)


def _sim(costs: list[int], failures: int = 0) -> Simulation:
    import numpy as np

    n = len(costs) + failures
    success = np.array([True] * len(costs) + [False] * failures)
    steps = np.array(costs + [300] * failures, dtype=np.int64)
    cause = [""] * len(costs) + ["collision"] * failures
    return Simulation(n, success, steps, cause, False, 300)


def test_cost_bound_known_values() -> None:
    """F g in the four rooms: a = 24. Costs 30 x 15, 50 x 3, 80 x 2: above 2a = 48
    are 5, above 3a = 72 are 2, above 4a = 96 none, so k = 4, b = 96, eps = 4.8,
    n = 20, delta = 2 exp(-2 * 20 * 4.8^2 / 72^2) (capped at 1)."""
    from moprl.control.report import cost_bound

    w = load_world("four-rooms")
    dfa = compile("F g", letters=w.letters)
    out = cost_bound(w, dfa, _sim([30] * 15 + [50] * 3 + [80] * 2)).to_json()
    assert out["lower"] == 24 and out["k"] == 4 and out["upper"] == 96.0
    assert out["above"] == {"2a": 5, "3a": 2, "4a": 0}
    assert out["n"] == 20 and out["epsilon"] == pytest.approx(4.8)
    assert out["delta"] == 1.0  # 2 exp(-0.1778) = 1.67, capped
    assert out["mean"] == pytest.approx((30 * 15 + 50 * 3 + 80 * 2) / 20)
    # 600 successes of 30 steps: k = 2 (nothing above 2a), b = 48, eps = 2.4
    bound = cost_bound(w, dfa, _sim([30] * 600))
    assert bound.empirical_bernstein is not None and bound.empirical_bernstein.low <= 30.0
    out = bound.to_json()
    assert out["k"] == 2 and out["upper"] == 48.0 and out["n"] == 600
    assert out["delta"] == pytest.approx(2 * math.exp(-2 * 600 * 2.4**2 / 24**2))
    assert out["empirical_bernstein"]["low"] <= 30.0 <= out["empirical_bernstein"]["high"]


def test_run_report_known_values() -> None:
    """480 of 600 episodes succeed: Hoeffding delta 2 exp(-3), interval 0.8 +- 0.05,
    Clopper-Pearson [0.7656, 0.8312]; an estimate of 0.85 lies outside it."""
    from moprl.control.report import path_report

    w = load_world("four-rooms")
    dfa = compile("F g", letters=w.letters)
    sim = _sim([30] * 480, failures=120)
    report = path_report("F g", ["a", "b"], (0.85, 29.0), w, dfa, sim, choice="safest")
    assert report.measured.success == 0.8 and not report.estimate_inside_clopper_pearson
    rep = report.to_json()
    assert rep["choice"] == "safest" and rep["path"] == ["a", "b"]
    assert "choice" not in path_report("F g", ["a"], (0.8, 29.0), w, dfa, sim).to_json()
    assert rep["measured"]["success"] == 0.8 and rep["measured"]["successes"] == 480
    assert rep["measured"]["failures"]["collision"] == 120
    assert rep["hoeffding"]["delta"] == pytest.approx(2 * math.exp(-3))
    assert (rep["hoeffding"]["low"], rep["hoeffding"]["high"]) == pytest.approx((0.75, 0.85))
    assert rep["clopper_pearson"]["low"] == pytest.approx(0.7656, abs=5e-4)
    assert rep["clopper_pearson"]["high"] == pytest.approx(0.8312, abs=5e-4)
    assert rep["estimate_inside_clopper_pearson"] is False
    assert rep["cost_bound"]["n"] == 480 and rep["cost_bound"]["upper"] == 48.0


@pytest.mark.parametrize("n", [1, 2, 3, 10, 600])
@pytest.mark.parametrize("confidence", [1e-3, 0.5, 0.9, 0.95, 1 - 1e-9])
def test_clopper_pearson_at_its_edges(n: int, confidence: float) -> None:
    """For k in {0, 1, n-1, n}: the ends are where the binomial tails equal
    alpha / 2 (the definition, checked with scipy's binomial, not the beta quantiles
    the code uses), ``k = 0`` gives low 0 and ``k = n`` high 1, the interval holds
    k / n, and it mirrors under k -> n - k."""
    from scipy.stats import binom

    alpha = 1 - confidence
    for k in sorted({0, 1, n - 1, n} & set(range(n + 1))):
        ci = clopper_pearson(k, n, confidence)
        assert 0.0 <= ci.low <= k / n <= ci.high <= 1.0 and ci.confidence == confidence
        if k == 0:
            assert ci.low == 0.0
            assert ci.high == pytest.approx(1 - (alpha / 2) ** (1 / n), rel=1e-6)
        else:
            assert binom.sf(k - 1, n, ci.low) == pytest.approx(alpha / 2, rel=1e-5, abs=1e-12)
        if k == n:
            assert ci.high == 1.0
            assert ci.low == pytest.approx((alpha / 2) ** (1 / n), rel=1e-6)
        else:
            assert binom.cdf(k, n, ci.high) == pytest.approx(alpha / 2, rel=1e-5, abs=1e-12)
        mirror = clopper_pearson(n - k, n, confidence)
        assert mirror.low == pytest.approx(1 - ci.high, abs=1e-8)
        assert mirror.high == pytest.approx(1 - ci.low, abs=1e-8)


def test_intervals_widen_with_confidence_and_refuse_nonsense() -> None:
    from moprl.errors import MoprlError
    from moprl.guarantees.bounds import hoeffding_interval

    narrow, wide = clopper_pearson(3, 10, 0.5), clopper_pearson(3, 10, 0.999)
    assert wide.low < narrow.low < 0.3 < narrow.high < wide.high
    for bad in (0.0, 1.0, -0.1, 1.5, math.nan):
        with pytest.raises(MoprlError):
            clopper_pearson(3, 10, bad)
    for k, n in ((-1, 10), (11, 10), (0, 0)):
        with pytest.raises(MoprlError):
            clopper_pearson(k, n)
    assert hoeffding_delta(1000, 0.05) == pytest.approx(2 * math.exp(-5.0))
    assert hoeffding_delta(1, 0.05) == 1.0  # 2 e^(-0.005) > 1: capped
    assert hoeffding_epsilon(1, 1 - 1e-12) == pytest.approx(math.sqrt(math.log(2) / 2))
    assert hoeffding_episodes(0.5, 0.5) == 3  # ln(4) / 0.5 = 2.77
    low = hoeffding_interval(0.0, 600, 0.05)
    high = hoeffding_interval(1.0, 600, 0.05)
    assert (low.low, low.high) == (0.0, 0.05) and (high.low, high.high) == (0.95, 1.0)
    for args in ((0, 0.05), (600, 0.0), (600, -1.0)):
        with pytest.raises(MoprlError):
            hoeffding_delta(*args)
    for delta in (0.0, 1.0):
        with pytest.raises(MoprlError):
            hoeffding_epsilon(600, delta)


def test_empirical_bernstein_at_its_edges() -> None:
    from moprl.errors import MoprlError

    same = empirical_bernstein([12.0] * 50, 10.0, 40.0, 0.1)  # no variance: range term only
    half = 7.0 * 30.0 * math.log(40.0) / (3.0 * 49)
    assert same.low == pytest.approx(max(10.0, 12.0 - half))
    assert same.high == pytest.approx(12.0 + half)
    two = empirical_bernstein([10.0, 40.0], 10.0, 40.0, 0.1)
    assert (two.low, two.high) == (10.0, 40.0)  # clipped to the range
    for delta in (0.0, 1.0, 2.0):
        with pytest.raises(MoprlError):
            empirical_bernstein([1.0, 2.0], 0.0, 3.0, delta)
    with pytest.raises(MoprlError):
        empirical_bernstein([1.0], 0.0, 3.0, 0.1)
