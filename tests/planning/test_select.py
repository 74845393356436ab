"""Which subtasks a task can use (planning.select) against walks enumerated by hand."""

from __future__ import annotations

import functools

from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.planning import hlm_from_dict
from moprl.planning.hlm import Hlm
from moprl.planning.product import task_automaton
from moprl.planning.select import useful_subtasks
from moprl.tasks import Formula
from tests.planning.strategies import ATOMS, hlm_docs, tasks
from tests.tasks.strategies import formulas


def walks(hlm: Hlm, f: Formula, bound: int, cost: dict[str, int]) -> set[str]:
    """Every subtask on an accepted walk costing at most ``bound``, over the states
    (vertex, automaton state, steps spent) with the product rule applied edge by edge
    (memoised, so the enumeration stays polynomial whatever the cycles)."""
    dfa = task_automaton(f, hlm)
    q0 = dfa.step(dfa.initial, hlm.start_letter)

    def moves(v: str, q: int, spent: int) -> list[tuple[str, str, int, int]]:
        out = []
        for e in hlm.edges:
            if e.source != v or spent + cost[e.name] > bound:
                continue
            if not all(dfa.step(q, lt) == q or dfa.is_accepting(dfa.step(q, lt))
                       for lt in e.letters_before(dfa.atoms)):
                continue
            q2 = dfa.step(q, e.completion)
            if not dfa.is_rejecting(q2):
                out.append((e.name, e.target, q2, spent + cost[e.name]))
        return out

    @functools.cache
    def finishes(v: str, q: int, spent: int) -> bool:
        if dfa.is_accepting(q):
            return True
        return any(finishes(t, q2, s2) for _, t, q2, s2 in moves(v, q, spent))

    used: set[str] = set()
    if dfa.is_rejecting(q0) or not finishes(hlm.start, q0, 0):
        return used
    seen = {(hlm.start, q0, 0)}
    stack = [(hlm.start, q0, 0)]
    while stack:
        v, q, spent = stack.pop()
        if dfa.is_accepting(q):
            continue
        for name, t, q2, s2 in moves(v, q, spent):
            if finishes(t, q2, s2):
                used.add(name)
                if (t, q2, s2) not in seen:
                    seen.add((t, q2, s2))
                    stack.append((t, q2, s2))
    return used


@settings(max_examples=150, deadline=None)
@given(hlm_docs(max_vertices=4, max_edges=5), tasks(formulas(atoms=ATOMS, max_depth=3)),
       st.sampled_from([0.0, 1.0, 3.0]), st.data())
def test_useful_subtasks_are_those_on_cheap_accepted_walks(doc: dict[str, object], f: Formula,
                                                          slack: float, data: st.DataObject,
                                                          ) -> None:
    hlm = hlm_from_dict(doc)
    cost = {e.name: data.draw(st.integers(1, 3)) for e in hlm.edges}
    got = useful_subtasks(hlm, str(f), slack, {k: float(v) for k, v in cost.items()})
    # the cheapest accepted walk, found by raising the bound (a simple accepted walk
    # costs at most 3 per product vertex, so 3 * 4 vertices * the automaton's states)
    limit = 3 * len(hlm.vertices) * task_automaton(f, hlm).num_states + 1
    best = next((b for b in range(limit + 1) if walks(hlm, f, b, cost)), None)
    if best is None:
        assert got == []
        return
    want = walks(hlm, f, best + int(slack), cost)
    assert set(got) == want
    assert got == [e.name for e in hlm.edges if e.name in want]  # the model's order


def test_the_rooms_prior_keeps_both_ways_of_phi1_with_two_door_subtasks() -> None:
    from moprl.domains.rooms import PHI, ROOMS16, RoomsDomain
    from moprl.planning import hlm_from_domain

    d = RoomsDomain(ROOMS16, longest=2)
    prior = hlm_from_domain(d, {s.name: (1.0, 10.0 * (len(d.geometry(s).chain) - 1))
                                for s in d.subtasks})
    got = useful_subtasks(prior, PHI["phi1"])
    # reach c02 in 20 (two single-door subtasks, or one two-door) or c20 in 20 while
    # avoiding c10's centre: only the two-door subtask that passes beside it
    assert set(got) == {"c00->c01", "c01->c02", "c00->c02@c01", "c00->c20@c10"}
    assert "c00->c10" not in got


class _Ways:
    """Two ways to ``g``: by ``x`` (10 + 10 steps) and by ``y`` (30 + 30)."""

    start, start_letter, atoms = "start", frozenset[str](), ("g", "x", "y")

    def __init__(self) -> None:
        from moprl.domains.base import SubtaskSpec

        def spec(a: str, b: str, cap: int) -> SubtaskSpec:
            return SubtaskSpec(f"{a}->{b}", a, b, labels=frozenset({b}),
                               possible=frozenset(self.atoms) - {b}, max_steps=cap)

        self.subtasks = (spec("start", "x", 10), spec("x", "g", 10), spec("start", "y", 30),
                         spec("y", "g", 30))


class _Run:
    def __init__(self, training: dict[str, dict[str, object]]) -> None:
        self.training = training


def test_train_for_trains_the_ways_round_a_subtask_stopped_at_its_cap() -> None:
    from moprl.planning.select import train_for

    calls: list[list[str]] = []
    stuck = {"x->g"}

    def train(names: list[str]) -> _Run:
        calls.append(list(names))
        return _Run({n: {"stopped": "cap" if n in stuck else "target"} for n in names})

    run, names = train_for(_Ways(), "F g", train)  # type: ignore[arg-type]
    assert calls == [["start->x", "x->g"], ["start->x", "x->g", "start->y", "y->g"]]
    assert names == calls[-1] and set(run.training) == set(names)
    # nothing stuck: the cheapest way only, trained once
    calls.clear()
    stuck = set()
    assert train_for(_Ways(), "F g", train)[1] == ["start->x", "x->g"] and len(calls) == 1
    # every way stuck: stops when no new subtask appears
    calls.clear()
    stuck = {"x->g", "y->g"}
    assert train_for(_Ways(), "F g", train)[1] == calls[-1] and len(calls) == 2
