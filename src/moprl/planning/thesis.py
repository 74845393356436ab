"""The thesis's product construction, for comparison (needs ``pip install moprl[spot]``).

The MOPRL thesis (section 3.1.4) builds its product from a Spot Büchi automaton
(``'Buchi', 'state-based', 'small'``) of the task read as LTL and, per subtask,
a label set ``L_c`` (events on completion) and ``LM_c`` (events that may occur
during execution). A Büchi transition guard is evaluated on a subtask with

- a positive literal ``a`` true iff ``a`` is in ``L_c``,
- a negated literal ``!a`` true iff ``a`` is in neither ``L_c`` nor ``LM_c``,

and every true guard adds a product edge ``(v, b) -> (v', b')``. The product is
then pruned (see :func:`thesis_product_size` for the exact rule).

This module exists to reproduce the thesis's Table 5.6 product sizes; moprl's
own planning uses :mod:`moprl.planning.product` (finite-trace DFA, the one rule),
which is sound where this construction is not (it ignores the letters seen
before completion unless they are listed in ``LM_c``, and it reads the task
with infinite-trace semantics).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from moprl.subtasks.spec import generate
from moprl.tasks.spot import buchi_automaton
from moprl.world.spec import World

# Lazy imports: Spot (optional, GPL) is imported where it is used.


@dataclass(frozen=True)
class ThesisSubtask:
    """A subtask as the thesis wrote it.

    :param source: start vertex.
    :param target: goal vertex.
    :param labels: ``L_c``, the events on completion.
    :param possible: ``LM_c``, the events that may occur during execution.
    """

    source: str
    target: str
    labels: frozenset[str]
    possible: frozenset[str]


def _guard_true(f: Any, labels: frozenset[str], possible: frozenset[str]) -> bool:
    import spot

    k = f.kind()
    if k == spot.op_tt:
        return True
    if k == spot.op_ff:
        return False
    if k == spot.op_ap:
        return f.ap_name() in labels
    if k == spot.op_Not:
        inner = f[0]
        if inner.kind() != spot.op_ap:
            raise ValueError(f"guard not in literal form: {f}")
        name = inner.ap_name()
        return name not in labels and name not in possible
    if k == spot.op_And:
        return all(_guard_true(g, labels, possible) for g in f)
    if k == spot.op_Or:
        return any(_guard_true(g, labels, possible) for g in f)
    raise ValueError(f"unexpected guard operator in {f}")


def thesis_product_size(subtasks: Sequence[ThesisSubtask], start: str, formula: str,
                        ) -> tuple[int, int]:
    """(vertices, edges) of the thesis's pruned product graph for ``formula``.

    The pruning, reverse-engineered to reproduce Table 5.6 exactly: on the full
    product (every HLM vertex x every Büchi state, every true guard an edge,
    goals included) one pass removes every vertex other than the start that has
    no incoming edge, or whose incoming edges all leave goal vertices; the size
    is that of the remaining vertices and the edges between them. (Vertices that
    are unreachable from the start but have incoming edges survive: the thesis's
    graphs are larger than the reachable product.)
    """
    import spot

    aut = buchi_automaton(formula)
    bdict = aut.get_dict()
    trans: dict[int, list[tuple[int, Any]]] = {}
    for s in range(aut.num_states()):
        trans[s] = [(int(e.dst), spot.bdd_to_formula(e.cond, bdict)) for e in aut.out(s)]
    accepting = {s for s in range(aut.num_states()) if aut.state_is_accepting(s)}
    edges: list[tuple[tuple[str, int], tuple[str, int]]] = []
    for c in subtasks:
        for b, out in trans.items():
            for dst, guard in out:
                if _guard_true(guard, c.labels, c.possible):
                    edges.append(((c.source, b), (c.target, dst)))
    init = (start, int(aut.get_init_state_number()))
    vertices = {(v, b) for c in subtasks for v in (c.source, c.target) for b in trans}
    has_in = {t for _, t in edges}
    from_non_goal = {t for s, t in edges if s[1] not in accepting}
    kept = {v for v in vertices if v == init or (v in has_in and v in from_non_goal)}
    return len(kept), sum(1 for s, t in edges if s in kept and t in kept)


def thesis_reachable_size(subtasks: Sequence[ThesisSubtask], start: str, formula: str,
                          ) -> tuple[int, int]:
    """(vertices, edges) of the thesis's construction restricted to what is
    reachable from the start without expanding goals (for comparison)."""
    import spot

    aut = buchi_automaton(formula)
    bdict = aut.get_dict()
    trans = {s: [(int(e.dst), spot.bdd_to_formula(e.cond, bdict)) for e in aut.out(s)]
             for s in range(aut.num_states())}
    accepting = {s for s in range(aut.num_states()) if aut.state_is_accepting(s)}
    out: dict[str, list[ThesisSubtask]] = {}
    for c in subtasks:
        out.setdefault(c.source, []).append(c)
    init = (start, int(aut.get_init_state_number()))
    seen = {init}
    queue = [init]
    n_edges = 0
    while queue:
        v, b = queue.pop()
        if b in accepting:
            continue
        for c in out.get(v, []):
            for dst, guard in trans[b]:
                if _guard_true(guard, c.labels, c.possible):
                    n_edges += 1
                    nxt = (c.target, dst)
                    if nxt not in seen:
                        seen.add(nxt)
                        queue.append(nxt)
    return len(seen), n_edges


#: The thesis's four-room small subtasks (docs/thesis.md): start, goal, L_c, LM_c.
FOUR_ROOMS_SMALL: tuple[tuple[tuple[int, int], tuple[int, int], tuple[str, ...],
                              tuple[str, ...]], ...] = (
    ((1, 1), (7, 3), ("d1",), ("r1",)), ((7, 3), (1, 1), ("start",), ("r1",)),
    ((1, 1), (3, 7), ("d2",), ("r1",)), ((3, 7), (1, 1), ("start",), ("r1",)),
    ((3, 7), (7, 3), ("d1",), ("r1",)), ((7, 3), (3, 7), ("d2",), ("r1",)),
    ((7, 3), (10, 7), ("d3",), ("r2",)), ((10, 7), (7, 3), ("d1",), ("r2",)),
    ((7, 3), (13, 1), ("p",), ("r2",)), ((13, 1), (7, 3), ("d1",), ("r2",)),
    ((10, 7), (13, 1), ("p",), ("r2",)), ((13, 1), (10, 7), ("d3",), ("r2",)),
    ((3, 7), (7, 10), ("d4",), ("r3",)), ((7, 10), (3, 7), ("d2",), ("r3",)),
    ((7, 10), (13, 13), ("g",), ("r4",)), ((13, 13), (7, 10), ("d4",), ("r4",)),
    ((10, 7), (13, 13), ("g",), ("r4",)), ((13, 13), (10, 7), ("d3",), ("r4",)),
    ((10, 7), (7, 10), ("d4",), ("r4",)), ((7, 10), (10, 7), ("d3",), ("r4",)),
)


def thesis_four_rooms_small() -> list[ThesisSubtask]:
    """The thesis's four-room small subtasks (docs/thesis.md) with the thesis's L_c / LM_c."""
    def name(c: tuple[int, int]) -> str:
        return f"{c[0]},{c[1]}"

    return [ThesisSubtask(name(a), name(b), frozenset(lc), frozenset(lm))
            for a, b, lc, lm in FOUR_ROOMS_SMALL]


def thesis_nine_rooms(world: World, original_bugs: bool = True) -> list[ThesisSubtask]:
    """The nine-room subtasks as the thesis's code listed them (docs/thesis.md):
    every ordered waypoint pair per room with ``L_c`` = [goal label, room] and
    ``LM_c`` = [room] plus the room's goal letter when it holds one. With
    ``original_bugs``, (7,3)->(3,7) appears twice and (10,7)->(7,3) is missing."""
    def name(c: tuple[int, int]) -> str:
        return f"{c[0]},{c[1]}"

    out = []
    for s in generate(world):
        room = next(r for r in world.room_labels if world.room_bbox(r) == s.area)
        goal_labels = set(world.cell_labels(s.goal))
        goal_letters = {lab for c in world.room_cells(room) for lab in world.cell_labels(c)
                        if lab != "start"}
        sub = ThesisSubtask(name(s.start), name(s.goal), frozenset(goal_labels | {room}),
                            frozenset({room} | goal_letters))
        if original_bugs and (s.start, s.goal) == ((10, 7), (7, 3)):
            continue
        out.append(sub)
        if original_bugs and (s.start, s.goal) == ((7, 3), (3, 7)):
            out.append(sub)
    return out
