"""Subtask specifications: ``start cell -> goal cell`` inside an operation area.

A subtask's policy sees only its operation area ``(x, y, w, h)`` (a rectangle of
cells, walls included). Semantics (docs/design.md, "Subtasks"):

- *completion letter*: the goal cell's letter (or the explicit ``labels``);
- *excluded cells* (``exclude``): cells of the area that count as outside it;
- *letters before completion*: the letters of the other non-wall, non-excluded
  cells of its area, its start cell included (or, with an explicit ``possible``
  list, every subset of ``possible``, as in the abstract high-level-model format);
- leaving the area (stepping beyond it or onto an excluded cell), colliding or
  running out of steps is a failure.

Subtask files are TOML::

    [[subtask]]
    name = "start->d1"          # optional; default "<start name>-><goal name>"
    start = [1, 1]
    goal = [7, 3]
    area = [0, 0, 8, 8]         # x, y, width, height
    labels = ["d1"]             # optional: override the completion letter
    possible = ["r1"]           # optional: override the letters before completion
    exclude = [[7, 3], [3, 7]]  # optional: cells of the area that count as outside it

:func:`generate` writes one subtask for every ordered pair of *waypoints* of each
room (its start and labelled cells, and the doors next to it) with the room's
bounding box (walls included) as area, and excludes every other door or labelled
cell of that box: stepping onto another waypoint never
helps reach the goal, and keeping it out of the area keeps its letter out of the
letters before completion, so ordering tasks (``F d1 & F d2``) can use the room.
Subtask names are unique by construction (:func:`generate` qualifies clashes).
"""

from __future__ import annotations

import itertools
import json
import logging
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moprl.atoms import MAX_POSSIBLE_ATOMS, atom_problem, control_character, shown
from moprl.errors import MoprlError
from moprl.io import read_input_text
from moprl.world.paths import grid_distances
from moprl.world.spec import Cell, Letter, World

_LOG = logging.getLogger("moprl")

Area = tuple[int, int, int, int]

#: Built-in subtask sets by name: ``world/set``.
BUILTIN_SETS: tuple[str, ...] = ("four-rooms/small", "four-rooms/big", "nine-rooms/all")


class SubtaskError(MoprlError):
    """A subtask specification that does not fit its world."""


@dataclass(frozen=True)
class Subtask:
    """One subtask: reach ``goal`` from ``start`` without leaving ``area``.

    :param name: unique name within its set.
    :param start: ``(x, y)`` start cell.
    :param goal: ``(x, y)`` goal cell.
    :param area: operation area ``(x, y, width, height)`` in cells.
    :param labels: explicit completion letter (overrides the goal cell's letter).
    :param possible: explicit atoms that may hold before completion (the letters
        before completion are then every subset of them).
    :param exclude: cells of the area that count as outside it: stepping onto one
        fails the episode as leaving the area.
    """

    name: str
    start: Cell
    goal: Cell
    area: Area
    labels: frozenset[str] | None = None
    possible: frozenset[str] | None = None
    exclude: frozenset[Cell] = frozenset()

    def in_box(self, cell: Cell) -> bool:
        """Whether ``cell`` lies inside the area's rectangle (excluded cells too)."""
        x, y, w, h = self.area
        return x <= cell[0] < x + w and y <= cell[1] < y + h

    def in_area(self, cell: Cell) -> bool:
        """Whether ``cell`` lies inside the operation area (the rectangle without
        the excluded cells)."""
        return self.in_box(cell) and cell not in self.exclude

    def area_cells(self, world: World) -> list[Cell]:
        """The non-wall cells of the area (excluded cells left out), row-major."""
        x0, y0, w, h = self.area
        return [(x, y) for y in range(y0, y0 + h) for x in range(x0, x0 + w)
                if not world.is_wall((x, y)) and (x, y) not in self.exclude]

    def completion_letter(self, world: World) -> Letter:
        """The letter observed on reaching the goal."""
        return self.labels if self.labels is not None else world.letter(self.goal)

    def letters_before(self, world: World) -> tuple[Letter, ...] | None:
        """Distinct letters that may occur before completion (sorted), or ``None``
        when an explicit ``possible`` list stands for all its subsets."""
        if self.possible is not None:
            return None
        letters = {world.letter(c) for c in self.area_cells(world) if c != self.goal}
        return tuple(sorted(letters, key=lambda lt: sorted(lt)))

    def to_dict(self) -> dict[str, Any]:
        """A JSON/TOML-ready description."""
        out: dict[str, Any] = {"name": self.name, "start": list(self.start),
                               "goal": list(self.goal), "area": list(self.area)}
        if self.labels is not None:
            out["labels"] = sorted(self.labels)
        if self.possible is not None:
            out["possible"] = sorted(self.possible)
        if self.exclude:
            out["exclude"] = [list(c) for c in sorted(self.exclude, key=lambda c: (c[1], c[0]))]
        return out


