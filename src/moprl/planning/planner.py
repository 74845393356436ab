"""Planning: task + high-level model -> every Pareto-optimal subtask sequence.

:func:`plan` compiles the task over the letters the model can produce, builds
the product (:mod:`moprl.planning.product`) and runs an exact bi-objective
search (:mod:`moprl.planning.pareto`). Learning and planning are decoupled: a new
task needs only a new product and a new search over the stored statistics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from moprl.errors import MoprlError, Unsatisfiable
from moprl.planning.hlm import Hlm
from moprl.planning.pareto import ALGORITHMS, Solution
from moprl.planning.product import Product, build_product, task_automaton
from moprl.tasks.automaton import Dfa
from moprl.tasks.syntax import Formula, parse


@dataclass(frozen=True)
class ParetoPath:
    """A Pareto-optimal subtask sequence.

    :param success: estimated success probability (product of the subtasks').
    :param cost: estimated cost (sum of the subtasks' costs, steps).
    :param subtasks: the subtask names in execution order.
    :param vertices: the HLM vertices visited, start first.
    :param states: the DFA state after each vertex (start first).
    :param edges: the HLM edges taken (their names; the subtasks' own names unless
        the model is :func:`~moprl.planning.hlm.conditioned`).
    :param edge_success: each edge's estimated success, in path order.
    """

    success: float
    cost: float
    subtasks: tuple[str, ...]
    vertices: tuple[str, ...]
    states: tuple[int, ...]
    edges: tuple[str, ...] = ()
    edge_success: tuple[float, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """``{"success": p, "cost": c, "subtasks": [...]}``."""
        return {"success": self.success, "cost": self.cost, "subtasks": list(self.subtasks)}


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of planning one task.

    :param task: the task text as given.
    :param formula: the parsed task.
    :param dfa: the task's automaton over the model's letters.
    :param product: the product graph.
    :param paths: the Pareto front, sorted by cost (empty: unsatisfiable).
    :param algorithm: ``"boa"`` or ``"martins"`` (or ``"brute"``).
    :param build_seconds: time to compile the task and build the product.
    :param search_seconds: time of the Pareto search.
    """

    task: str
    formula: Formula
    dfa: Dfa
    product: Product
    paths: tuple[ParetoPath, ...]
    algorithm: str
    build_seconds: float
    search_seconds: float

    @property
    def satisfiable(self) -> bool:
        """Some subtask sequence provably satisfies the task."""
        return bool(self.paths)

    def to_json(self) -> dict[str, Any]:
        """``{"task": ..., "pareto": [...]}`` (``moprl plan --json``, docs/design.md)."""
        return {"task": self.task, "pareto": [p.to_json() for p in self.paths]}

    def safest(self) -> ParetoPath:
        """The path with the highest success probability (the most expensive).

        :raises Unsatisfiable: when no path satisfies the task (:meth:`explain` says
            why; check :attr:`satisfiable` first to avoid it).
        """
        return self._end(-1)

    def cheapest(self) -> ParetoPath:
        """The path with the lowest cost.

        :raises Unsatisfiable: when no path satisfies the task.
        """
        return self._end(0)

    def _end(self, i: int) -> ParetoPath:
        if not self.paths:
            raise Unsatisfiable(f"{self.task!r}: no subtask sequence satisfies the task, so "
                                f"there is no path to pick ({self.explain()})")
        return self.paths[i]

    def explain(self) -> str:
        """Why no subtask sequence satisfies the task (for unsatisfiable plans)."""
        return explain_unsat(self)


def _to_path(product: Product, sol: Solution) -> ParetoPath:
    hlm = product.hlm
    names, vertices, states = [], [hlm.place(product.vertices[0][0])], [product.vertices[0][1]]
    edges, success = [], []
    for e in sol.edges:
        edge = hlm.edges[int(product.edge_ids[e])]
        names.append(edge.runs)
        edges.append(edge.name)
        success.append(edge.success)
        v, q = product.vertices[int(product.targets[e])]
        vertices.append(hlm.place(v))
        states.append(q)
    return ParetoPath(sol.success, sol.cost, tuple(names), tuple(vertices), tuple(states),
                      tuple(edges), tuple(success))


def plan(hlm: Hlm, task: str | Formula, algorithm: str = "boa", text: str | None = None,
         ) -> Plan:
    """Every Pareto-optimal (success, cost) subtask sequence that satisfies ``task``.

    :param hlm: the high-level model (subtasks with statistics).
    :param task: LTLf task text (Spot syntax) or a parsed formula (then it is not
        parsed again).
    :param algorithm: ``"boa"`` (BOA*, default), ``"martins"`` or ``"brute"``.
    :param text: the task as the user wrote it, for the report (default: ``task``
        itself, or the formula printed).
    :raises ParseError: if the task does not parse.
    """
    if algorithm not in ALGORITHMS:
        raise MoprlError(f"unknown algorithm {algorithm!r} (choose from "
                         f"{', '.join(sorted(ALGORITHMS))})")
    t0 = time.perf_counter()
    formula = parse(task) if isinstance(task, str) else task
    dfa = task_automaton(formula, hlm)
    product = build_product(hlm, dfa)
    t1 = time.perf_counter()
    solutions = ALGORITHMS[algorithm](product)
    t2 = time.perf_counter()
    paths = tuple(_to_path(product, s) for s in solutions)
    shown = text if text is not None else task if isinstance(task, str) else str(task)
    return Plan(shown, formula, dfa, product, paths, algorithm, t1 - t0, t2 - t1)


def explain_unsat(result: Plan) -> str:
    """A message saying which part of the task blocks every subtask sequence."""
    hlm, dfa, product = result.product.hlm, result.dfa, result.product
    q0 = dfa.step(dfa.initial, hlm.start_letter)
    missing = sorted(result.formula.atoms - hlm.atoms)
    if dfa.is_rejecting(q0):
        if missing:  # over the model's letters the task cannot hold at all
            return (f"no subtask sequence satisfies the task {result.task!r}: the atoms "
                    f"{', '.join(missing)} are never produced by any subtask (nor at the "
                    "start), and the task cannot hold without them")
        return (f"the start letter {{{', '.join(sorted(hlm.start_letter))}}} already "
                "violates the task")
    usable = product.usable
    violating: dict[str, set[str]] = {}
    progressing: dict[str, set[str]] = {}
    reached_vertices = {v for v, _ in product.vertices}
    atoms = dfa.atoms
    for v, q in product.vertices:
        for e_idx, e in enumerate(hlm.edges):
            if e.source != v or usable[e_idx, q]:
                continue
            for lt in e.letters_before(atoms):
                q2 = dfa.step(q, lt)
                if q2 == q or dfa.is_accepting(q2):
                    continue
                text = "{" + ", ".join(sorted(lt)) + "}"
                target = violating if dfa.is_rejecting(q2) else progressing
                target.setdefault(text, set()).add(e.runs)
    lines = [f"no subtask sequence satisfies the task {result.task!r}: the product "
             f"({product.size}) reaches {len({hlm.place(v) for v in reached_vertices})} of "
             f"{len({hlm.place(v) for v in hlm.vertices})} vertices and no accepting state"]
    if violating:
        parts = [f"{lt} (in {', '.join(sorted(names)[:4])}{', ...' if len(names) > 4 else ''})"
                 for lt, names in sorted(violating.items())]
        lines.append("blocked: these subtasks may pass a letter that violates the task: "
                     + "; ".join(parts[:6]))
    if progressing:
        parts = [f"{lt} (in {', '.join(sorted(names)[:4])}{', ...' if len(names) > 4 else ''})"
                 for lt, names in sorted(progressing.items())]
        lines.append("blocked: these subtasks may pass a letter that changes the task's "
                     "progress before they complete: " + "; ".join(parts[:6]))
    if missing:
        lines.append(f"the atoms {', '.join(missing)} are never produced by any subtask")
    if not violating and not progressing and not missing:
        states = sorted({q for _, q in product.vertices})
        lines.append(f"no subtask leads on from the reached task states {states}")
    return "\n".join(lines)


def product_size(hlm: Hlm, task: str) -> tuple[int, int, int]:
    """(DFA states, product vertices, product edges) for a task."""
    dfa = task_automaton(parse(task), hlm)
    product = build_product(hlm, dfa)
    return dfa.num_states, product.num_vertices, product.num_edges


__all__ = ["ParetoPath", "Plan", "explain_unsat", "plan", "product_size"]
