"""DiRL's continuous rooms (Jothimurugan et al., NeurIPS 2021) as a batched domain.

The field's shared compositional benchmark, as DiRL's own code defines it (our
reading of its ``rooms`` environment, written anew; see ``docs/rooms.md``):

- **Layout**: ``rows x cols`` rooms; room ``(r, c)`` is the square
  ``[10r, 10r+8] x [10c, 10c+8]``: rooms are 8 units wide and the walls between them
  2 units thick. A door is a passage 2 units wide at relative coordinates ``[3, 5]``
  through the wall between two adjacent rooms, where the layout has that edge. The
  state is the position ``(s0, s1)``, ``s0`` along the rows.
- **Actions**: ``a`` in ``[-1, 1]^2`` (clipped): speed ``v = a0`` (units per step, so
  at most 1), heading ``theta = a1 * pi / 2``; the move is ``(v cos theta,
  v sin theta)``. A move whose end point is outside the grid or inside a wall, or
  whose segment crosses a wall outside a door, leaves the position unchanged (the
  step still counts). No noise: the randomness is the start position.
- **Regions**: the *centre* of room ``(r, c)``, ``[10r+3, 10r+5] x [10c+3, 10c+5]``:
  atom ``c<r><c>`` is true there (at most one atom holds at a time). Episodes start
  uniformly in the centre of room ``(0, 0)``.
- **Subtasks** (:func:`room_subtasks`): from a room's centre (a uniform start in it)
  to a centre one or two rooms away through doors, inside those rooms and their
  doors; a two-room chain must not touch the middle room's centre (that is its
  operation area), so it can pass a room a task says to avoid.

Built-in layouts: :data:`ROOMS16` (DiRL's ``-e 3``, all 24 doors),
:data:`ROOMS16_BLOCKED` (``-e 4``), :data:`ROOMS9` (``-e 2``). The specifications
phi1-phi5 of DiRL's 16-rooms experiment are :data:`PHI` (LTLf over the centre atoms).
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.domains.base import Capabilities, DomainError, Letter, SubtaskSpec

Room = tuple[int, int]

#: Room width, wall thickness, the door's relative span, and one room plus one wall.
ROOM, WALL, DOOR, CELL = 8.0, 2.0, (3.0, 5.0), 10.0
#: The centre square's relative span.
CENTRE = (3.0, 5.0)
#: How far beside a middle room's centre a straight chain's shaping path passes.
SIDE = 2.5


def atom(room: Room) -> str:
    """The atom of a room's centre: ``c12`` for row 1, column 2 (DiRL's names); with a
    row or column of 10 or more ``c1_12``, so that no two rooms of any layout share
    one ((1, 11) and (11, 1) would both be ``c111``)."""
    r, c = room
    return f"c{r}{c}" if r < 10 and c < 10 else f"c{r}_{c}"


@dataclass(frozen=True)
class Layout:
    """A rooms layout.

    :param name: its name.
    :param rows: rooms along ``s0``.
    :param cols: rooms along ``s1``.
    :param doors: the pairs of adjacent rooms with a door between them.
    """

    name: str
    rows: int
    cols: int
    doors: frozenset[frozenset[Room]]

    def __post_init__(self) -> None:
        for d in self.doors:
            a, b = sorted(d)
            if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1 or not (self.has(a) and self.has(b)):
                raise DomainError(f"layout {self.name}: {a}-{b} is not a pair of adjacent rooms")

    def has(self, room: Room) -> bool:
        """Whether ``room`` is in the layout."""
        return 0 <= room[0] < self.rows and 0 <= room[1] < self.cols

    def door(self, a: Room, b: Room) -> bool:
        """Whether a door joins rooms ``a`` and ``b``."""
        return frozenset((a, b)) in self.doors

    @property
    def rooms(self) -> list[Room]:
        """Every room, row by row."""
        return [(r, c) for r in range(self.rows) for c in range(self.cols)]

    def neighbours(self, room: Room) -> list[Room]:
        """The rooms a door joins to ``room`` (up, left, down, right)."""
        r, c = room
        return [n for n in ((r - 1, c), (r, c - 1), (r + 1, c), (r, c + 1))
                if self.has(n) and self.door(room, n)]


def _grid_doors(rows: int, cols: int, closed: Iterable[tuple[Room, Room]] = ()) -> frozenset[
        frozenset[Room]]:
    shut = {frozenset(p) for p in closed}
    out = set()
    for r in range(rows):
        for c in range(cols):
            for n in ((r + 1, c), (r, c + 1)):
                if n[0] < rows and n[1] < cols and frozenset(((r, c), n)) not in shut:
                    out.add(frozenset(((r, c), n)))
    return frozenset(out)


#: DiRL's 16 rooms with every door open (its ``-e 3``).
ROOMS16 = Layout("rooms16", 4, 4, _grid_doors(4, 4))
#: DiRL's 16 rooms with four doors closed (its ``-e 4``).
ROOMS16_BLOCKED = Layout("rooms16-blocked", 4, 4, _grid_doors(4, 4, [
    ((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 3), (2, 3)), ((2, 2), (3, 2))]))
#: DiRL's 9 rooms (its ``-e 2``): nine doors.
ROOMS9 = Layout("rooms9", 3, 3, frozenset(frozenset(p) for p in [
    ((0, 0), (0, 1)), ((0, 0), (1, 0)), ((0, 1), (0, 2)), ((1, 0), (1, 1)),
    ((1, 0), (2, 0)), ((1, 1), (1, 2)), ((2, 0), (2, 1)), ((2, 1), (2, 2)),
    ((2, 2), (1, 2))]))
#: The built-in layouts by name.
LAYOUTS = {x.name: x for x in (ROOMS16, ROOMS16_BLOCKED, ROOMS9)}
#: One line about each built-in layout (``moprl worlds``).
LAYOUT_DESCRIPTIONS = {
    "rooms16": "DiRL's 16 rooms, every door open; a point robot, continuous moves",
    "rooms16-blocked": "DiRL's 16 rooms with four doors closed",
    "rooms9": "DiRL's 9 rooms, nine doors",
}


# ----------------------------------------------------------------- geometry
def room_of(pos: NDArray[np.float64]) -> NDArray[np.int64]:
    """The room index ``(r, c)`` of each position (``(N, 2)``), walls included in the
    room above / to the left of them."""
    out: NDArray[np.int64] = np.floor(pos / CELL).astype(np.int64)
    return out


def legal(layout: Layout, pos: NDArray[np.float64], door_tab: NDArray[np.bool_],
          ) -> NDArray[np.bool_]:
    """Whether each position is inside the grid and not in a wall (a room, or a door
    that is open). ``door_tab[r, c, 0]``: a door from ``(r, c)`` to ``(r+1, c)``;
    ``[..., 1]``: to ``(r, c+1)``."""
    size = np.array([layout.rows, layout.cols]) * CELL
    inside = (pos >= 0).all(axis=1) & (pos <= size).all(axis=1)
    room = room_of(pos)
    inside &= (room[:, 0] < layout.rows) & (room[:, 1] < layout.cols)
    r = np.clip(room[:, 0], 0, layout.rows - 1)
    c = np.clip(room[:, 1], 0, layout.cols - 1)
    p = pos - room * CELL
    in_room = (p[:, 0] <= ROOM) & (p[:, 1] <= ROOM)
    down = (p[:, 0] > ROOM) & (p[:, 1] >= DOOR[0]) & (p[:, 1] <= DOOR[1]) & door_tab[r, c, 0]
    right = (p[:, 1] > ROOM) & (p[:, 0] >= DOOR[0]) & (p[:, 0] <= DOOR[1]) & door_tab[r, c, 1]
    out: NDArray[np.bool_] = inside & (in_room | down | right)
    return out


def clear(s1: NDArray[np.float64], s2: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether the segment from each legal ``s1`` to each legal ``s2`` stays out of the
    walls: moves shorter than a wall is thick cross at most one room boundary, and a
    move between a room and a door passage must cross that boundary inside the door."""
    p1 = s1 - room_of(s1) * CELL
    p2 = s2 - room_of(s2) * CELL
    room1: NDArray[np.bool_] = np.asarray((p1 <= ROOM).all(axis=1))
    room2: NDArray[np.bool_] = np.asarray((p2 <= ROOM).all(axis=1))
    ok: NDArray[np.bool_] = np.asarray(room1 == room2)  # both in rooms, or both in passages
    mixed = ~ok
    if mixed.any():
        # a = the end in a room, b = the end in a passage
        a = np.where(room1[:, None], s1, s2)[mixed]
        b = np.where(room1[:, None], s2, s1)[mixed]
        pb = b - room_of(b) * CELL
        axis = np.where(pb[:, 0] > ROOM, 0, 1)  # 0: a passage down, 1: to the right
        rows = np.arange(a.shape[0])
        ra, rb = room_of(a), room_of(b)
        same = (ra == rb).all(axis=1)
        # the boundary crossed: the room's far side (same room) or the next room's near side
        line = np.where(same, rb[rows, axis] * CELL + ROOM, (rb[rows, axis] + 1) * CELL)
        other = 1 - axis
        da, db = a[rows, axis], b[rows, axis]
        t = (line - da) / np.where(db == da, 1.0, db - da)
        cross = a[rows, other] + t * (b[rows, other] - a[rows, other])
        rel = cross - rb[rows, other] * CELL
        ok[mixed] = (rel >= DOOR[0]) & (rel <= DOOR[1])
    return ok