def validate(subtasks: Sequence[Subtask], world: World, source: str = "<subtasks>") -> None:
    """Check every subtask against the world.

    :raises SubtaskError: start/goal outside the area or on a wall, area outside
        the grid, start == goal, an excluded cell outside the area's rectangle or
        equal to the start or goal, duplicate names or duplicate (start, goal,
        area, exclude).
    """
    names: set[str] = set()
    seen: dict[tuple[Cell, Cell, Area, frozenset[Cell]], str] = {}
    for i, s in enumerate(subtasks):
        where = f"{source}: subtask {i + 1} ({s.name!r})"
        x, y, w, h = s.area
        if w < 1 or h < 1 or x < 0 or y < 0 or x + w > world.width or y + h > world.height:
            raise SubtaskError(f"{where}: area {list(s.area)} is not inside the "
                               f"{world.width} x {world.height} grid")
        for what, cell in (("start", s.start), ("goal", s.goal)):
            if not world.in_grid(cell):
                raise SubtaskError(f"{where}: {what} {list(cell)} is outside the grid")
            if world.is_wall(cell):
                raise SubtaskError(f"{where}: {what} {list(cell)} is a wall")
            if not s.in_box(cell):
                raise SubtaskError(f"{where}: {what} {list(cell)} is outside its area "
                                   f"{list(s.area)}")
            if cell in s.exclude:
                raise SubtaskError(f"{where}: {what} {list(cell)} is also an excluded cell")
        for cell in sorted(s.exclude):
            if not s.in_box(cell):
                raise SubtaskError(f"{where}: excluded cell {list(cell)} is outside its area "
                                   f"{list(s.area)}")
        if s.start == s.goal:
            raise SubtaskError(f"{where}: start and goal are the same cell")
        if s.name in names:
            raise SubtaskError(f"{where}: duplicate name {s.name!r}")
        names.add(s.name)
        key = (s.start, s.goal, s.area, s.exclude)
        if key in seen:
            raise SubtaskError(f"{where}: duplicate of subtask {seen[key]!r} (same start, goal, "
                               "area and excluded cells)")
        seen[key] = s.name
        if not _goal_reachable(s, world):
            _LOG.warning("%s: the goal %s cannot be reached from the start %s inside the "
                         "area (walls and excluded cells cut it off): this subtask can never "
                         "succeed", where, list(s.goal), list(s.start))


def _goal_reachable(s: Subtask, world: World) -> bool:
    """Whether the goal can be reached from the start without leaving the area
    (obstacle-free: the area's non-wall cells that are not excluded)."""
    x0, y0, w, h = s.area
    open_ = ~world.wall[y0:y0 + h, x0:x0 + w].copy()
    for ex, ey in s.exclude:
        open_[ey - y0, ex - x0] = False
    sources = np.zeros_like(open_)
    sources[s.start[1] - y0, s.start[0] - x0] = True
    return bool(grid_distances(open_, sources)[s.goal[1] - y0, s.goal[0] - x0] >= 0)


def default_name(world: World, start: Cell, goal: Cell) -> str:
    """``"<start>-><goal>"`` from the cells' labels (or coordinates)."""
    def name(c: Cell) -> str:
        return world.cell_name(c) if world.in_grid(c) else f"({c[0]},{c[1]})"

    return f"{name(start)}->{name(goal)}"


def waypoints(world: World, room: str) -> list[Cell]:
    """A room's waypoints: its labelled cells and the doors next to it, row-major."""
    return _all_waypoints(world)[world.room_labels.index(room)]


def _all_waypoints(world: World) -> list[list[Cell]]:
    """Every room's waypoints at once (room index -> cells, row-major)."""
    per_room: list[set[Cell]] = [set() for _ in world.room_labels]
    for c in world.labelled_cells:
        r = int(world.room[c[1], c[0]])
        if r >= 0:
            per_room[r].add(c)
    for door in world.doors:
        for dx, dy in ((0, -1), (1, 0), (0, 1), (-1, 0)):
            x, y = door[0] + dx, door[1] + dy
            if 0 <= x < world.width and 0 <= y < world.height and world.room[y, x] >= 0:
                per_room[int(world.room[y, x])].add(door)
    return [sorted(points, key=lambda c: (c[1], c[0])) for points in per_room]


def _marked_in(world: World, area: Area) -> frozenset[Cell]:
    """The doors and labelled cells inside ``area``."""
    x0, y0, w, h = area
    region = world.door[y0:y0 + h, x0:x0 + w] | world.labelled[y0:y0 + h, x0:x0 + w]
    ys, xs = np.nonzero(region)
    return frozenset((int(x) + x0, int(y) + y0) for y, x in zip(ys, xs, strict=True))


