"""The product of a high-level model and a task's DFA, with the product rule (docs/design.md).

Product vertices are ``(HLM vertex, DFA state)``, built breadth-first and only as
far as they are reachable from ``(start, δ(q0, start letter))``.

**A subtask is usable from DFA state q iff every letter that may occur before
its completion either leaves q unchanged or makes the task accepted; it then
leads to δ(q, completion letter).** Edges into the rejecting sink do not exist;
accepting product vertices are goals and are not expanded.

Soundness: along a path of usable subtasks, every letter seen before a
subtask's completion keeps the DFA state (or accepts, and the controller stops
with a success at once), and the completion letter moves it as the edge says;
so every execution that completes the path's subtasks satisfies the task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from moprl.planning.hlm import Hlm
from moprl.tasks import compile, parse
from moprl.tasks.automaton import Dfa
from moprl.tasks.syntax import Formula


@dataclass(frozen=True, eq=False)
class Product:
    """The reachable product graph (CSR adjacency).

    :param hlm: the high-level model.
    :param dfa: the task's automaton.
    :param vertices: ``(HLM vertex, DFA state)`` per product vertex; vertex 0 is
        the start.
    :param goal: ``goal[i]``: vertex ``i`` is accepting (a goal).
    :param offsets: CSR offsets: the edges of vertex ``i`` are
        ``offsets[i]:offsets[i+1]``.
    :param targets: target vertex per edge.
    :param edge_ids: index into ``hlm.edges`` per edge.
    :param cost: cost per edge.
    :param neglogp: ``-log(success)`` per edge.
    :param usable: ``usable[e, q]``: HLM edge ``e`` may be taken from DFA state ``q``.
    """

    hlm: Hlm
    dfa: Dfa
    vertices: tuple[tuple[str, int], ...]
    goal: NDArray[np.bool_]
    offsets: NDArray[np.int64]
    targets: NDArray[np.int64]
    edge_ids: NDArray[np.int64]
    cost: NDArray[np.float64]
    neglogp: NDArray[np.float64]
    usable: NDArray[np.bool_]

    @property
    def num_vertices(self) -> int:
        """Number of reachable product vertices."""
        return len(self.vertices)

    @property
    def num_edges(self) -> int:
        """Number of product edges."""
        return int(self.targets.size)

    @property
    def size(self) -> str:
        """``"vertices x edges"`` as the thesis reports product sizes."""
        return f"{self.num_vertices}x{self.num_edges}"

    def out_edges(self, v: int) -> range:
        """Edge indices leaving product vertex ``v``."""
        return range(int(self.offsets[v]), int(self.offsets[v + 1]))


def usable_matrix(hlm: Hlm, dfa: Dfa) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """``usable[e, q]`` (the one rule) and ``next_state[e, q] = δ(q, completion_e)``."""
    q_all = np.arange(dfa.num_states)
    n_edges = len(hlm.edges)
    usable = np.zeros((n_edges, dfa.num_states), dtype=bool)
    nxt = np.zeros((n_edges, dfa.num_states), dtype=np.int64)
    cache: dict[tuple[int, ...], NDArray[np.bool_]] = {}
    atoms = dfa.atoms
    for i, e in enumerate(hlm.edges):
        cols = tuple(sorted({dfa.column(dfa.mask(lt)) for lt in e.letters_before(atoms)}))
        ok = cache.get(cols)
        if ok is None:
            succ = dfa.table[:, list(cols)] if cols else np.zeros((dfa.num_states, 0), np.int64)
            ok = np.all((succ == q_all[:, None]) | dfa.accepting[succ], axis=1)
            cache[cols] = ok
        usable[i] = ok
        nxt[i] = dfa.table[:, dfa.column(dfa.mask(e.completion))]
    return usable, nxt


def build_product(hlm: Hlm, dfa: Dfa) -> Product:
    """The reachable product of ``hlm`` and ``dfa`` (see the module doc).

    :param hlm: the high-level model.
    :param dfa: an automaton whose alphabet holds every letter of ``hlm``
        (:func:`task_automaton` builds one).
    """
    usable, nxt = usable_matrix(hlm, dfa)
    rejecting = [bool(v) for v in dfa.rejecting]
    accepting = [bool(v) for v in dfa.accepting]
    usable_l = usable.tolist()
    next_l = nxt.tolist()
    out: dict[str, list[int]] = {}
    for i, edge in enumerate(hlm.edges):
        out.setdefault(edge.source, []).append(i)
    q0 = dfa.step(dfa.initial, hlm.start_letter)
    index: dict[tuple[str, int], int] = {}
    vertices: list[tuple[str, int]] = []
    goal: list[bool] = []
    targets: list[int] = []
    edge_ids: list[int] = []
    offsets = [0]
    if not rejecting[q0]:
        index[(hlm.start, q0)] = 0
        vertices.append((hlm.start, q0))
    k = 0
    while k < len(vertices):
        v, q = vertices[k]
        is_goal = accepting[q]
        goal.append(is_goal)
        if not is_goal:
            for e in out.get(v, ()):
                if not usable_l[e][q]:
                    continue
                q2 = next_l[e][q]
                if rejecting[q2]:
                    continue
                key = (hlm.edges[e].target, q2)
                j = index.get(key)
                if j is None:
                    j = index[key] = len(vertices)
                    vertices.append(key)
                targets.append(j)
                edge_ids.append(e)
        offsets.append(len(targets))
        k += 1
    eid = np.array(edge_ids, dtype=np.int64)
    cost = np.array([hlm.edges[e].cost for e in edge_ids], dtype=np.float64)
    neglogp = np.array([-math.log(hlm.edges[e].success) for e in edge_ids], dtype=np.float64)
    neglogp[neglogp < 0] = 0.0  # -log(1.0) is -0.0
    return Product(hlm, dfa, tuple(vertices), np.array(goal, dtype=bool),
                   np.array(offsets, dtype=np.int64), np.array(targets, dtype=np.int64), eid,
                   cost, neglogp, usable)


def task_automaton(task: str | Formula, hlm: Hlm) -> Dfa:
    """The task's DFA over exactly the letters the HLM can produce."""
    formula = parse(task) if isinstance(task, str) else task
    return compile(formula, letters=hlm.letters(formula.atoms))