def in_centre(pos: NDArray[np.float64], room: Room) -> NDArray[np.bool_]:
    """Whether each position is in the centre square of ``room``."""
    lo = np.array(room, dtype=np.float64) * CELL + CENTRE[0]
    hi = np.array(room, dtype=np.float64) * CELL + CENTRE[1]
    out: NDArray[np.bool_] = np.asarray(((pos >= lo) & (pos <= hi)).all(axis=1))
    return out


def _passage_ends(a: Room, b: Room) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ends of the door passage between adjacent rooms ``a`` and ``b`` on its
    middle line, ``a``'s side first."""
    lo = min(a, b)
    mid = (DOOR[0] + DOOR[1]) / 2
    axis = 0 if a[1] == b[1] else 1  # the rows differ: a passage down from lo
    near, far = np.zeros(2), np.zeros(2)
    for p, off in ((near, ROOM), (far, CELL)):
        p[axis] = lo[axis] * CELL + off
        p[1 - axis] = lo[1 - axis] * CELL + mid
    return (near, far) if a == lo else (far, near)


# ----------------------------------------------------------------- subtasks
@dataclass(frozen=True)
class RoomsSubtask:
    """A subtask's geometry: the chain of rooms it crosses.

    :param chain: the rooms from start to goal (adjacent, joined by doors).
    """

    chain: tuple[Room, ...]

    @property
    def name(self) -> str:
        return "->".join(atom(r) for r in (self.chain[0], self.chain[-1])) + (
            "" if len(self.chain) == 2 else "@" + "".join(atom(r) for r in self.chain[1:-1]))


