"""DiRL-style baseline (Jothimurugan et al., "Compositional reinforcement learning
from logical specifications", NeurIPS 2021), as the thesis adapted it.

1. **Decomposition**: the task's DFA is unrolled over the world's *predicate
   cells* (cells with labels of their own: start, goals, doors) from the start
   cell; an abstract edge ``(c, q) -> (c', q')`` exists when the letter of ``c'``
   moves the DFA from ``q`` to a different, non-rejecting ``q'``. Accepting
   vertices end the task. ``F (g & F p)`` gives ``start -> g -> p``.
2. **Edges**: one PPO policy per edge, reaching ``c'`` from ``c`` with a global
   observation (the whole grid: agent and all obstacles), reward half from the
   edge's goal (+0.5) and half from the environment (collision -0.5, -0.015 a
   step); cells whose letter would make the task fail from ``q`` end a training
   episode like a collision (the edge specification's avoid part).
3. **Planning**: Dijkstra on ``-log p`` over the abstract graph.

The controller runs the chosen edges as whole-grid subtasks under the task
monitor (:func:`moprl.control.simulate`).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

from moprl.subtasks.env import DEFAULT_REWARDS, Rewards
from moprl.subtasks.spec import Subtask
from moprl.tasks.automaton import Dfa
from moprl.world.spec import Cell, World

#: The DiRL-style edge reward: half the subtask learner's (events and the
#: potential-based distance shaping), as the thesis's adaptation halves it.
DIRL_REWARDS = Rewards(**{k: 0.5 * v if k not in ("gamma", "failure_shaping") else v
                          for k, v in vars(DEFAULT_REWARDS).items()})


@dataclass(frozen=True)
class DirlEdge:
    """An abstract edge of the decomposition.

    :param source: start cell.
    :param target: goal cell (a predicate cell).
    :param q_from: DFA state the edge is taken in.
    :param q_to: DFA state after reaching ``target``.
    :param avoid: cells whose letter would violate the task from ``q_from``.
    """

    source: Cell
    target: Cell
    q_from: int
    q_to: int
    avoid: frozenset[Cell]

    def subtask(self, world: World) -> Subtask:
        """The edge as a whole-grid subtask."""
        name = f"{world.cell_name(self.source)}->{world.cell_name(self.target)}@q{self.q_from}"
        return Subtask(name, self.source, self.target, (0, 0, world.width, world.height))


def decompose(world: World, dfa: Dfa) -> tuple[tuple[Cell, int], list[DirlEdge]]:
    """The abstract graph: the start vertex and every reachable edge."""
    letters, ids = world.letter_table
    col = [dfa.column(dfa.mask(lt)) for lt in letters]
    open_cells = [(x, y) for y in range(world.height) for x in range(world.width)
                  if not world.wall[y, x]]
    predicates = list(world.labelled_cells)
    start_q = dfa.step(dfa.initial, world.letter(world.start))
    start = (world.start, start_q)
    edges: list[DirlEdge] = []
    seen = {start}
    queue = [start]
    while queue:
        cell, q = queue.pop(0)
        if dfa.is_accepting(q):
            continue
        avoid = frozenset(c for c in open_cells
                          if dfa.is_rejecting(int(dfa.table[q, col[int(ids[c[1], c[0]])]])))
        for target in predicates:
            if target == cell or target in avoid:
                continue
            q2 = int(dfa.table[q, col[int(ids[target[1], target[0]])]])
            if q2 == q or dfa.is_rejecting(q2):
                continue
            edges.append(DirlEdge(cell, target, q, q2, avoid))
            if (target, q2) not in seen:
                seen.add((target, q2))
                queue.append((target, q2))
    return start, edges


def region_sequences(world: World, dfa: Dfa) -> list[list[str]]:
    """Every decomposition path from the start to acceptance, as cell names."""
    start, edges = decompose(world, dfa)
    out: list[list[str]] = []

    def walk(v: tuple[Cell, int], names: list[str], depth: int) -> None:
        if dfa.is_accepting(v[1]):
            out.append(names)
            return
        if depth > 12:
            return
        for e in edges:
            if (e.source, e.q_from) == v:
                walk((e.target, e.q_to), [*names, world.cell_name(e.target)], depth + 1)

    walk(start, [world.cell_name(start[0])], 0)
    return out


def dijkstra(start: tuple[Cell, int], edges: Sequence[DirlEdge], success: Sequence[float],
             dfa: Dfa) -> list[int] | None:
    """Edge indices of the most probable path to acceptance (``None`` if none)."""
    best = {start: 0.0}
    prev: dict[tuple[Cell, int], tuple[tuple[Cell, int], int]] = {}
    heap: list[tuple[float, int, tuple[Cell, int]]] = [(0.0, 0, start)]
    tie = 0
    while heap:
        d, _, v = heapq.heappop(heap)
        if d > best.get(v, math.inf):
            continue
        if dfa.is_accepting(v[1]):
            path: list[int] = []
            while v in prev:
                v, k = prev[v]
                path.append(k)
            return list(reversed(path))
        for i, e in enumerate(edges):
            if (e.source, e.q_from) != v or success[i] <= 0:
                continue
            nd = d - math.log(success[i])
            u = (e.target, e.q_to)
            if nd < best.get(u, math.inf):
                best[u] = nd
                prev[u] = (v, i)
                tie += 1
                heapq.heappush(heap, (nd, tie, u))
    return None
