"""PAC guarantees for measured success and cost (pure functions).

Success (Bernoulli, n episodes, k successes, p̂ = k / n):

- two-sided Hoeffding, as the thesis uses it (section 3.5):
  ``P(|p̂ - p| >= eps) <= delta = 2 exp(-2 n eps^2)``; so ``n = 600, eps = 0.05`` gives
  ``delta = 2 e^-3 ≈ 0.0996`` (confidence 0.90), and the episodes needed for
  (eps, delta) are ``n = ceil(ln(2 / delta) / (2 eps^2))`` (600 for 0.05, 0.1);
- Clopper-Pearson exact interval at confidence ``1 - alpha``:
  ``[Beta(alpha/2; k, n-k+1), Beta(1-alpha/2; k+1, n-k)]`` (0 and 1 at the ends).

Cost (mean of n successful episodes' costs, each in [a, b]):

- the thesis's bound: Hoeffding for bounded variables,
  ``P(|mean - mu| >= eps) <= 2 exp(-2 n eps^2 / (b - a)^2)`` with ``a`` the
  obstacle-free shortest cost of the task and ``eps = 0.05 b``;
- the empirical-Bernstein interval (Maurer & Pontil, 2009, Theorem 4, two-sided):
  ``mean ± (sqrt(2 V ln(4/delta) / n) + 7 (b - a) ln(4/delta) / (3 (n - 1)))`` with
  ``V`` the sample variance.
"""

from __future__ import annotations

from moprl.guarantees.bounds import (
    Interval,
    clopper_pearson,
    empirical_bernstein,
    hoeffding_cost_delta,
    hoeffding_delta,
    hoeffding_episodes,
    hoeffding_epsilon,
    hoeffding_interval,
)

__all__ = [
    "Interval",
    "clopper_pearson",
    "empirical_bernstein",
    "hoeffding_cost_delta",
    "hoeffding_delta",
    "hoeffding_episodes",
    "hoeffding_epsilon",
    "hoeffding_interval",
]

