"""Generated worlds: a rectangular grid of rooms joined by doors (``moprl worlds
generate``; scale tests and benchmarks)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

import numpy as np

from moprl.world.spec import World, loads_world, toml_string

_GOAL_CHARS = [chr(c) for c in range(0x2100, 0x2180)]  # one character per goal


@cache
def door_chars() -> tuple[str, ...]:
    """One character per door: the letters of the Basic Multilingual Plane from U+0100
    on (no space, combining mark, control or line break: each is one cell of the
    grid and reads back as one), 48,802 of them; the first 450 are those of moprl
    0.1, so its generated worlds are unchanged."""
    import unicodedata

    goals = set(_GOAL_CHARS)
    out = []
    for code in range(0x100, 0x10000):
        ch = chr(code)
        if unicodedata.category(ch).startswith("L") and not ch.isspace() \
                and len(f"a{ch}b".splitlines()) == 1 and ch not in goals:
            out.append(ch)
    return tuple(out)

#: The goals a generated world gets, in order: label and plot colour (the nine-room
#: world's four, then more).
GOALS = (("g", "green"), ("p", "purple"), ("y", "gold"), ("c", "cyan"), ("o", "orange"),
         ("b", "blue"), ("m", "magenta"), ("k", "black"))

#: Largest generated world, in rooms (a 100 x 100 grid of rooms is about 20,000 doors).
MAX_ROOMS = 10_000


def rooms_grid(rows: int, cols: int, room: int | tuple[int, int] = 6,
               goals: Mapping[str, tuple[int, int]] | None = None,
               obstacles_per_room: int = 1, seed: int = 0, name: str | None = None,
               colors: Mapping[str, str] | None = None, description: str | None = None,
               ) -> World:
    """A ``rows x cols`` grid of rooms; every pair of neighbouring rooms is joined
    by one door in the middle of their wall. The start is the top-left room's
    top-left cell; rooms are ``R1..R{rows*cols}``, row by row.

    :param rows: rooms per column.
    :param cols: rooms per row.
    :param room: interior size of each room in cells, ``n`` or ``(width, height)``
        (each >= 3).
    :param goals: label -> (room row, room column); the goal cell is drawn at a
        seeded random free interior cell of that room.
    :param obstacles_per_room: moving obstacles in every room (fewer than its free
        cells).
    :param seed: seed for the goal cells.
    :param name: the world's name (default ``rooms-RxC``).
    :param colors: label -> plot colour of a goal (default green).
    :param description: the world's one-line description.
    """
    rw, rh = (room, room) if isinstance(room, int) else room
    if rw < 3 or rh < 3 or rows < 1 or cols < 1:
        raise ValueError("need rows, cols >= 1 and rooms of at least 3 x 3 cells")
    if obstacles_per_room < 0:
        raise ValueError("obstacles per room must be >= 0")
    rng = np.random.default_rng(seed)
    h, w = rows * (rh + 1) + 1, cols * (rw + 1) + 1
    grid = np.full((h, w), "#", dtype="<U1")
    for r in range(rows):
        for c in range(cols):
            y0, x0 = r * (rh + 1) + 1, c * (rw + 1) + 1
            grid[y0:y0 + rh, x0:x0 + rw] = "."
    symbols = ['S = { labels = ["start"] }']
    doors = 0
    for r in range(rows):
        for c in range(cols):
            y0, x0 = r * (rh + 1) + 1, c * (rw + 1) + 1
            for dy, dx, cell in ((0, 1, (y0 + rh // 2, x0 + rw)),
                                 (1, 0, (y0 + rh, x0 + rw // 2))):
                if r + dy < rows and c + dx < cols:
                    ch = door_chars()[doors]
                    doors += 1
                    grid[cell] = ch
                    symbols.append(f'"{ch}" = {{ labels = ["d{doors}"], door = true }}')
    grid[1, 1] = "S"
    for k, (label, (r, c)) in enumerate((goals or {}).items()):
        if not (0 <= r < rows and 0 <= c < cols):
            raise ValueError(f"goal {label!r}: room ({r}, {c}) is outside the grid")
        y0, x0 = r * (rh + 1) + 1, c * (rw + 1) + 1
        free = [(y, x) for y in range(y0, y0 + rh) for x in range(x0, x0 + rw)
                if grid[y, x] == "."]
        if not free:
            raise ValueError(f"goal {label!r}: room ({r}, {c}) has no free cell")
        y, x = free[int(rng.integers(0, len(free)))]
        grid[y, x] = _GOAL_CHARS[k]
        color = (colors or {}).get(label, "green")
        symbols.append(f'"{grid[y, x]}" = {{ labels = ["{label}"], color = "{color}" }}')
    free_cells = rw * rh - (len(goals or {}) > 0)
    if obstacles_per_room >= free_cells:
        raise ValueError(f"{obstacles_per_room} obstacles do not fit a {rw} x {rh} room")
    rows_text = "\n".join("".join(row) for row in grid)
    obstacles = "\n".join(f"R{i + 1} = {obstacles_per_room}" for i in range(rows * cols)
                          if obstacles_per_room)
    if name is not None and not name.strip():
        raise ValueError("the world's name may not be empty (leave it out for "
                         f"rooms-{rows}x{cols})")
    desc = f"description = {toml_string(description)}\n" if description else ""
    title = toml_string(name if name is not None else f"rooms-{rows}x{cols}")
    text = (f'name = {title}\n{desc}room_prefix = "R"\n'
            f'grid = """\n{rows_text}\n"""\n[symbols]\n' + "\n".join(symbols)
            + f"\n[obstacles]\n{obstacles}\n")
    return loads_world(text, "<generated>")


def generated_world(rows: int, cols: int, room: tuple[int, int] = (5, 5), *,
                    obstacles: int = 1, goals: int | None = None, seed: int = 0,
                    name: str | None = None) -> World:
    """``moprl worlds generate``: a ``rows x cols`` grid of rooms with a start in the
    top-left room and ``goals`` labelled goals (:data:`GOALS`: ``g``, ``p``, ``y``,
    ``c``, ...) in distinct rooms drawn with ``seed`` among all but the start's,
    the first goal always in the room farthest from the start (the bottom-right
    one), so a reach task crosses the map. Deterministic: the same arguments give
    the same file.

    :param rows: rooms per column (>= 1).
    :param cols: rooms per row (>= 1).
    :param room: interior ``(width, height)`` of each room in cells (each >= 3).
    :param obstacles: moving obstacles per room (>= 0).
    :param goals: number of goals (0 to ``len(GOALS)``, and fewer than the rooms;
        default 4, or one fewer than the rooms where that is less).
    :param seed: seed of the goal rooms and cells.
    :param name: the world's name (default ``rooms-RxC``).
    """
    if rows < 1 or cols < 1 or rows * cols > MAX_ROOMS:
        raise ValueError(f"need 1 to {MAX_ROOMS} rooms, got {rows} x {cols}")
    if goals is None:
        goals = min(4, rows * cols - 1)
    if not 0 <= goals <= len(GOALS):
        raise ValueError(f"goals must be 0 to {len(GOALS)}")
    if goals > max(rows * cols - 1, 0) and goals:
        raise ValueError(f"{goals} goals need at least {goals + 1} rooms")
    rng = np.random.default_rng(seed)
    others = [(r, c) for r in range(rows) for c in range(cols)
              if (r, c) not in ((0, 0), (rows - 1, cols - 1))]
    picked = [(rows - 1, cols - 1)] if goals else []
    if goals > 1:
        order = rng.permutation(len(others))[:goals - 1]
        picked += [others[int(i)] for i in order]
    labels = GOALS[:goals]
    where = {lab: rc for (lab, _), rc in zip(labels, picked, strict=True)}
    desc = (f"{cols * (room[0] + 1) + 1} x {rows * (room[1] + 1) + 1}, generated: "
            f"{rows} x {cols} rooms of {room[0]} x {room[1]} cells, "
            f"{obstacles} moving obstacle(s) per room, goals "
            + (", ".join(lab for lab, _ in labels) or "none") + f" (seed {seed}).")
    return rooms_grid(rows, cols, room, where, obstacles, seed=seed, name=name,
                      colors=dict(labels), description=desc)
