"""High-level models from worlds and JSON; the product rule on the thesis's world."""

from __future__ import annotations

import json

import pytest

from moprl.planning import HlmError, hlm_from_world, loads_hlm, plan
from moprl.subtasks import generate
from moprl.world import load_world


def four_rooms_hlm(overrides: dict[str, tuple[float, float]] | None = None) -> object:
    world = load_world("four-rooms")
    subs = generate(world)
    stats = {s.name: (0.95, 8.0) for s in subs}
    stats.update(overrides or {})
    return hlm_from_world(world, subs, stats)


def test_world_hlm_letters() -> None:
    hlm = four_rooms_hlm()
    assert hlm.start == "start" and hlm.start_letter == {"start", "r1"}
    e = hlm.edge("start->d1")
    assert e.completion == {"d1"}
    assert set(e.before or ()) == {frozenset({"r1"}), frozenset({"r1", "start"})}
    assert sorted(hlm.vertices) == sorted(["start", "d1", "d2", "d3", "d4", "p", "g"])


def test_choice_task_returns_both_routes() -> None:
    """The thesis's motivating example: F g | F p. The short route to p through the
    crowded room 2 is cheap but risky; the route to g through room 3 is safer."""
    hlm = four_rooms_hlm({
        "start->d1": (0.97, 8.0), "d1->p": (0.55, 8.0),           # r2: 2 obstacles
        "start->d2": (0.97, 8.0), "d2->d4": (0.97, 8.0), "d4->g": (0.96, 9.0),
        "d1->d3": (0.55, 9.0), "d3->g": (0.96, 9.0), "d3->p": (0.55, 8.0),
    })
    result = plan(hlm, "F g | F p")
    routes = {p.subtasks: (round(p.success, 4), p.cost) for p in result.paths}
    assert ("start->d1", "d1->p") in routes  # cheapest: 16 steps
    assert ("start->d2", "d2->d4", "d4->g") in routes  # safest
    assert result.cheapest().subtasks == ("start->d1", "d1->p")
    assert result.safest().subtasks == ("start->d2", "d2->d4", "d4->g")
    assert result.product.size == "7x16"


def test_avoid_r3_never_uses_r3_areas() -> None:
    world = load_world("four-rooms")
    hlm = four_rooms_hlm()
    result = plan(hlm, "F g & G !r3")
    assert result.paths
    r3 = set(world.room_cells("r3"))
    for path in result.paths:
        for name in path.subtasks:
            sub = hlm.subtasks[name]
            assert not any(c in r3 for c in sub.area_cells(world)), name


def test_reach_avoid_unsat_explains() -> None:
    result = plan(four_rooms_hlm(), "F g & G !r1")
    assert not result.satisfiable
    assert "violates the task" in result.explain()
    result = plan(four_rooms_hlm(), "F g & G !r2 & G !r3")
    assert not result.satisfiable
    assert "{r2}" in result.explain() or "{r3}" in result.explain()
    # picking from an empty front says why, instead of an IndexError
    from moprl.errors import Unsatisfiable

    for pick in (result.safest, result.cheapest):
        with pytest.raises(Unsatisfiable, match="no path to pick"):
            pick()


def test_task_sizes_on_four_rooms() -> None:
    hlm = four_rooms_hlm()
    assert plan(hlm, "F g").product.size == "7x18"
    # the thesis's 13x36: p is excluded from the areas of d1->d3 and d3->d1, so
    # they are usable from the initial state (p cannot occur before completion);
    # p->d1 and p->d3 start on p, whose letter advances the task at once
    result = plan(hlm, "F (p & F g)")
    assert result.product.size == "13x36"
    q0 = result.dfa.step(result.dfa.initial, hlm.start_letter)
    blocked = {hlm.edges[i].name for i in range(len(hlm.edges))
               if not result.product.usable[i, q0]}
    assert blocked == {"p->d1", "p->d3"}


def test_zero_success_subtasks_left_out() -> None:
    hlm = four_rooms_hlm({"start->d1": (0.0, 0.0)})
    assert "start->d1" not in {e.name for e in hlm.edges}


GOOD = {"start": "s0", "start_labels": ["start"], "subtasks": [
    {"name": "a", "from": "s0", "to": "s1", "labels": ["d1"], "possible": ["r1"],
     "success": 0.93, "cost": 7.5}]}


@pytest.mark.parametrize(("change", "needle"), [
    (lambda d: d["subtasks"][0].update(success=0.0), "outside (0, 1]"),
    (lambda d: d["subtasks"][0].update(success=1.5), "outside (0, 1]"),
    (lambda d: d["subtasks"][0].update(cost=-1), "must be finite and >= 0"),
    (lambda d: d["subtasks"].append(dict(d["subtasks"][0])), "duplicate subtask name"),
    (lambda d: d.update(start="nowhere"), "unknown start vertex"),
    (lambda d: d["subtasks"][0].pop("to"), "missing 'to'"),
    (lambda d: d["subtasks"][0].update(labels="d1"), "labels must be a list"),
    (lambda d: d["subtasks"][0].update(success="high"), "success must be a number"),
    (lambda d: d.update(extra=1), "unknown key"),
])
def test_hlm_validation(change: object, needle: str) -> None:
    doc = json.loads(json.dumps(GOOD))
    change(doc)  # type: ignore[operator]
    with pytest.raises(HlmError) as info:
        loads_hlm(json.dumps(doc), "h.json")
    assert needle in str(info.value)


def test_malformed_json() -> None:
    with pytest.raises(HlmError, match=r"h.json:1:\d+: invalid JSON"):
        loads_hlm("{not json", "h.json")