def room_subtasks(layout: Layout, longest: int = 2, max_steps: int = 30,
                  ) -> list[tuple[SubtaskSpec, RoomsSubtask]]:
    """The generated subtasks: for every chain of ``2 .. longest + 1`` distinct rooms
    joined by doors, one from the first room's centre to the last's, its area the
    chain's rooms and doors minus the middle rooms' centres.

    :param longest: the most doors a subtask passes (1: adjacent rooms only).
    :param max_steps: each subtask's step cap per door passed.
    """
    chains: list[tuple[Room, ...]] = [(r,) for r in layout.rooms]
    out: list[tuple[SubtaskSpec, RoomsSubtask]] = []
    for _ in range(longest):
        chains = [(*ch, n) for ch in chains for n in layout.neighbours(ch[-1]) if n not in ch]
        out += [chain_subtask(ch, max_steps) for ch in chains]
    return out


def chain_subtask(chain: Sequence[Room], max_steps: int = 30,
                  ) -> tuple[SubtaskSpec, RoomsSubtask]:
    """The subtask along a chain of rooms (see :func:`room_subtasks`)."""
    ch = tuple(chain)
    geo = RoomsSubtask(ch)
    return (SubtaskSpec(geo.name, atom(ch[0]), atom(ch[-1]), frozenset({atom(ch[-1])}),
                        frozenset({atom(ch[0])}), None, max_steps * (len(ch) - 1),
                        " ".join(atom(r) for r in ch)), geo)


