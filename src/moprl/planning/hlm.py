"""The high-level model (HLM): a graph whose edges are subtasks with statistics.

Vertices are the subtasks' start and goal cells (or, in the abstract format,
plain names); an edge is a subtask with its estimated success probability
``success`` in (0, 1] and expected ``cost`` >= 0 (steps), its *completion letter*
and the letters that may occur before its completion.

Two sources:

- :func:`hlm_from_world`: a world, its subtasks and per-subtask statistics. The
  letters come from the map (:meth:`moprl.subtasks.Subtask.letters_before`,
  :meth:`~moprl.subtasks.Subtask.completion_letter`). Subtasks with an estimated
  success of 0 (never completed) are left out: they can lie on no useful path.
- :func:`loads_hlm`: the abstract JSON format (no world)::

      {"start": "s0", "start_labels": ["start"],
       "subtasks": [{"name": "a", "from": "s0", "to": "s1", "labels": ["d1"],
                     "possible": ["r1"], "success": 0.93, "cost": 7.5}]}

  where the letters before completion are all subsets of ``possible``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from moprl.atoms import MAX_POSSIBLE_ATOMS, atom_problem
from moprl.domains.base import Domain
from moprl.errors import MoprlError
from moprl.io import parse_json, read_input_text
from moprl.subtasks.spec import Subtask
from moprl.world.spec import Cell, Letter, World


class HlmError(MoprlError):
    """An invalid high-level model."""


@dataclass(frozen=True)
class HlmEdge:
    """A subtask as an HLM edge.

    :param name: the subtask's name (unique in the HLM).
    :param source: start vertex.
    :param target: goal vertex.
    :param completion: the letter observed when the subtask completes.
    :param before: the letters that may occur before completion, or ``None``
        for "every subset of ``possible``".
    :param possible: atoms that may hold before completion (used when
        ``before`` is ``None``).
    :param success: estimated success probability, in (0, 1].
    :param cost: expected cost (steps) of a successful execution, >= 0.
    :param subtask: the subtask the edge executes, when that is not ``name`` (the
        edges of a :func:`conditioned` model: one per predecessor).
    """

    name: str
    source: str
    target: str
    completion: Letter
    before: tuple[Letter, ...] | None
    possible: frozenset[str]
    success: float
    cost: float
    subtask: str | None = None

    @property
    def runs(self) -> str:
        """The name of the subtask this edge executes."""
        return self.name if self.subtask is None else self.subtask

    def letters_before(self, atoms: Iterable[str]) -> list[Letter]:
        """The letters before completion, projected onto ``atoms`` (deduplicated)."""
        keep = frozenset(atoms)
        if self.before is not None:
            return sorted({lt & keep for lt in self.before}, key=sorted)
        base = sorted(self.possible & keep)
        return [frozenset(c) for r in range(len(base) + 1)
                for c in itertools.combinations(base, r)]


@dataclass(frozen=True, eq=False)
class Hlm:
    """A high-level model.

    :param start: the start vertex.
    :param start_letter: the letter observed at the start (the trace's first).
    :param edges: the subtasks.
    :param world: the world, when the model comes from one.
    :param cells: vertex -> cell, when the model comes from a world.
    :param subtasks: the subtask specs by name, when from a world.
    :param places: vertex -> the place it stands for, where they differ (the vertices
        of a :func:`conditioned` model are (place, last subtask) pairs).
    """

    start: str
    start_letter: Letter
    edges: tuple[HlmEdge, ...]
    world: World | None = None
    cells: Mapping[str, Cell] = field(default_factory=dict)
    subtasks: Mapping[str, Subtask] = field(default_factory=dict)
    places: Mapping[str, str] = field(default_factory=dict)

    def place(self, vertex: str) -> str:
        """The place (a base vertex) that ``vertex`` stands for."""
        return self.places.get(vertex, vertex)

    @property
    def vertices(self) -> tuple[str, ...]:
        """All vertices: the start first, then in order of first appearance."""
        seen = {self.start: None}
        for e in self.edges:
            seen.setdefault(e.source, None)
            seen.setdefault(e.target, None)
        return tuple(seen)

    @property
    def atoms(self) -> frozenset[str]:
        """Every atom some letter of the model can contain."""
        out = set(self.start_letter)
        for e in self.edges:
            out |= e.completion | e.possible
            if e.before is not None:
                for lt in e.before:
                    out |= lt
        return frozenset(out)

    def letters(self, atoms: Iterable[str]) -> list[Letter]:
        """Every letter the model can produce, projected onto ``atoms``."""
        keep = frozenset(atoms)
        out = {self.start_letter & keep}
        for e in self.edges:
            out.add(e.completion & keep)
            out.update(e.letters_before(keep))
        return sorted(out, key=sorted)

    def edge(self, name: str) -> HlmEdge:
        """The edge named ``name``."""
        for e in self.edges:
            if e.name == name:
                return e
        raise KeyError(name)


def _check_stats(name: str, success: Any, cost: Any, where: str) -> tuple[float, float]:
    if isinstance(success, bool) or not isinstance(success, int | float):
        raise HlmError(f"{where}: subtask {name!r}: success must be a number")
    if isinstance(cost, bool) or not isinstance(cost, int | float):
        raise HlmError(f"{where}: subtask {name!r}: cost must be a number")
    p, c = float(success), float(cost)
    if not (0.0 < p <= 1.0):
        raise HlmError(f"{where}: subtask {name!r}: success {p} is outside (0, 1]")
    if not math.isfinite(c) or c < 0:
        raise HlmError(f"{where}: subtask {name!r}: cost {c} must be finite and >= 0")
    return p, c


def _planned_stats(name: str, statistics: Mapping[str, tuple[float, float]],
                   ) -> tuple[float, float] | None:
    """A subtask's (success, cost) for the model, checked; ``None`` when it has no
    statistics or never succeeded (it is left out)."""
    if name not in statistics:
        return None
    p, c = statistics[name]
    if p == 0:
        return None
    return _check_stats(name, p, c, "statistics")


def hlm_from_world(world: World, subtasks: Sequence[Subtask],
                   statistics: Mapping[str, tuple[float, float]]) -> Hlm:
    """The HLM of a world's subtasks with their statistics.

    :param world: the world.
    :param subtasks: the subtask specs.
    :param statistics: subtask name -> (success probability, cost). Subtasks
        without statistics or with success 0 are left out.
    :raises HlmError: on statistics outside their ranges.
    """
    names: dict[Cell, str] = {}
    used: set[str] = set()

    def vertex(cell: Cell) -> str:
        if cell not in names:
            name = world.cell_name(cell)
            if name in used:
                name = f"({cell[0]},{cell[1]})"
            used.add(name)
            names[cell] = name
        return names[cell]

    start = vertex(world.start)
    edges = []
    for s in subtasks:
        got = _planned_stats(s.name, statistics)
        if got is not None:
            edges.append(HlmEdge(s.name, vertex(s.start), vertex(s.goal),
                                 s.completion_letter(world), s.letters_before(world),
                                 s.possible or frozenset(), *got))
    return Hlm(start, world.letter(world.start), tuple(edges), world,
               {v: c for c, v in names.items()}, {s.name: s for s in subtasks})


def hlm_from_domain(domain: Domain, statistics: Mapping[str, tuple[float, float]],
                    completion: Mapping[str, frozenset[str]] | None = None) -> Hlm:
    """The HLM of a domain's subtasks with their statistics: vertices are the
    subtasks' start and goal vertices (region names), the start is the domain's.

    :param domain: the domain (:class:`~moprl.domains.base.Domain`).
    :param statistics: subtask name -> (success probability, cost). Subtasks
        without statistics or with success 0 are left out.
    :param completion: subtask name -> the completion letter to plan with instead of
        its spec's (a measured one, as a domain run's ``completion_letters()``).
    :raises HlmError: on statistics outside their ranges.
    """
    edges = []
    letters = dict(completion or {})
    for s in domain.subtasks:
        got = _planned_stats(s.name, statistics)
        if got is not None:
            edges.append(HlmEdge(s.name, s.start, s.goal, letters.get(s.name, s.labels),
                                 s.before, s.possible, *got))
    return Hlm(domain.start, domain.start_letter, tuple(edges))


def conditioned(hlm: Hlm, pairs: Mapping[tuple[str, str], float],
                costs: Mapping[tuple[str, str], float] | None = None) -> Hlm:
    """The model in which a subtask's success may depend on the subtask before it.

    Each vertex becomes one vertex per way of arriving there: the start, and
    ``(v, e)`` for every edge ``e`` into ``v``. Edge ``e2`` out of ``v`` becomes one
    edge per arrival: from the start it keeps ``e2.success`` (a fresh start, as its
    own estimate); after ``e1`` it has ``pairs[(e1, e2)]`` when given (the success
    of ``e2`` right after ``e1``; ``0`` removes that edge) and ``e2.success``
    otherwise; its cost likewise ``costs[(e1, e2)]`` when given, else ``e2.cost``.
    Letters and the product rule are unchanged, so the subtask sequences are exactly
    the original model's, and with no pairs the Pareto front is the same. Paths still
    name their subtasks (:attr:`HlmEdge.runs`) and places (:meth:`Hlm.place`).

    :param hlm: the model (edge names as in ``pairs``).
    :param pairs: ``(first edge, second edge)`` -> the second's success right after
        the first, in [0, 1].
    :param costs: ``(first edge, second edge)`` -> the second's cost right after the
        first (finite, >= 0); ``None``: every edge keeps its own cost.
    :raises HlmError: on a pair whose edges do not follow each other in ``hlm``.
    """
    by_name = {e.name: e for e in hlm.edges}
    given = dict(costs or {})
    for (a, b), p in pairs.items():
        if a not in by_name or b not in by_name or by_name[a].target != by_name[b].source:
            raise HlmError(f"pair ({a!r}, {b!r}): no subtask {b!r} right after {a!r}")
        if not 0.0 <= p <= 1.0:
            raise HlmError(f"pair ({a!r}, {b!r}): success {p} is outside [0, 1]")
    for (a, b), c in given.items():
        if a not in by_name or b not in by_name or by_name[a].target != by_name[b].source:
            raise HlmError(f"pair ({a!r}, {b!r}): no subtask {b!r} right after {a!r}")
        if not (math.isfinite(c) and c >= 0.0):
            raise HlmError(f"pair ({a!r}, {b!r}): cost {c} is not a finite number >= 0")
    taken = set(hlm.vertices)

    def arrival(e: HlmEdge) -> str:
        return f"{e.target} after {e.name}"

    places = {hlm.start: hlm.place(hlm.start)}
    for e in hlm.edges:
        v = arrival(e)
        if v in taken:
            raise HlmError(f"vertex name {v!r} is taken: rename it to condition the model")
        places[v] = hlm.place(e.target)
    outgoing: dict[str, list[HlmEdge]] = {}
    for e in hlm.edges:
        outgoing.setdefault(e.source, []).append(e)
    edges = []
    for e2 in outgoing.get(hlm.start, []):
        edges.append(replace(e2, target=arrival(e2), subtask=e2.runs))
    for e1 in hlm.edges:
        for e2 in outgoing.get(e1.target, []):
            p = pairs.get((e1.name, e2.name), e2.success)
            if p > 0:
                edges.append(replace(e2, name=f"{e2.name} after {e1.name}",
                                     source=arrival(e1), target=arrival(e2),
                                     success=p, cost=given.get((e1.name, e2.name), e2.cost),
                                     subtask=e2.runs))
    cells = {v: hlm.cells[place] for v, place in places.items() if place in hlm.cells}
    return Hlm(hlm.start, hlm.start_letter, tuple(edges), hlm.world, cells, hlm.subtasks,
               places)


def _str_list(value: Any, what: str, where: str) -> frozenset[str]:
    """A list of atom names (each valid and not a reserved word)."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise HlmError(f"{where}: {what} must be a list of strings")
    for v in value:
        problem = atom_problem(v)
        if problem is not None:
            raise HlmError(f"{where}: {what}: {v!r} {problem}")
    return frozenset(value)


