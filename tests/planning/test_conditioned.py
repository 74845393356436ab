"""The model in which a subtask's success depends on the one before it."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.planning import HlmError, conditioned, hlm_from_dict, plan
from moprl.planning.hlm import Hlm
from moprl.tasks import Formula
from tests.planning.strategies import ATOMS, hlm_docs, tasks
from tests.tasks.strategies import formulas


def front(hlm: Hlm, f: Formula, algorithm: str = "boa") -> list[tuple[float, float]]:
    return [(p.cost, p.success) for p in plan(hlm, f, algorithm).paths]


def same(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> bool:
    return len(a) == len(b) and all(
        math.isclose(x[0], y[0], rel_tol=1e-9, abs_tol=1e-12)
        and math.isclose(x[1], y[1], rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(a, b,
                                                                                 strict=True))


@settings(max_examples=120, deadline=None)
@given(hlm_docs(), tasks(formulas(atoms=ATOMS, max_depth=3)))
def test_without_pairs_the_front_is_the_models(doc: dict[str, object], f: Formula) -> None:
    """No pairs: the same subtask sequences with the same statistics, so the same
    front; paths name the original subtasks and places, and each is a walk of the
    original model whose values add up."""
    base = hlm_from_dict(doc)
    cond = conditioned(base, {})
    assert same(front(cond, f), front(base, f))
    edges = {e.name: e for e in base.edges}
    for p in plan(cond, f).paths:
        assert p.vertices[0] == base.start and len(p.vertices) == len(p.subtasks) + 1
        for i, name in enumerate(p.subtasks):
            e = edges[name]
            assert (e.source, e.target) == (p.vertices[i], p.vertices[i + 1])
        assert math.isclose(p.cost, sum(edges[n].cost for n in p.subtasks), abs_tol=1e-9)
        assert math.isclose(p.success, math.prod(edges[n].success for n in p.subtasks),
                            rel_tol=1e-9)


@st.composite
def with_pairs(draw: st.DrawFn) -> tuple[dict[str, object], dict[tuple[str, str], float]]:
    doc = draw(hlm_docs())
    subs = doc["subtasks"]
    assert isinstance(subs, list)
    chains = [(a["name"], b["name"]) for a in subs for b in subs if a["to"] == b["from"]]
    chosen = draw(st.lists(st.sampled_from(chains), unique=True, max_size=6)) if chains else []
    values = st.one_of(st.sampled_from([0.0, 0.3, 1.0]), st.floats(0.05, 1.0))
    return doc, {pair: draw(values) for pair in chosen}


@settings(max_examples=120, deadline=None)
@given(with_pairs(), tasks(formulas(atoms=ATOMS, max_depth=3)))
def test_pairs_set_the_success_of_what_follows(case: tuple[dict[str, object],
                                                           dict[tuple[str, str], float]],
                                               f: Formula) -> None:
    """Each returned path's success is the product of its subtasks' successes with
    the pair's value wherever a pair is given for two consecutive subtasks (its own
    value at the start and after anything else); a pair of value 0 never occurs;
    BOA* and Martins agree with brute force on the conditioned model."""
    doc, pairs = case
    base = hlm_from_dict(doc)
    cond = conditioned(base, pairs)
    edges = {e.name: e for e in base.edges}
    result = plan(cond, f)
    for p in result.paths:
        value = 1.0
        for i, name in enumerate(p.subtasks):
            key = (p.subtasks[i - 1], name) if i else None
            value *= pairs[key] if key in pairs else edges[name].success
        assert math.isclose(p.success, value, rel_tol=1e-9)
        assert all(pairs.get(pair, 1.0) > 0 for pair in zip(p.subtasks, p.subtasks[1:],
                                                           strict=False))
        assert math.isclose(math.prod(p.edge_success), p.success, rel_tol=1e-9)
    points = [(p.cost, p.success) for p in result.paths]
    assert same(points, front(cond, f, "martins"))
    try:
        brute = front(cond, f, "brute")
    except RuntimeError as exc:  # the line graph has too many simple paths to list
        assert "too many paths" in str(exc)
    else:
        assert same(points, brute)


def test_a_better_second_subtask_changes_the_plan() -> None:
    """Two ways to b: x is cheap, y dear; from b, z goes on. z is reliable after y
    only, which makes y the safer way although it is worse on its own."""
    base = hlm_from_dict({"start": "s", "start_labels": [], "subtasks": [
        {"name": "x", "from": "s", "to": "b", "labels": ["b"], "success": 0.9, "cost": 1},
        {"name": "y", "from": "s", "to": "b", "labels": ["b"], "success": 0.85, "cost": 2},
        {"name": "z", "from": "b", "to": "g", "labels": ["g"], "success": 0.8, "cost": 1}]})
    plain = plan(base, "F g").paths
    assert [p.subtasks for p in plain] == [("x", "z")]
    cond = conditioned(base, {("y", "z"): 1.0})
    paths = plan(cond, "F g").paths
    assert [p.subtasks for p in paths] == [("x", "z"), ("y", "z")]
    assert [p.success for p in paths] == pytest.approx([0.72, 0.85])
    assert paths[1].vertices == ("s", "b", "g") and paths[1].edges == ("y", "z after y")


def test_bad_pairs_are_refused() -> None:
    base = hlm_from_dict({"start": "s", "subtasks": [
        {"name": "x", "from": "s", "to": "b", "success": 0.9, "cost": 1},
        {"name": "z", "from": "b", "to": "g", "success": 0.8, "cost": 1}]})
    with pytest.raises(HlmError, match="no subtask 'x' right after 'z'"):
        conditioned(base, {("z", "x"): 0.5})
    with pytest.raises(HlmError, match="outside"):
        conditioned(base, {("x", "z"): 1.5})
    clash = hlm_from_dict({"start": "s", "subtasks": [
        {"name": "x", "from": "s", "to": "b", "success": 0.9, "cost": 1},
        {"name": "w", "from": "b", "to": "b after x", "success": 0.9, "cost": 1}]})
    with pytest.raises(HlmError, match="is taken"):
        conditioned(clash, {})
