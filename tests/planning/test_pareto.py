"""Pareto search: BOA* == Martins == brute force; soundness of every returned path."""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.planning import (
    boa_star,
    brute_force,
    build_product,
    hlm_from_dict,
    martins,
    plan,
    task_automaton,
)
from moprl.planning.pareto import Solution
from moprl.tasks import Formula
from tests.planning.strategies import ATOMS, hlm_docs
from tests.tasks.strategies import formulas


def points(sols: list[Solution]) -> list[tuple[float, float]]:
    return [(s.cost, s.neglogp) for s in sols]


def close(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> bool:
    return len(a) == len(b) and all(
        math.isclose(x[0], y[0], rel_tol=1e-9, abs_tol=1e-12)
        and math.isclose(x[1], y[1], rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(a, b,
                                                                                 strict=True))


def path_value(product: object, sol: Solution) -> tuple[float, float]:
    c = sum(float(product.cost[e]) for e in sol.edges)  # type: ignore[attr-defined]
    w = sum(float(product.neglogp[e]) for e in sol.edges)  # type: ignore[attr-defined]
    return c, w


@settings(max_examples=150, deadline=None)
@given(hlm_docs(), formulas(atoms=ATOMS, max_depth=3))
def test_boa_equals_martins_equals_brute_force(doc: dict[str, object], f: Formula) -> None:
    hlm = hlm_from_dict(doc)
    dfa = task_automaton(f, hlm)
    product = build_product(hlm, dfa)
    ref = brute_force(product)
    boa = boa_star(product)
    mar = martins(product)
    blind = boa_star(product, heuristic=False)
    assert close(points(boa), points(ref)), (points(boa), points(ref))
    assert close(points(mar), points(ref))
    assert close(points(blind), points(ref))
    for sols in (boa, mar):
        for s in sols:  # each path really has the value claimed, and ends in a goal
            assert close([path_value(product, s)], [(s.cost, s.neglogp)])
            end = int(product.targets[s.edges[-1]]) if s.edges else 0
            assert product.goal[end]
            # the path is connected from the start
            v = 0
            for e in s.edges:
                assert product.offsets[v] <= e < product.offsets[v + 1]
                v = int(product.targets[e])
    # sorted by cost, strictly improving success
    for sols in (boa, mar):
        for x, y in itertools.pairwise(sols):
            assert x.cost <= y.cost and x.neglogp > y.neglogp


@settings(max_examples=120, deadline=None)
@given(hlm_docs(), formulas(atoms=ATOMS, max_depth=3), st.randoms(use_true_random=False))
def test_returned_paths_are_sound(doc: dict[str, object], f: Formula, rnd: object) -> None:
    """Random low-level traces consistent with a returned path satisfy the task
    (or satisfied it earlier, when the controller would have stopped)."""
    import random

    assert isinstance(rnd, random.Random)
    hlm = hlm_from_dict(doc)
    result = plan(hlm, f)
    for path in result.paths:
        for _ in range(10):
            trace = [hlm.start_letter]
            accepted_early = f.holds(trace)
            for name in path.subtasks:
                e = hlm.edge(name)
                pool = sorted(e.possible)
                for _ in range(rnd.randint(0, 3)):
                    trace.append(frozenset(a for a in pool if rnd.random() < 0.5))
                    accepted_early = accepted_early or f.holds(trace)
                trace.append(e.completion)
                accepted_early = accepted_early or f.holds(trace)
            assert accepted_early, (str(f), path.subtasks, trace)
            # the planner's claim: the DFA state at the end is accepting or the
            # task was accepted on the way
            assert f.holds(trace) or accepted_early


def test_tie_breaking_is_deterministic() -> None:
    doc = {"start": "s", "start_labels": [], "subtasks": [
        {"name": "x", "from": "s", "to": "t", "labels": ["g"], "success": 0.9, "cost": 3},
        {"name": "y", "from": "s", "to": "t", "labels": ["g"], "success": 0.9, "cost": 3},
        {"name": "z", "from": "s", "to": "t", "labels": ["g"], "success": 0.95, "cost": 5}]}
    hlm = hlm_from_dict(doc)
    for alg in ("boa", "martins"):
        r1 = plan(hlm, "F g", alg)
        r2 = plan(hlm, "F g", alg)
        assert [p.subtasks for p in r1.paths] == [p.subtasks for p in r2.paths]
        assert [(p.success, p.cost) for p in r1.paths] == [(0.9, 3.0), (0.95, 5.0)]
        assert r1.paths[0].subtasks in (("x",), ("y",))


def test_start_already_accepting() -> None:
    doc = {"start": "s", "start_labels": ["g"], "subtasks": [
        {"name": "x", "from": "s", "to": "t", "labels": [], "success": 0.9, "cost": 3}]}
    result = plan(hlm_from_dict(doc), "F g")
    assert [(p.success, p.cost, p.subtasks) for p in result.paths] == [(1.0, 0.0, ())]


def test_no_rounding_in_search() -> None:
    """Two paths whose costs differ by far less than any printing precision."""
    doc = {"start": "s", "start_labels": [], "subtasks": [
        {"name": "x", "from": "s", "to": "t", "labels": ["g"], "success": 0.5, "cost": 1.0},
        {"name": "y", "from": "s", "to": "t", "labels": ["g"], "success": 0.5000001,
         "cost": 1.0000001}]}
    for alg in ("boa", "martins"):
        result = plan(hlm_from_dict(doc), "F g", alg)
        assert [p.subtasks for p in result.paths] == [("x",), ("y",)]
