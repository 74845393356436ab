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
from moprl.tasks import Formula, parse
from tests.planning.strategies import ATOMS, hlm_docs, tasks
from tests.tasks.strategies import formulas


def points(sols: list[Solution]) -> list[tuple[float, float]]:
    return [(s.cost, s.neglogp) for s in sols]


def close(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> bool:
    return len(a) == len(b) and all(
        math.isclose(x[0], y[0], rel_tol=1e-9, abs_tol=1e-12)
        and math.isclose(x[1], y[1], rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(a, b,
                                                                                 strict=True))


def reference_front(product: object) -> list[tuple[float, float]]:
    """The Pareto front by definition, sharing no code with the searches: every
    simple path from the start to a goal (depth first), then the points that no
    other point beats on one objective while tying or beating it on the other
    (ties within a relative 1e-9 counted once), sorted by cost."""
    offsets = [int(v) for v in product.offsets]  # type: ignore[attr-defined]
    targets = [int(v) for v in product.targets]  # type: ignore[attr-defined]
    cost = [float(v) for v in product.cost]  # type: ignore[attr-defined]
    nlp = [float(v) for v in product.neglogp]  # type: ignore[attr-defined]
    goal = [bool(v) for v in product.goal]  # type: ignore[attr-defined]
    if not goal:
        return []
    values: list[tuple[float, float]] = []
    stack = [(0, 0.0, 0.0, frozenset({0}))]
    while stack:
        v, c, w, seen = stack.pop()
        if goal[v]:
            values.append((c, w))
            continue
        for e in range(offsets[v], offsets[v + 1]):
            t = targets[e]
            if t not in seen:
                stack.append((t, c + cost[e], w + nlp[e], seen | {t}))

    def le(a: float, b: float) -> bool:
        return a <= b + 1e-9 * max(abs(a), abs(b))

    def lt(a: float, b: float) -> bool:
        return not le(b, a)

    front: list[tuple[float, float]] = []
    for p in sorted(values):
        beaten = any((le(q[0], p[0]) and lt(q[1], p[1])) or (lt(q[0], p[0]) and le(q[1], p[1]))
                     for q in values)
        if not beaten and not any(le(q[0], p[0]) and le(p[0], q[0]) and le(q[1], p[1])
                                  and le(p[1], q[1]) for q in front):
            front.append(p)
    return front


def path_value(product: object, sol: Solution) -> tuple[float, float]:
    c = sum(float(product.cost[e]) for e in sol.edges)  # type: ignore[attr-defined]
    w = sum(float(product.neglogp[e]) for e in sol.edges)  # type: ignore[attr-defined]
    return c, w


@settings(max_examples=150, deadline=None)
@given(hlm_docs(), tasks(formulas(atoms=ATOMS, max_depth=3)))
def test_boa_equals_martins_equals_brute_force(doc: dict[str, object], f: Formula) -> None:
    hlm = hlm_from_dict(doc)
    dfa = task_automaton(f, hlm)
    product = build_product(hlm, dfa)
    ref = brute_force(product)
    assert close(points(ref), reference_front(product))
    boa = boa_star(product)
    mar = martins(product)
    blind = boa_star(product, heuristic=False)
    textbook = martins(product, heuristic=False)
    assert close(points(boa), points(ref)), (points(boa), points(ref))
    assert close(points(mar), points(ref))
    assert close(points(blind), points(ref))
    assert close(points(textbook), points(ref))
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


def _check_sound(hlm: object, f: Formula, rnd: object) -> int:
    """Every returned path, under every way of passing at most one before-completion
    letter per subtask (exhaustively, up to 4,000 combinations) and under random
    longer ones, gives a trace that satisfies the task by the direct semantics at
    its end or earlier (where the controller stops). Returns the paths checked."""
    import random

    assert isinstance(rnd, random.Random)
    result = plan(hlm, f)  # type: ignore[arg-type]
    start = hlm.start_letter  # type: ignore[attr-defined]

    def satisfied(steps: list[list[frozenset[str]]]) -> bool:
        trace = [start]
        if f.holds(trace):
            return True
        for letters in steps:
            for lt in letters:
                trace.append(lt)
                if f.holds(trace):
                    return True
        return False

    for path in result.paths:
        edges = [hlm.edge(n) for n in path.subtasks]  # type: ignore[attr-defined]
        befores = [e.letters_before(f.atoms | e.possible | e.completion) for e in edges]
        options = [[[]] + [[lt] for lt in b] for b in befores]
        for n, combo in enumerate(itertools.product(*options)):
            if n >= 4000:
                break
            steps = [[*pre, e.completion] for pre, e in zip(combo, edges, strict=True)]
            assert satisfied(steps), (str(f), path.subtasks, steps)
        for _ in range(10):
            steps = [[rnd.choice(b) for _ in range(rnd.randint(0, 3)) if b] + [e.completion]
                     for b, e in zip(befores, edges, strict=True)]
            assert satisfied(steps), (str(f), path.subtasks, steps)
    return len(result.paths)


@settings(max_examples=120, deadline=None)
@given(hlm_docs(), formulas(atoms=ATOMS, max_depth=3), st.randoms(use_true_random=False))
def test_returned_paths_are_sound(doc: dict[str, object], f: Formula, rnd: object) -> None:
    _check_sound(hlm_from_dict(doc), f, rnd)


#: Tasks whose safety part a before-completion letter can break without rejecting
#: at once (so a rule that only refuses immediately violating letters is unsound).
TEMPLATES = ("F {t} & G ({x} -> X {y})", "F {t} & G !{x}", "!{x} U {t}",
             "F ({t} & X !{x})", "F {t} & G ({x} -> X[!] {y})", "F ({x} & F {t}) & G !{y}")


@settings(max_examples=200, deadline=None)
@given(hlm_docs(), st.sampled_from(TEMPLATES), st.permutations(ATOMS),
       st.randoms(use_true_random=False))
def test_paths_sound_on_tasks_with_delayed_violations(doc: dict[str, object], template: str,
                                                      atoms: list[str], rnd: object) -> None:
    t, x, y = atoms[:3]
    f = parse(template.format(t=t, x=x, y=y))
    _check_sound(hlm_from_dict(doc), f, rnd)


def test_delayed_violation_is_refused() -> None:
    """The known case: F g & G (a -> X b) with a subtask that may pass {a} before it
    completes on {g}: start, {a}, {g} violates the task, so no path uses it."""
    doc = {"start": "s", "start_labels": [], "subtasks": [
        {"name": "risky", "from": "s", "to": "t", "labels": ["g"], "possible": ["a", "b"],
         "success": 0.99, "cost": 1.0},
        {"name": "clean", "from": "s", "to": "t", "labels": ["g"], "possible": [],
         "success": 0.5, "cost": 9.0}]}
    result = plan(hlm_from_dict(doc), "F g & G (a -> X b)")
    assert [p.subtasks for p in result.paths] == [("clean",)]


@st.composite
def layered_docs(draw: st.DrawFn) -> dict[str, object]:
    """Layers of vertices joined by parallel edges that trade cost for success
    (cheap-risky vs dear-safe, with exact ties): many non-dominated labels per
    vertex that later labels dominate, what Martins' sorted label lists handle."""
    layers = draw(st.integers(2, 5))
    width = draw(st.integers(1, 3))
    subtasks = []
    names = [["s"]] + [[f"l{i}_{j}" for j in range(width)] for i in range(1, layers)] + [["t"]]
    k = 0
    for i in range(len(names) - 1):
        for a in names[i]:
            for b in names[i + 1]:
                for _ in range(draw(st.integers(1, 3))):
                    level = draw(st.integers(0, 4))
                    cost = draw(st.sampled_from([1.0 + level, 1.0 + level + 0.5,
                                                 draw(st.floats(0.0, 10.0))]))
                    success = draw(st.sampled_from([0.5 + 0.1 * level, 0.55 + 0.1 * level,
                                                    draw(st.floats(0.3, 1.0))]))
                    subtasks.append({"name": f"e{k}", "from": a, "to": b,
                                     "labels": ["g"] if b == "t" else [], "possible": [],
                                     "success": success, "cost": cost})
                    k += 1
    return {"start": "s", "start_labels": [], "subtasks": subtasks}


@settings(max_examples=150, deadline=None)
@given(layered_docs())
def test_martins_on_real_trade_offs(doc: dict[str, object]) -> None:
    hlm = hlm_from_dict(doc)
    product = build_product(hlm, task_automaton("F g", hlm))
    ref = reference_front(product)
    for sols in (martins(product), martins(product, heuristic=False), boa_star(product),
                 brute_force(product)):
        assert close(points(sols), ref), (points(sols), ref)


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


def _synthetic(world: object, seed: int = 0) -> object:
    import numpy as np

    from moprl.planning import hlm_from_world
    from moprl.subtasks import generate

    subs = generate(world)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    stats = {s.name: (float(rng.uniform(0.75, 1.0)), float(rng.uniform(4.0, 14.0)))
             for s in subs}
    return hlm_from_world(world, subs, stats)  # type: ignore[arg-type]


def test_ordering_tasks_4_and_5_have_fronts() -> None:
    """Table 5.6 tests 4 and 5: with the rooms' other waypoints outside each room
    subtask's area, a path that visits every door exists; both searches agree."""
    from moprl.world import load_world

    hlm = _synthetic(load_world("four-rooms"))
    for task in ("F g & F start & F p & F d1 & F d2",
                 "F g & F start & F p & F d1 & F d2 & F d3 & F d4"):
        boa = plan(hlm, task)  # type: ignore[arg-type]
        mar = plan(hlm, task, "martins")  # type: ignore[arg-type]
        assert boa.paths, task
        assert close([(p.cost, p.success) for p in boa.paths],
                     [(p.cost, p.success) for p in mar.paths])
        for p in boa.paths:  # each path visits every door it must
            visited = {hlm.edge(n).target for n in p.subtasks}  # type: ignore[attr-defined]
            assert {"d1", "d2", "p", "g"} <= visited


def test_martins_equals_boa_on_the_large_world() -> None:
    """The benchmark's 10 x 10-room world (1,014 subtasks, 64-state task)."""
    from moprl.world.generate import rooms_grid

    world = rooms_grid(10, 10, goals={"a": (2, 3), "b": (7, 1), "c": (5, 5), "d": (9, 9),
                                      "e": (0, 8), "f": (8, 4)})
    hlm = _synthetic(world)
    product = build_product(hlm, task_automaton("F a & F b & F c & F d & F e & F f",
                                                hlm))  # type: ignore[arg-type]
    boa, mar = boa_star(product), martins(product)
    assert len(boa) > 20
    assert close(points(mar), points(boa))


def test_excluding_waypoints_only_improves_fronts() -> None:
    """Every Table 5.6 test: the front with the rooms' other waypoints excluded
    weakly dominates, point by point, the front of the same boxes without
    exclusions (fewer letters before completion can only make edges usable)."""
    from dataclasses import replace

    import numpy as np

    from moprl.planning import hlm_from_world
    from moprl.subtasks import generate
    from moprl.world import load_world

    tests = {"four-rooms": ["F g", "F (p & F g)", "F (g & F (p & F (g & F start)))",
                            "F g & F start & F p & F d1 & F d2"],
             "nine-rooms": ["F g & F p & G !R5", "F y & F c & F p & F g",
                            "F y & F c & F p & F g & F d3"]}
    for name, names in tests.items():
        world = load_world(name)
        subs = generate(world)
        rng = np.random.default_rng(1)
        stats = {s.name: (float(rng.uniform(0.75, 1.0)), float(rng.uniform(4.0, 14.0)))
                 for s in subs}
        new = hlm_from_world(world, subs, stats)
        old = hlm_from_world(world, [replace(s, exclude=frozenset()) for s in subs], stats)
        gained = 0
        for task in names:
            after = [(p.cost, p.success) for p in plan(new, task).paths]
            before = [(p.cost, p.success) for p in plan(old, task).paths]
            for c, p in before:
                assert any(c2 <= c + 1e-9 and p2 >= p - 1e-12 for c2, p2 in after), task
            gained += after != before
        assert gained  # the exclusion matters somewhere in each world



#: A model the hypothesis generators produced (test_conditioned, seed 2) on which the
#: depth-first listing ran for hours: (from, to, labels, possible, success, cost).
DENSE = [("v0", "v1", "a", "", .5, 0), ("v0", "v1", "a", "", .5, 1), ("v0", "v1", "a", "", .5, 0),
         ("v0", "v1", "a", "", .5, 1), ("v0", "v1", "a", "", .5, 1), ("v1", "v0", "a", "", .5, 1),
         ("v1", "v0", "a", "", .5, 1), ("v1", "v0", "a", "", .5, 1), ("v0", "v1", "ab", "", .5, 1),
         ("v0", "v1", "ab", "", .5, 1), ("v0", "v1", "ab", "", .278, 10.89),
         ("v1", "v0", "ba", "", .8, 7), ("v1", "v0", "ba", "", .8, 7),
         ("v1", "v0", "ba", "", .877, 10.46), ("v0", "v1", "ab", "", .5, 0),
         ("v0", "v1", "ab", "", .9, 0), ("v0", "v1", "b", "ca", .5, 1),
         ("v0", "v1", "b", "ca", 1, 6), ("v0", "v1", "b", "ca", .6, 3),
         ("v0", "v1", "a", "", 1, 3), ("v0", "v1", "a", "", .5, 1),
         ("v0", "v1", "a", "", .786, 13.32)]
DENSE_PAIRS = {("e7", "e17"): .738, ("e7", "e3"): .583, ("e12", "e21"): .637,
               ("e12", "e8"): 1.0, ("e5", "e19"): 0.0}


def test_brute_force_on_a_dense_multigraph_gives_up_instead_of_running_for_hours() -> None:
    """The simple paths of a dense multigraph's product are too many to list even where
    few reach a goal: the listing says so after a bounded number of steps (or, with
    room enough, agrees with BOA*)."""
    from moprl.planning import conditioned

    doc = {"start": "v0", "start_labels": ["a"], "subtasks": [
        {"name": f"e{i}", "from": a, "to": b, "labels": list(lab), "possible": list(pos),
         "success": p, "cost": float(c)} for i, (a, b, lab, pos, p, c) in enumerate(DENSE)]}
    hlm = conditioned(hlm_from_dict(doc), DENSE_PAIRS)
    product = build_product(hlm, task_automaton("F b & F c", hlm))
    try:
        got = brute_force(product)
    except RuntimeError as exc:
        assert "too many paths" in str(exc)
    else:
        assert close(points(got), points(boa_star(product)))
