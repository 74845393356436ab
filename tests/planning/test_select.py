"""Which subtasks a task can use (planning.select) against walks enumerated by hand."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.planning import hlm_from_dict
from moprl.planning.hlm import Hlm
from moprl.planning.product import task_automaton
from moprl.planning.select import useful_subtasks
from moprl.tasks import Formula
from tests.planning.strategies import ATOMS, hlm_docs, tasks
from tests.tasks.strategies import formulas


def walks(hlm: Hlm, f: Formula, bound: float, cost: dict[str, float]) -> set[str]:
    """Every subtask on an accepted walk costing at most ``bound``, by depth-first
    enumeration with the product rule applied edge by edge."""
    dfa = task_automaton(f, hlm)
    q0 = dfa.step(dfa.initial, hlm.start_letter)
    out: set[str] = set()

    def go(v: str, q: int, spent: float, names: tuple[str, ...]) -> None:
        if dfa.is_accepting(q):
            out.update(names)
            return
        for e in hlm.edges:
            if e.source != v or spent + cost[e.name] > bound + 1e-9:
                continue
            if not all(dfa.step(q, lt) == q or dfa.is_accepting(dfa.step(q, lt))
                       for lt in e.letters_before(dfa.atoms)):
                continue
            q2 = dfa.step(q, e.completion)
            if dfa.is_rejecting(q2):
                continue
            go(e.target, q2, spent + cost[e.name], (*names, e.name))

    if not dfa.is_rejecting(q0):
        go(hlm.start, q0, 0.0, ())
    return out


@settings(max_examples=150, deadline=None)
@given(hlm_docs(max_vertices=4, max_edges=5), tasks(formulas(atoms=ATOMS, max_depth=3)),
       st.sampled_from([0.0, 1.0, 3.0]), st.data())
def test_useful_subtasks_are_those_on_cheap_accepted_walks(doc: dict[str, object], f: Formula,
                                                          slack: float, data: st.DataObject,
                                                          ) -> None:
    hlm = hlm_from_dict(doc)
    cost = {e.name: float(data.draw(st.integers(1, 3))) for e in hlm.edges}
    got = useful_subtasks(hlm, str(f), slack, cost)
    # the cheapest accepted walk, found by raising the bound
    best = next((b for b in range(0, 40) if walks(hlm, f, float(b), cost)), None)
    if best is None:
        assert got == []
        return
    want = walks(hlm, f, best + slack, cost)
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