def unique_name(candidates: Sequence[str], taken: set[str]) -> str:
    """The first of ``candidates`` not in ``taken``, else the last one with a counter
    (``#2``, ``#3``, ...); it joins ``taken``."""
    for name in candidates:
        if name not in taken:
            break
    else:
        k = 2
        while f"{name}#{k}" in taken:
            k += 1
        name = f"{name}#{k}"
    taken.add(name)
    return name


def generate(world: World) -> list[Subtask]:
    """One subtask per ordered pair of waypoints of each room (area: the room's
    bounding box, walls included, its other waypoints excluded), rooms in order.

    Names are ``"<start>-><goal>"`` from the cells' labels. The same pair of cells
    through another room is qualified with that room (``d1->d3@r2``); waypoints that
    share a label get their coordinates (``g(3,1)->g(2,2)``); a counter settles any
    remaining clash, so names are always unique."""
    out: list[Subtask] = []
    names: set[str] = set()
    pairs: set[tuple[Cell, Cell]] = set()
    every = _all_waypoints(world)
    for r, room in enumerate(world.room_labels):
        area = world.room_bbox(room)
        marked = _marked_in(world, area)
        for a, b in itertools.permutations(every[r], 2):
            base = default_name(world, a, b)
            coords = (f"{world.cell_name(a)}({a[0]},{a[1]})->"
                      f"{world.cell_name(b)}({b[0]},{b[1]})")
            candidates = ([base, f"{base}@{room}", f"{coords}@{room}"] if (a, b) in pairs
                          else [base, coords, f"{coords}@{room}"])
            pairs.add((a, b))
            out.append(Subtask(unique_name(candidates, names), a, b, area,
                               exclude=marked - {a, b}))
    return out


def obstacle_rooms(world: World, subtask: Subtask) -> list[int]:
    """The rooms (indices into ``world.room``) that have obstacles and a cell inside
    ``subtask``'s area, sorted: the obstacles the subtask can meet (any other one
    can only be met after leaving the area, which fails anyway)."""
    x, y, w, h = subtask.area
    inside = {int(r) for r in np.unique(world.room[y:y + h, x:x + w]) if r >= 0}
    return sorted(r for r in inside if np.any(world.obstacle_rooms == r))


def declared_rooms(world: World, pairs: Iterable[tuple[Cell, Cell]],
                   rooms: Iterable[str]) -> list[Subtask]:
    """Whole-grid subtasks that may only pass through the listed rooms.

    The thesis declared, for each of its big four-room subtasks, the room labels
    that may hold before completion (``[r1, r2]`` for ``start -> p``) without
    enforcing them. Here the declaration is made true: every cell of a room outside
    ``rooms`` (:meth:`World.room_of`) is excluded, so entering such a room fails the
    subtask in training, in estimation and in the controller, and the product rule
    sees only the declared rooms' letters. Doors belong to no room and stay.
    """
    allowed = set(rooms)
    area = (0, 0, world.width, world.height)
    banned = frozenset(
        (x, y) for y in range(world.height) for x in range(world.width)
        if not world.is_wall((x, y)) and world.room_of((x, y)) not in allowed | {None})
    return [Subtask(default_name(world, a, b), a, b, area,
                    exclude=banned - {a, b}) for a, b in pairs]


# ------------------------------------------------------------------- files
def _cell(value: Any, what: str, where: str) -> Cell:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise SubtaskError(f"{where}: {what} must be [x, y] (two integers)")
    return (int(value[0]), int(value[1]))


def _labels(value: Any, what: str, where: str) -> frozenset[str] | None:
    if value is None:
        return None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SubtaskError(f"{where}: {what} must be a list of strings")
    for v in value:
        problem = atom_problem(v)
        if problem is not None:
            raise SubtaskError(f"{where}: {what}: {v!r} {problem}")
    if what == "possible" and len(value) > MAX_POSSIBLE_ATOMS:
        raise SubtaskError(f"{where}: possible lists {len(set(value))} atoms; at most "
                           f"{MAX_POSSIBLE_ATOMS} are allowed (every subset of them is a "
                           "letter the planner checks)")
    return frozenset(value)