def _checked_chain(layout: Layout, chain: Sequence[Room]) -> tuple[Room, ...]:
    """``chain`` as a tuple of rooms, refused unless it is at least two distinct rooms
    of ``layout``, each joined to the next by a door."""
    if isinstance(chain, str):
        raise DomainError(f"a chain is a sequence of (row, column) rooms, not {chain!r}")
    try:
        rooms = tuple((int(r), int(c)) for r, c in chain)
    except (TypeError, ValueError):
        raise DomainError(f"a chain is a sequence of (row, column) rooms, not "
                          f"{chain!r}") from None
    if len(rooms) < 2 or len(set(rooms)) != len(rooms):
        raise DomainError(f"chain {rooms}: at least two rooms, none twice")
    for room in rooms:
        if not layout.has(room):
            raise DomainError(f"chain {rooms}: room {room} is outside layout {layout.name!r} "
                              f"({layout.rows} x {layout.cols})")
    for a, b in itertools.pairwise(rooms):
        if not layout.door(a, b):
            raise DomainError(f"chain {rooms}: no door joins {a} and {b} in layout "
                              f"{layout.name!r}")
    return rooms


def shortest_chain(layout: Layout, a: Room, b: Room) -> tuple[Room, ...] | None:
    """A shortest chain of rooms joined by doors from ``a`` to ``b`` (breadth first,
    neighbours in the order up, left, down, right), or ``None``."""
    prev: dict[Room, Room | None] = {a: None}
    frontier = [a]
    while frontier and b not in prev:
        nxt = []
        for r in frontier:
            for n in layout.neighbours(r):
                if n not in prev:
                    prev[n] = r
                    nxt.append(n)
        frontier = nxt
    if b not in prev:
        return None
    out = [b]
    while (p := prev[out[-1]]) is not None:
        out.append(p)
    return tuple(reversed(out))


def dirl_chains(layout: Layout, formula: str) -> list[tuple[Room, ...]]:
    """DiRL's abstract graph of a task, as chains: from the start's centre, one edge per
    step of the task's automaton from one of its regions (a centre it names) to
    another (that moves the automaton and does not reject), each along a shortest
    chain of rooms; breadth first over (region, automaton state)."""
    from moprl.tasks import compile

    rooms = {atom(r): r for r in layout.rooms}
    letters = (frozenset(), *(frozenset({a}) for a in rooms))
    dfa = compile(formula, letters=letters)
    targets = [a for a in sorted(dfa.atoms) if a in rooms]
    start = (0, 0)
    q0 = dfa.step(dfa.initial, {atom(start)})
    seen = {(start, q0)}
    queue = [(start, q0)]
    out: list[tuple[Room, ...]] = []
    while queue:
        room, q = queue.pop(0)
        if dfa.is_accepting(q):
            continue
        for a in targets:
            goal = rooms[a]
            q2 = dfa.step(q, {a})
            if goal == room or q2 == q or dfa.is_rejecting(q2):
                continue
            ch = shortest_chain(layout, room, goal)
            if ch is None:
                continue
            if ch not in out:
                out.append(ch)
            if (goal, q2) not in seen:
                seen.add((goal, q2))
                queue.append((goal, q2))
    return out


