"""PAC bounds against known values; the thesis's obstacle-free task costs."""

from __future__ import annotations

import math

import pytest

from moprl.guarantees import (
    clopper_pearson,
    empirical_bernstein,
    hoeffding_delta,
    hoeffding_episodes,
    hoeffding_epsilon,
    shortest_task_cost,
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


@pytest.mark.parametrize(("world", "task", "cost"), [
    ("four-rooms", "F p | F g", 16), ("four-rooms", "F (g & F p)", 42),
    ("four-rooms", "F g", 24), ("four-rooms", "F g & G !r3", 24),
    ("four-rooms", "F (g & F (p & F (g & F start)))", 84),
    ("nine-rooms", "F g | F y", 26), ("nine-rooms", "(!R4 U p) & (!R7 U g)", 63),
    ("nine-rooms", "F y & F c & F p & F g", 92),
])
def test_obstacle_free_costs_match_thesis(world: str, task: str, cost: int) -> None:
    w = load_world(world)
    assert shortest_task_cost(w, compile(task, letters=w.letters)) == cost


def test_unsatisfiable_and_immediate() -> None:
    w = load_world("four-rooms")
    assert shortest_task_cost(w, compile("G !r1", letters=w.letters)) is None
    assert shortest_task_cost(w, compile("F start", letters=w.letters)) == 0