def subtasks_from_records(records: Sequence[Any], world: World, source: str) -> list[Subtask]:
    """Subtasks from parsed TOML/JSON records (dicts), validated."""
    out: list[Subtask] = []
    for i, rec in enumerate(records):
        where = f"{source}: subtask {i + 1}"
        if not isinstance(rec, dict):
            raise SubtaskError(f"{where}: expected a table")
        unknown = set(rec) - {"name", "start", "goal", "area", "labels", "possible", "exclude"}
        if unknown:
            raise SubtaskError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
        for key in ("start", "goal", "area"):
            if key not in rec:
                raise SubtaskError(f"{where}: missing {key!r}")
        start = _cell(rec["start"], "start", where)
        goal = _cell(rec["goal"], "goal", where)
        area = rec["area"]
        if (not isinstance(area, list) or len(area) != 4
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in area)):
            raise SubtaskError(f"{where}: area must be [x, y, width, height] (four integers)")
        name = rec.get("name", default_name(world, start, goal))
        if not isinstance(name, str) or not name:
            raise SubtaskError(f"{where}: name must be a non-empty string")
        if control_character(name) is not None:  # printed back: no terminal control codes
            raise SubtaskError(f"{where}: name {shown(name)!r} may not hold control "
                               "characters")
        exclude = rec.get("exclude", [])
        if not isinstance(exclude, list):
            raise SubtaskError(f"{where}: exclude must be a list of [x, y] cells")
        out.append(Subtask(name, start, goal, (area[0], area[1], area[2], area[3]),
                           _labels(rec.get("labels"), "labels", where),
                           _labels(rec.get("possible"), "possible", where),
                           frozenset(_cell(c, "each excluded cell", where) for c in exclude)))
    validate(out, world, source)
    return out


def loads_subtasks(text: str, world: World, source: str = "<string>") -> list[Subtask]:
    """Parse and validate a TOML subtask file."""
    try:
        doc = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise SubtaskError(f"{source}: invalid TOML: {exc}") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of 5,000 digits
        raise SubtaskError(f"{source}: invalid TOML: {exc or 'nested too deeply'}") from None
    records = doc.get("subtask")
    if not isinstance(records, list) or not records:
        raise SubtaskError(f"{source}: expected [[subtask]] tables")
    return subtasks_from_records(records, world, source)


def dumps_subtasks(subtasks: Sequence[Subtask], world: World | None = None) -> str:
    """Subtasks as a TOML file that :func:`loads_subtasks` reads back."""
    lines = []
    if world is not None:
        lines.append(f"# {len(subtasks)} subtasks for world {world.name!r}")
    for s in subtasks:
        lines.append("")
        lines.append("[[subtask]]")
        lines.append(f"name = {json.dumps(s.name)}")
        lines.append(f"start = [{s.start[0]}, {s.start[1]}]")
        lines.append(f"goal = [{s.goal[0]}, {s.goal[1]}]")
        lines.append(f"area = [{', '.join(str(v) for v in s.area)}]")
        if s.labels is not None:
            lines.append(f"labels = {json.dumps(sorted(s.labels))}")
        if s.possible is not None:
            lines.append(f"possible = {json.dumps(sorted(s.possible))}")
        if s.exclude:
            cells = sorted(s.exclude, key=lambda c: (c[1], c[0]))
            lines.append(f"exclude = [{', '.join(f'[{x}, {y}]' for x, y in cells)}]")
    return "\n".join(lines) + "\n"


def builtin_set(name: str, world: World) -> list[Subtask]:
    """A built-in subtask set (see :data:`BUILTIN_SETS`) for its world."""
    if name in ("four-rooms/small", "nine-rooms/all"):
        expected = name.split("/")[0]
        if world.name != expected:
            raise SubtaskError(f"subtask set {name!r} belongs to world {expected!r}")
        return generate(world)
    if name == "four-rooms/big":
        if world.name != "four-rooms":
            raise SubtaskError("subtask set 'four-rooms/big' belongs to world 'four-rooms'")
        s, p, g = (1, 1), (13, 1), (13, 13)
        rooms = {(s, p): {"r1", "r2"}, (s, g): {"r1", "r2", "r3", "r4"},
                 (p, g): {"r2", "r4"}}
        return [*itertools.chain.from_iterable(
            declared_rooms(world, [(a, b), (b, a)], allowed)
            for (a, b), allowed in rooms.items())]
    raise SubtaskError(f"no built-in subtask set {name!r} (built-in: {', '.join(BUILTIN_SETS)})")


def load_subtasks(spec: str | Path | None, world: World) -> list[Subtask]:
    """Subtasks by built-in set name, by file path, or (``None``, ``"all"``,
    ``"generated"``) generated from the world.

    Short set names are accepted relative to the world (``small``, ``big``).
    """
    if spec is None or str(spec) in ("all", "generated"):
        return generate(world)
    text = str(spec)
    if text in BUILTIN_SETS:
        return builtin_set(text, world)
    if f"{world.name}/{text}" in BUILTIN_SETS:
        return builtin_set(f"{world.name}/{text}", world)
    path = Path(text)
    if not path.is_file():
        raise SubtaskError(f"no such subtask set or file: {text!r} (built-in sets: "
                           f"{', '.join(BUILTIN_SETS)})")
    try:
        content = read_input_text(path, "subtask file")
    except OSError as exc:
        raise SubtaskError(f"{text}: cannot read: {exc.strerror or exc}") from None
    return loads_subtasks(content, world, text)