# ----------------------------------------------------------------- the domain
class RoomsDomain:
    """A rooms layout and its subtasks as a :class:`~moprl.domains.base.Domain`.

    :param layout: the layout.
    :param longest: the most doors one subtask passes (see :func:`room_subtasks`).
    :param max_steps: a subtask's step cap per door it passes.
    :param only: keep only these subtask names (``None``: all).
    :param chains: the subtasks are exactly these chains of rooms instead of the
        generated ones (DiRL-style edges, :func:`dirl_chains`).
    :param map_free: a policy sees only its position and the vector to the goal centre,
        and the shaping is the straight distance to the goal centre (DiRL's reward);
        by default it also sees the unit vector to the next waypoint of a path through
        the doors and that path's length, computed from the map.
    """

    capabilities = Capabilities()

    def __init__(self, layout: Layout = ROOMS16, longest: int = 2, max_steps: int = 30,
                 only: Iterable[str] | None = None,
                 chains: Sequence[Sequence[Room]] | None = None,
                 map_free: bool = False) -> None:
        self.layout = layout
        self.map_free = bool(map_free)
        self.longest = longest
        self.max_steps = max_steps
        if isinstance(only, str):
            raise DomainError(f"only must be a collection of subtask names, not the string "
                              f"{only!r} (for one subtask: [{only!r}])")
        self.only = None if only is None else frozenset(only)
        made = (room_subtasks(layout, longest, max_steps) if chains is None
                else [chain_subtask(_checked_chain(layout, ch), max_steps) for ch in chains])
        names = [s.name for s, _ in made]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise DomainError(f"chains: {', '.join(twice)} given more than once")
        if self.only is not None:
            unknown = sorted(self.only - set(names))
            if unknown:
                raise DomainError(f"only: no subtask named {', '.join(map(repr, unknown))} "
                                  f"in layout {layout.name!r}")
        pairs = [(s, g) for s, g in made if self.only is None or s.name in self.only]
        if not pairs:
            raise DomainError(f"layout {layout.name!r}: no subtask to train (chains or only "
                              "select none)")
        self._geo = {s.name: g for s, g in pairs}
        self.subtasks: tuple[SubtaskSpec, ...] = tuple(s for s, _ in pairs)
        tab = np.zeros((layout.rows, layout.cols, 2), dtype=bool)
        for r, c in layout.rooms:
            tab[r, c, 0] = layout.door((r, c), (r + 1, c))
            tab[r, c, 1] = layout.door((r, c), (r, c + 1))
        self.door_table = tab
        self.atoms: tuple[str, ...] = tuple(atom(r) for r in layout.rooms)

    @property
    def name(self) -> str:
        return self.layout.name

    @property
    def start(self) -> str:
        return atom((0, 0))

    @property
    def start_letter(self) -> Letter:
        return frozenset({atom((0, 0))})

    @property
    def letters(self) -> tuple[Letter, ...]:
        return (frozenset(), *tuple(frozenset({a}) for a in self.atoms))

    def geometry(self, subtask: SubtaskSpec | str) -> RoomsSubtask:
        """The room chain of a subtask."""
        name = subtask if isinstance(subtask, str) else subtask.name
        return self._geo[name]

    def episodes(self, n: int, seed: int | np.random.Generator | None) -> RoomsEpisodes:
        return RoomsEpisodes(self, n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """See :meth:`RoomsEpisodes.observe` (7 numbers; 4 map-free)."""
        return spaces.Box(-np.inf, np.inf, (4 if self.map_free else 7,), dtype=np.float32)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """Speed and heading, each in ``[-1, 1]``."""
        return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def fingerprint(self) -> str:
        doors = sorted(tuple(sorted(d)) for d in self.layout.doors)
        parts: tuple[Any, ...] = (self.layout.name, self.layout.rows, self.layout.cols, doors,
                                  ROOM, WALL, DOOR, CENTRE, [s.to_json() for s in self.subtasks])
        if self.map_free:  # another observation and shaping (the default's text unchanged)
            parts += ("map-free",)
        text = repr(parts)
        return hashlib.sha256(text.encode()).hexdigest()


class RoomsEpisodes:
    """``n`` positions in a rooms layout, stepped together (numpy).

    :param domain: the domain.
    :param n: number of episodes.
    :param seed: seed of the start positions.
    """

    def __init__(self, domain: RoomsDomain, n: int,
                 seed: int | np.random.Generator | None) -> None:
        self.domain = domain
        self.n = n
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.pos = np.zeros((n, 2))
        self._cache: dict[str, tuple[NDArray[np.float64], ...]] = {}

    def _start_room(self, at: SubtaskSpec | None) -> Room:
        return (0, 0) if at is None else self.domain.geometry(at).chain[0]

    def reset(self, at: SubtaskSpec | None = None,
              indices: NDArray[np.int64] | None = None) -> None:
        """Uniform positions in the centre of the start room (of ``at``, or ``(0, 0)``)."""
        idx = np.arange(self.n) if indices is None else np.asarray(indices)
        room = np.array(self._start_room(at), dtype=np.float64)
        self.pos[idx] = room * CELL + CENTRE[0] + self.rng.random((idx.size, 2)) * (
            CENTRE[1] - CENTRE[0])

    def step(self, actions: NDArray[np.float64], active: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Move the active positions (blocked moves stay); nothing ever fails."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.n, 2), -1.0, 1.0)
        v, theta = a[:, 0] * (WALL / 2), a[:, 1] * (np.pi / 2)
        nxt = self.pos + np.stack([v * np.cos(theta), v * np.sin(theta)], axis=1)
        ok = active & legal(self.domain.layout, nxt, self.domain.door_table)
        ok[ok] = clear(self.pos[ok], nxt[ok])
        self.pos[ok] = nxt[ok]
        return np.zeros(self.n, dtype=bool)

    def letters(self) -> NDArray[np.uint64]:
        """The centre atom the position is in, if any."""
        room = room_of(self.pos)
        out = np.zeros(self.n, dtype=np.uint64)
        lay = self.domain.layout
        valid = (room[:, 0] < lay.rows) & (room[:, 1] < lay.cols)
        p = self.pos - room * CELL
        centre = valid & ((p >= CENTRE[0]) & (p <= CENTRE[1])).all(axis=1)
        idx = room[:, 0] * lay.cols + room[:, 1]
        out[centre] = (np.uint64(1) << idx[centre].astype(np.uint64))
        return out

    def _geo(self, subtask: SubtaskSpec) -> tuple[NDArray[Any], ...]:
        """The shaping path of a subtask: through each door's passage from its near
        end to its far end, beside the centre of a room the chain passes straight
        through, to the goal centre. Returns the chain, the waypoints, the path length
        left after each, per chain index the first waypoint ahead in the room and in
        the passage leading into it, per chain index the side waypoint (or -1), the
        start room's corner and the goal centre."""
        got = self._cache.get(subtask.name)
        if got is None:
            chain = self.domain.geometry(subtask).chain
            goal = np.array(chain[-1], dtype=np.float64) * CELL + sum(CENTRE) / 2
            ways: list[NDArray[np.float64]] = []
            in_room, in_passage, side_at, nears = [], [], [], []
            for i, room in enumerate(chain):
                in_passage.append(len(ways) - 1 if i else 0)  # the far end just added
                in_room.append(len(ways))
                side_at.append(-1)
                if i + 1 == len(chain):
                    break
                nxt = chain[i + 1]
                if i > 0 and (chain[i - 1][0] == nxt[0] or chain[i - 1][1] == nxt[1]):
                    side = np.array(room, dtype=np.float64) * CELL + sum(CENTRE) / 2
                    side[1 if room[1] == nxt[1] else 0] += SIDE
                    side_at[-1] = len(ways)
                    ways.append(side)
                nears.append(len(ways))
                ways.extend(_passage_ends(room, nxt))
            ways.append(goal)
            w = np.array(ways)
            legs = np.linalg.norm(np.diff(w, axis=0), axis=1)
            rest = np.concatenate([np.cumsum(legs[::-1])[::-1], [0.0]])
            is_near = np.zeros(len(ways), dtype=bool)
            is_near[nears] = True
            got = (np.array(chain, dtype=np.int64), w, rest, np.array(in_room),
                   np.array(in_passage), np.array(side_at),
                   np.array(chain[0], dtype=np.float64) * CELL, goal, is_near)
            self._cache[subtask.name] = got
        return got

    def observe(self, subtask: SubtaskSpec, idx: NDArray[np.int64]) -> NDArray[np.float32]:
        """Per episode (units of one room): the position from the start room's corner,
        the vector to the goal centre, the unit vector to the shaping path's next
        waypoint and the path's length left (what the grid's learner gets from its
        distance features: the map is known)."""
        geo = self._geo(subtask)
        ways, rest, corner, goal = geo[1], geo[2], geo[6], geo[7]
        i = np.asarray(idx)
        p = self.pos[i]
        if self.domain.map_free:  # position and goal vector only (DiRL's observation)
            return np.concatenate([(p - corner) / CELL, (goal - p) / CELL],
                                  axis=1).astype(np.float32)
        k = self._ahead(subtask)[i]
        to = ways[k] - p
        norm = np.linalg.norm(to, axis=1, keepdims=True)
        unit = to / np.maximum(norm, 1e-9)
        left = norm[:, 0] + rest[k]  # = distance(subtask)[i]
        return np.concatenate([(p - corner) / CELL, (goal - p) / CELL, unit,
                               left[:, None] / CELL], axis=1).astype(np.float32)

    def reached(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """In the goal room's centre."""
        return in_centre(self.pos, self.domain.geometry(subtask).chain[-1])

    def _chain_index(self, subtask: SubtaskSpec, passages: bool = False,
                     ) -> NDArray[np.int64]:
        """Per position: the index in the chain of the room it is in or whose door
        passage it is in (the passage counts with the room it leads to), else -1;
        with ``passages`` also whether it is in a passage."""
        chain = self._geo(subtask)[0]
        room = room_of(self.pos)
        p = self.pos - room * CELL
        in_passage = ~(p <= ROOM).all(axis=1)
        out = np.full(self.n, -1, dtype=np.int64)
        for i, rc in enumerate(chain.tolist()):
            here = (room == rc).all(axis=1)
            out[here & ~in_passage] = i
            if i + 1 < len(chain):  # the passage between chain[i] and chain[i+1]
                a, b = tuple(rc), tuple(chain[i + 1].tolist())
                lo = min(a, b)
                down = a[1] == b[1]
                passage = (room == lo).all(axis=1) & in_passage & (
                    (p[:, 0] > ROOM) if down else (p[:, 1] > ROOM))
                out[passage] = i + 1
        if passages:
            return np.where(in_passage & (out >= 0), -2 - out, out)
        return out

    def inside(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """In one of the chain's rooms or doors, and not in a middle room's centre."""
        chain = self.domain.geometry(subtask).chain
        ok = self._chain_index(subtask) >= 0
        for mid in chain[1:-1]:
            ok &= ~in_centre(self.pos, mid)
        return ok

    def _ahead(self, subtask: SubtaskSpec) -> NDArray[np.int64]:
        """Per position, the index of the shaping path's next waypoint."""
        chain, ways, _, in_room, in_passage, side_at = self._geo(subtask)[:6]
        idx = self._chain_index(subtask, passages=True)
        passage = idx <= -2
        i = np.where(passage, -2 - idx, np.maximum(idx, 0))
        k = np.where(passage, in_passage[i], in_room[i])
        side = side_at[i]
        has = ~passage & (side >= 0)
        if has.any():  # past the side waypoint: head for the next door
            nxt = chain[np.minimum(i + 1, len(chain) - 1)]
            axis = np.where(chain[i, 1] == nxt[:, 1], 0, 1)
            sign = np.sign(nxt[np.arange(self.n), axis] - chain[i, axis])
            rows = np.arange(self.n)
            past = (self.pos[rows, axis] - ways[np.maximum(side, 0), axis]) * sign >= 0
            k = np.where(has & past, side + 1, k)
        # within a unit of a passage's near end: its far end (the door is 2 wide, so
        # the segment from there crosses the wall inside it)
        near = self._geo(subtask)[8][k] & (np.linalg.norm(ways[k] - self.pos, axis=1) < 1.0)
        out: NDArray[np.int64] = np.where(near, k + 1, k)
        return out

    def waypoint(self, subtask: SubtaskSpec) -> NDArray[np.float64]:
        """Per position, the next point of the subtask's shaping path."""
        out: NDArray[np.float64] = self._geo(subtask)[1][self._ahead(subtask)]
        return out

    def distance(self, subtask: SubtaskSpec) -> NDArray[np.float64]:
        """Steps at full speed to the goal centre along the shaping path (:meth:`_geo`);
        outside the area, the path from the start room. Map-free: the straight
        distance to the goal centre."""
        ways, rest = self._geo(subtask)[1:3]
        if self.domain.map_free:  # the straight distance to the goal centre
            straight: NDArray[np.float64] = np.linalg.norm(self._geo(subtask)[7] - self.pos,
                                                           axis=1)
            return straight
        k = self._ahead(subtask)
        out: NDArray[np.float64] = np.linalg.norm(ways[k] - self.pos, axis=1) + rest[k]
        return out

    def snapshot(self, i: int) -> list[float]:
        return [float(v) for v in self.pos[i]]


# ----------------------------------------------------------------- the tasks
def _sequence(stages: Sequence[Sequence[tuple[Room, Room | None]]]) -> str:
    """LTLf of a sequence of stages, each a choice of (reach this centre, avoiding
    that centre until then)."""
    formula = "true"
    for stage in reversed(stages):
        parts = []
        for goal, avoid in stage:
            then = atom(goal) if formula == "true" else f"({atom(goal)} & {formula})"
            parts.append(f"(!{atom(avoid)} U {then})" if avoid else f"F {then}")
        formula = parts[0] if len(parts) == 1 else "(" + " | ".join(parts) + ")"
    return formula


Stages = list[list[tuple[Room, Room | None]]]
_S1: Stages = [[((2, 0), (1, 0)), ((0, 2), None)]]
_S2: Stages = [*_S1, [((2, 2), None)]]
_S3: Stages = [*_S2, [((2, 1), None), ((3, 2), None)], [((3, 1), None)]]
_S4: Stages = [*_S3, [((1, 1), None), ((3, 3), None)], [((1, 3), (2, 3))]]
_S5: Stages = [*_S4, [((1, 1), None), ((0, 3), None)], [((0, 1), None)]]
#: DiRL's 16-rooms specifications phi1-phi5 (its script's indices 9-13), avoid parts
#: as written: the avoided room's centre is a violation.
PHI = {f"phi{i}": _sequence(s) for i, s in enumerate((_S1, _S2, _S3, _S4, _S5), start=1)}

