"""Generated worlds: a rectangular grid of rooms joined by doors (for scale tests)."""

from __future__ import annotations

import numpy as np

from moprl.world.spec import World, loads_world

_DOOR_CHARS = [chr(c) for c in range(0x100, 0x2000)]  # one character per door


def rooms_grid(rows: int, cols: int, room: int = 6, goals: dict[str, tuple[int, int]] | None = None,
               obstacles_per_room: int = 1, seed: int = 0, name: str | None = None) -> World:
    """A ``rows x cols`` grid of ``room x room`` rooms; every pair of neighbouring
    rooms is joined by one door in the middle of their wall.

    :param rows: rooms per column.
    :param cols: rooms per row.
    :param room: interior size of each room in cells (>= 3).
    :param goals: label -> (room row, room column); the goal cell is drawn at a
        seeded random interior cell of that room.
    :param obstacles_per_room: moving obstacles in every room.
    :param seed: seed for the goal cells.
    :param name: the world's name (default ``rooms-RxC``).
    """
    if room < 3 or rows < 1 or cols < 1:
        raise ValueError("need rows, cols >= 1 and room >= 3")
    rng = np.random.default_rng(seed)
    h, w = rows * (room + 1) + 1, cols * (room + 1) + 1
    grid = np.full((h, w), "#", dtype="<U1")
    for r in range(rows):
        for c in range(cols):
            y0, x0 = r * (room + 1) + 1, c * (room + 1) + 1
            grid[y0:y0 + room, x0:x0 + room] = "."
    symbols = ['S = { labels = ["start"] }']
    doors = 0
    mid = room // 2
    for r in range(rows):
        for c in range(cols):
            y0, x0 = r * (room + 1) + 1, c * (room + 1) + 1
            for dy, dx, cell in ((0, 1, (y0 + mid, x0 + room)), (1, 0, (y0 + room, x0 + mid))):
                if r + dy < rows and c + dx < cols:
                    ch = _DOOR_CHARS[doors]
                    doors += 1
                    grid[cell] = ch
                    symbols.append(f'"{ch}" = {{ labels = ["d{doors}"], door = true }}')
    grid[1, 1] = "S"
    for k, (label, (r, c)) in enumerate((goals or {}).items()):
        y0, x0 = r * (room + 1) + 1, c * (room + 1) + 1
        while True:
            y, x = y0 + int(rng.integers(0, room)), x0 + int(rng.integers(0, room))
            if grid[y, x] == ".":
                break
        grid[y, x] = chr(0x2100 + k)
        symbols.append(f'"{grid[y, x]}" = {{ labels = ["{label}"], color = "green" }}')
    rows_text = "\n".join("".join(row) for row in grid)
    obstacles = "\n".join(f"R{i + 1} = {obstacles_per_room}" for i in range(rows * cols))
    text = (f'name = "{name or f"rooms-{rows}x{cols}"}"\nroom_prefix = "R"\n'
            f'grid = """\n{rows_text}\n"""\n[symbols]\n' + "\n".join(symbols)
            + f"\n[obstacles]\n{obstacles}\n")
    return loads_world(text, "<generated>")