def _possible(value: Any, where: str) -> frozenset[str]:
    atoms = _str_list(value, "possible", where)
    if len(atoms) > MAX_POSSIBLE_ATOMS:
        raise HlmError(f"{where}: possible lists {len(atoms)} atoms; at most "
                       f"{MAX_POSSIBLE_ATOMS} are allowed (every subset of them is a letter "
                       f"the planner checks: 2^{len(atoms)}); list fewer atoms")
    return atoms


def hlm_from_dict(doc: Any, source: str = "<hlm>") -> Hlm:
    """An HLM from the parsed abstract JSON format (validated)."""
    if not isinstance(doc, dict):
        raise HlmError(f"{source}: expected a JSON object with start, start_labels, subtasks")
    for key in ("start", "subtasks"):
        if key not in doc:
            raise HlmError(f"{source}: missing {key!r}")
    unknown = set(doc) - {"start", "start_labels", "subtasks", "name", "description"}
    if unknown:
        raise HlmError(f"{source}: unknown key(s) {', '.join(sorted(unknown))}")
    start = doc["start"]
    if not isinstance(start, str) or not start:
        raise HlmError(f"{source}: start must be a vertex name (a non-empty string)")
    start_letter = _str_list(doc.get("start_labels", []), "start_labels", source)
    records = doc["subtasks"]
    if not isinstance(records, list):
        raise HlmError(f"{source}: subtasks must be a list")
    edges = []
    names: set[str] = set()
    for i, rec in enumerate(records):
        where = f"{source}: subtask {i + 1}"
        if not isinstance(rec, dict):
            raise HlmError(f"{where}: expected an object")
        missing = [k for k in ("name", "from", "to", "success", "cost") if k not in rec]
        if missing:
            raise HlmError(f"{where}: missing {', '.join(repr(m) for m in missing)}")
        extra = set(rec) - {"name", "from", "to", "labels", "possible", "success", "cost"}
        if extra:
            raise HlmError(f"{where}: unknown key(s) {', '.join(sorted(extra))}")
        name = rec["name"]
        if not isinstance(name, str) or not name:
            raise HlmError(f"{where}: name must be a non-empty string")
        if name in names:
            raise HlmError(f"{where}: duplicate subtask name {name!r}")
        names.add(name)
        for key in ("from", "to"):
            if not isinstance(rec[key], str) or not rec[key]:
                raise HlmError(f"{where}: {key!r} must be a vertex name")
        p, c = _check_stats(name, rec["success"], rec["cost"], where)
        edges.append(HlmEdge(name, rec["from"], rec["to"],
                             _str_list(rec.get("labels", []), "labels", where), None,
                             _possible(rec.get("possible", []), where), p, c))
    vertices = {e.source for e in edges} | {e.target for e in edges}
    if start not in vertices:
        raise HlmError(f"{source}: unknown start vertex {start!r}: no subtask starts or ends "
                       "there")
    return Hlm(start, start_letter, tuple(edges))


def loads_hlm(text: str, source: str = "<hlm>") -> Hlm:
    """Parse and validate an abstract HLM from JSON text."""
    return hlm_from_dict(parse_json(text, source, HlmError), source)


def load_hlm(path: str) -> Hlm:
    """Read an abstract HLM JSON file (at most :data:`moprl.io.MAX_INPUT_BYTES`)."""
    try:
        text = read_input_text(path, "model file")
    except OSError as exc:
        raise HlmError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return loads_hlm(text, path)


def hlm_to_dict(hlm: Hlm) -> dict[str, Any]:
    """The abstract JSON form of an HLM (explicit before-letters become ``possible``:
    the union of their atoms, a sound over-approximation)."""
    subtasks = []
    for e in hlm.edges:
        possible = set(e.possible)
        if e.before is not None:
            for lt in e.before:
                possible |= lt
        subtasks.append({"name": e.name, "from": e.source, "to": e.target,
                         "labels": sorted(e.completion), "possible": sorted(possible),
                         "success": e.success, "cost": e.cost})
    return {"start": hlm.start, "start_labels": sorted(hlm.start_letter), "subtasks": subtasks}
