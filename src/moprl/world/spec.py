"""World files: the TOML map format, its validation and the :class:`World` it loads.

A world is a rectangular grid of single-character cells::

    name = "four-rooms"
    room_prefix = "r"          # rooms are r1..rN, numbered row-major by first cell
    grid = \"\"\"
    ###############
    #S.....#.....p#
    ...
    \"\"\"
    [symbols]                  # every character but '#' and '.' must be declared
    S = { labels = ["start"] }
    p = { labels = ["p"], color = "purple" }   # color: optional, for plots
    1 = { labels = ["d1"], door = true }
    [obstacles]                # room label -> number of moving obstacles
    r1 = 1

Semantics (docs/design.md, "Worlds"):

- ``#`` is a wall, ``.`` a floor cell, any other character a declared symbol.
  Cells outside the grid behave like walls.
- Rooms are the 4-connected components of non-wall, non-door cells, numbered
  1..N in row-major order of their first cell and named ``room_prefix + number``.
- The *letter* of a cell (what the task's trace receives when the agent stands
  there) is its room's label (none for a door) plus the labels of its symbol.
- The start cell is the one cell whose symbol carries the label ``start``.
- Obstacles live on the *free* cells of their room: room cells without labels
  (doors, labelled cells and walls are never entered by an obstacle).

Coordinates are ``(x, y)``: ``x`` to the right, ``y`` down, ``(0, 0)`` the top-left
cell. Arrays are indexed ``[y, x]``.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from moprl.atoms import KEYWORDS, control_character, shown
from moprl.errors import MoprlError, WorldError
from moprl.io import env_limit, read_input_text
from moprl.world.paths import distances_from

# Lazy imports: scipy.ndimage is imported where rooms are labelled.

Cell = tuple[int, int]
Letter = frozenset[str]

WALL_CHAR = "#"
FLOOR_CHAR = "."
START_LABEL = "start"
#: Words that the task language reserves; a label may not be one of them.
RESERVED_WORDS = KEYWORDS
#: Most cells a world's grid may have (4 million, e.g. 2,000 x 2,000); raise it with
#: ``MOPRL_MAX_GRID_CELLS``.
MAX_GRID_CELLS = 4_000_000
_LABEL_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_PREFIX_RE = re.compile(r"[A-Za-z_][A-Za-z_]*\Z")

#: Names of the worlds that ship with moprl (files in ``moprl/world/maps``).
BUILTIN_WORLDS: tuple[str, ...] = ("four-rooms", "nine-rooms", "l-shape")


@dataclass(frozen=True)
class Symbol:
    """A declared map character.

    :param char: the character in the grid.
    :param labels: atomic propositions true on every cell with this character.
    :param door: whether the cell is a door (joins rooms; carries no room label;
        obstacles never enter it).
    :param color: optional matplotlib colour for plots.
    """

    char: str
    labels: tuple[str, ...] = ()
    door: bool = False
    color: str | None = None


@dataclass(frozen=True, eq=False)
class World:
    """A validated grid world (immutable; build it with :func:`load_world`).

    :param name: the world's name.
    :param description: one line for listings.
    :param rows: the grid, one string per row.
    :param room_prefix: prefix of the room labels.
    :param symbols: declared symbols by character.
    :param obstacle_counts: number of moving obstacles per room label.
    :param source: where the world was loaded from (for messages).
    """

    name: str
    description: str
    rows: tuple[str, ...]
    room_prefix: str
    symbols: Mapping[str, Symbol]
    obstacle_counts: Mapping[str, int]
    source: str = "<string>"
    # Derived arrays, filled by __post_init__.
    wall: NDArray[np.bool_] = field(init=False, repr=False)
    door: NDArray[np.bool_] = field(init=False, repr=False)
    labelled: NDArray[np.bool_] = field(init=False, repr=False)
    room: NDArray[np.int64] = field(init=False, repr=False)
    room_labels: tuple[str, ...] = field(init=False)
    start: Cell = field(init=False)

    def __post_init__(self) -> None:
        height, width = len(self.rows), len(self.rows[0])
        chars = np.array(self.rows).view("<U1").reshape(height, width)
        wall = chars == WALL_CHAR
        door = np.zeros((height, width), dtype=bool)
        labelled = np.zeros((height, width), dtype=bool)
        for ch, sym in self.symbols.items():
            here = chars == ch
            if sym.door:
                door |= here
            if sym.labels:
                labelled |= here
        room = _label_rooms(~wall & ~door)
        n_rooms = int(room.max()) + 1
        starts = np.argwhere(np.isin(chars, [c for c, s in self.symbols.items()
                                             if START_LABEL in s.labels]))
        for name, arr in (("wall", wall), ("door", door), ("labelled", labelled), ("room", room)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "room_labels",
                           tuple(f"{self.room_prefix}{i + 1}" for i in range(n_rooms)))
        object.__setattr__(self, "start", (int(starts[0][1]), int(starts[0][0])))

    # ------------------------------------------------------------------ shape
    @property
    def width(self) -> int:
        """Number of columns."""
        return len(self.rows[0])

    @property
    def height(self) -> int:
        """Number of rows."""
        return len(self.rows)

    @property
    def num_rooms(self) -> int:
        """Number of rooms."""
        return len(self.room_labels)

    def in_grid(self, cell: Cell) -> bool:
        """Whether ``cell`` lies inside the grid."""
        x, y = cell
        return 0 <= x < self.width and 0 <= y < self.height

    def is_wall(self, cell: Cell) -> bool:
        """Whether ``cell`` is a wall (cells outside the grid count as walls)."""
        return not self.in_grid(cell) or bool(self.wall[cell[1], cell[0]])

    def char(self, cell: Cell) -> str:
        """The map character at ``cell``."""
        return self.rows[cell[1]][cell[0]]

    # ---------------------------------------------------------------- letters
    def cell_labels(self, cell: Cell) -> tuple[str, ...]:
        """The labels of the cell's own symbol (no room label)."""
        sym = self.symbols.get(self.char(cell))
        return sym.labels if sym is not None else ()

    def room_of(self, cell: Cell) -> str | None:
        """The room label of ``cell``; ``None`` for walls and doors."""
        r = int(self.room[cell[1], cell[0]])
        return self.room_labels[r] if r >= 0 else None

    def letter(self, cell: Cell) -> Letter:
        """The letter (set of true atoms) observed when the agent stands on ``cell``."""
        if self.is_wall(cell):
            raise ValueError(f"cell {cell} is a wall and has no letter")
        room = self.room_of(cell)
        own = frozenset(self.cell_labels(cell))
        return own | {room} if room is not None else own

    @cached_property
    def letter_table(self) -> tuple[tuple[Letter, ...], NDArray[np.int64]]:
        """Distinct letters and, per cell, the index of its letter (-1 on walls)."""
        # a cell's letter depends only on its room and its character: number the
        # distinct (room, character) pairs, then the distinct letters in row-major
        # order of their first cell
        chars = np.array(self.rows).view("<U1").reshape(self.height, self.width)
        codes = chars.view(np.uint32).astype(np.int64)
        open_ = ~self.wall.ravel()
        key = ((self.room.astype(np.int64) + 1) * (int(codes.max()) + 1) + codes).ravel()
        keys, first, inverse = np.unique(key[open_], return_index=True, return_inverse=True)
        cells = np.flatnonzero(open_)
        letters: dict[Letter, int] = {}
        key_letter = np.empty(keys.size, dtype=np.int64)
        for k in np.argsort(first, kind="stable"):  # once per distinct pair
            c = int(cells[first[k]])
            key_letter[k] = letters.setdefault(self.letter((c % self.width, c // self.width)),
                                               len(letters))
        flat = np.full(self.height * self.width, -1, dtype=np.int64)
        flat[cells] = key_letter[inverse.ravel()]
        ids = flat.reshape(self.height, self.width)
        ids.setflags(write=False)
        return tuple(letters), ids

    @property
    def letters(self) -> tuple[Letter, ...]:
        """Every letter some cell of the world produces."""
        return self.letter_table[0]

    @cached_property
    def atoms(self) -> frozenset[str]:
        """Every atomic proposition the world can make true."""
        return frozenset().union(*self.letters)

    def cells_with_label(self, label: str) -> list[Cell]:
        """Cells whose letter contains ``label``, in row-major order."""
        letters, ids = self.letter_table
        wanted = np.array([label in lt for lt in letters] + [False], dtype=bool)
        ys, xs = np.nonzero(wanted[ids])  # row-major; walls (-1) pick the final False
        return [(int(x), int(y)) for y, x in zip(ys, xs, strict=True)]

    @cached_property
    def labelled_cells(self) -> dict[Cell, tuple[str, ...]]:
        """Every cell with its own labels (start, goals, doors), row-major."""
        out: dict[Cell, tuple[str, ...]] = {}
        for y in range(self.height):
            for x in range(self.width):
                labels = self.cell_labels((x, y))
                if labels:
                    out[(x, y)] = labels
        return out

    @cached_property
    def doors(self) -> tuple[Cell, ...]:
        """Door cells, row-major."""
        ys, xs = np.nonzero(self.door)
        return tuple((int(x), int(y)) for y, x in zip(ys, xs, strict=True))

    def cell_name(self, cell: Cell) -> str:
        """A short human name for a cell: its own labels, else its coordinates."""
        labels = self.cell_labels(cell)
        return "+".join(labels) if labels else f"({cell[0]},{cell[1]})"

    def label_color(self, label: str) -> str | None:
        """The plot colour declared for a label, if any."""
        for sym in self.symbols.values():
            if label in sym.labels and sym.color:
                return sym.color
        return None

    # -------------------------------------------------------------- obstacles
    @cached_property
    def free_cells(self) -> NDArray[np.bool_]:
        """Cells an obstacle may occupy: room cells without labels."""
        free = (self.room >= 0) & ~self.labelled
        free.setflags(write=False)
        return free

    @cached_property
    def obstacle_rooms(self) -> NDArray[np.int64]:
        """Room index of every obstacle, grouped by room in room order."""
        per_room = [self.obstacle_counts.get(lab, 0) for lab in self.room_labels]
        out = np.repeat(np.arange(self.num_rooms), per_room).astype(np.int64)
        out.setflags(write=False)
        return out

    @property
    def num_obstacles(self) -> int:
        """Total number of moving obstacles."""
        return int(self.obstacle_rooms.size)

    def room_cells(self, label: str) -> list[Cell]:
        """The cells of room ``label``, row-major."""
        idx = self.room_labels.index(label)
        ys, xs = np.nonzero(self.room == idx)
        return [(int(x), int(y)) for y, x in zip(ys, xs, strict=True)]

    def room_bbox(self, label: str) -> tuple[int, int, int, int]:
        """Bounding box ``(x, y, w, h)`` of a room including its surrounding walls."""
        cells = self.room_cells(label)
        xs = [c[0] for c in cells]
        ys = [c[1] for c in cells]
        x0, y0 = max(min(xs) - 1, 0), max(min(ys) - 1, 0)
        x1, y1 = min(max(xs) + 1, self.width - 1), min(max(ys) + 1, self.height - 1)
        return (x0, y0, x1 - x0 + 1, y1 - y0 + 1)

    def to_toml(self) -> str:
        """The world as a TOML document that :func:`loads_world` reads back."""
        lines = [f"name = {toml_string(self.name)}"]
        if self.description:
            lines.append(f"description = {toml_string(self.description)}")
        lines.append(f"room_prefix = {toml_string(self.room_prefix)}")
        lines.append('grid = """')
        lines.extend(self.rows)
        lines.append('"""')
        lines.append("")
        lines.append("[symbols]")
        for ch, sym in self.symbols.items():
            parts = [f"labels = [{', '.join(toml_string(lab) for lab in sym.labels)}]"]
            if sym.door:
                parts.append("door = true")
            if sym.color:
                parts.append(f"color = {toml_string(sym.color)}")
            lines.append(f"{toml_string(ch)} = {{ {', '.join(parts)} }}")
        lines.append("")
        lines.append("[obstacles]")
        for lab, n in self.obstacle_counts.items():
            lines.append(f"{lab} = {n}")
        return "\n".join(lines) + "\n"


def _offsets(row: str, ch: str) -> list[int]:
    """Every index of ``ch`` in ``row`` (str.find, no loop over the other cells)."""
    out, i = [], row.find(ch)
    while i >= 0:
        out.append(i)
        i = row.find(ch, i + 1)
    return out


#: Colour names the loader accepts without asking matplotlib (whose import costs a
#: quarter of a second): hex codes and these common names, all matplotlib colours.
_HEX_COLOR = re.compile(r"#(?:[0-9a-fA-F]{3,4}|[0-9a-fA-F]{6}|[0-9a-fA-F]{8})\Z")
_COMMON_COLORS = frozenset((
    "red", "green", "blue", "purple", "orange", "yellow", "gold", "cyan", "magenta", "black",
    "white", "gray", "grey", "brown", "pink", "olive", "navy", "teal", "lime", "maroon",
    "silver", "violet", "indigo", "tab:blue", "tab:orange", "tab:green", "tab:red",
    "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan"))


def is_color(text: str) -> bool:
    """Whether matplotlib can draw with colour ``text`` (asked only for names outside
    the common ones)."""
    if _HEX_COLOR.match(text) or text.lower() in _COMMON_COLORS:
        return True
    if control_character(text) is not None or len(text) > 64:
        return False
    from matplotlib.colors import is_color_like

    return bool(is_color_like(text))


#: TOML's short escapes of a basic string.
_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
                 "\f": "\\f", "\r": "\\r"}


def toml_string(s: str) -> str:
    """``s`` as a TOML basic string: backslash, quote and every control character
    escaped (``\\n``, ``\\u001b``, ...), so any name reads back as it was."""
    out = []
    for ch in s:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _label_rooms(open_cells: NDArray[np.bool_]) -> NDArray[np.int64]:
    """4-connected components of ``open_cells``, numbered row-major from 0; -1 elsewhere."""
    from scipy import ndimage

    labels, n = ndimage.label(open_cells)
    if n == 0:
        return np.full(open_cells.shape, -1, dtype=np.int64)
    flat = labels.ravel()
    comp_ids, first = np.unique(flat, return_index=True)
    keep = comp_ids > 0
    order = np.argsort(first[keep], kind="stable")
    remap = np.full(n + 1, -1, dtype=np.int64)
    remap[comp_ids[keep][order]] = np.arange(order.size)
    room: NDArray[np.int64] = remap[labels]
    return room


# ---------------------------------------------------------------------- loading
class _Locator:
    """Maps grid rows and table keys to line/column positions in the source text."""

    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.source = source
        self.grid_line: int | None = None  # 1-based file line of grid row 0
        self.grid_col = 0  # 0-based column offset of grid column 0
        for i, line in enumerate(self.lines):
            m = re.match(r'\s*grid\s*=\s*("""|\'\'\')(.*)$', line)
            if m:
                rest = m.group(2)
                if rest.strip() == "":
                    self.grid_line = i + 2
                else:
                    self.grid_line = i + 1
                    self.grid_col = m.start(2)
                break

    def grid(self, message: str, row: int, col: int, indent: int = 0) -> WorldError:
        if self.grid_line is None:
            return WorldError(f"{message} (grid row {row}, column {col})", self.source)
        extra = self.grid_col if row == 0 else 0
        return WorldError(f"{message} (grid x={col}, y={row})", self.source,
                          self.grid_line + row, extra + indent + col + 1)

    def key(self, message: str, table: str | None, key: str) -> WorldError:
        in_table = table is None
        for i, line in enumerate(self.lines):
            stripped = line.strip()
            if stripped.startswith("["):
                in_table = table is not None and stripped.strip("[] ") == table
                continue
            m = re.match(r'(\s*)["\']?' + re.escape(key) + r'["\']?\s*=', line)
            if in_table and m:
                return WorldError(message, self.source, i + 1, len(m.group(1)) + 1)
        return WorldError(message, self.source)


def _as_str(value: Any, what: str, loc: _Locator, table: str | None, key: str,
            printable: bool = True) -> str:
    """``value`` as a string (a name: with no control characters unless not
    ``printable``)."""
    if not isinstance(value, str):
        raise loc.key(f"{what} must be a string, got {type(value).__name__}", table, key)
    bad = control_character(value) if printable else None
    if bad is not None:  # printed back by every command: no terminal control codes
        raise loc.key(f"{what} may not hold control characters (U+{ord(value[bad]):04X} at "
                      f"character {bad + 1}: {shown(value)!r})", table, key)
    return value


def _check_label(label: Any, loc: _Locator, table: str | None, key: str) -> str:
    if not isinstance(label, str) or not _LABEL_RE.match(label):
        raise loc.key(f"label {label!r} of symbol {key!r} is not a valid atom name "
                      "(letters, digits, '_', not starting with a digit)", table, key)
    if label in RESERVED_WORDS:
        raise loc.key(f"label {label!r} of symbol {key!r} is a reserved word of the task "
                      "language", table, key)
    return label


def loads_world(text: str, source: str = "<string>") -> World:
    """Parse and validate a world from TOML text.

    :param text: the TOML document.
    :param source: a name for messages (usually the file path).
    :raises WorldError: with the line and column of the first problem.
    """
    text = text.removeprefix("\ufeff")  # a byte-order mark (some editors write one)
    loc = _Locator(text, source)
    try:
        doc = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # e.g. an integer of 5,000 digits
        if not isinstance(exc, tomllib.TOMLDecodeError):
            raise WorldError(f"invalid TOML: {exc or 'nested too deeply'}", source) from None
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(exc))
        if m:
            raise WorldError(f"invalid TOML: {msg}", source, int(m.group(1)),
                             int(m.group(2))) from None
        raise WorldError(f"invalid TOML: {msg}", source) from None

    known = {"name", "description", "room_prefix", "grid", "symbols", "obstacles"}
    for key in doc:
        if key not in known:
            raise loc.key(f"unknown key {key!r} (expected one of {', '.join(sorted(known))})",
                          None, key)
    if "grid" not in doc:
        raise WorldError("missing 'grid' (the map as a multi-line string)", source)
    name = _as_str(doc.get("name", Path(source).stem), "name", loc, None, "name")
    description = _as_str(doc.get("description", ""), "description", loc, None, "description")
    prefix = _as_str(doc.get("room_prefix", "r"), "room_prefix", loc, None, "room_prefix")
    if not _PREFIX_RE.match(prefix):
        raise loc.key(f"room_prefix {prefix!r} must be letters or '_' only", None, "room_prefix")
    grid = _as_str(doc["grid"], "grid", loc, None, "grid", printable=False)

    # ---- symbols
    raw_symbols = doc.get("symbols", {})
    if not isinstance(raw_symbols, dict):
        raise loc.key("[symbols] must be a table", None, "symbols")
    symbols: dict[str, Symbol] = {}
    for ch, spec in raw_symbols.items():
        if len(ch) != 1 or ch in (WALL_CHAR, FLOOR_CHAR) or ch.isspace():
            raise loc.key(f"symbol {ch!r} must be one character other than '#', '.' and "
                          "white space", "symbols", ch)
        if not isinstance(spec, dict):
            raise loc.key(f"symbol {ch!r} must be a table like {{ labels = [\"a\"] }}",
                          "symbols", ch)
        unknown = set(spec) - {"labels", "door", "color"}
        if unknown:
            raise loc.key(f"symbol {ch!r}: unknown key(s) {', '.join(sorted(unknown))} "
                          "(expected labels, door, color)", "symbols", ch)
        labels = spec.get("labels", [])
        if not isinstance(labels, list):
            raise loc.key(f"symbol {ch!r}: labels must be a list of strings", "symbols", ch)
        door = spec.get("door", False)
        if not isinstance(door, bool):
            raise loc.key(f"symbol {ch!r}: door must be true or false", "symbols", ch)
        color = spec.get("color")
        if color is not None and not isinstance(color, str):
            raise loc.key(f"symbol {ch!r}: color must be a string", "symbols", ch)
        if color is not None and not is_color(color):
            raise loc.key(f"symbol {ch!r}: color {shown(color)!r} is not a colour "
                          "(a name such as 'green' or 'tab:blue', or '#rrggbb')", "symbols", ch)
        checked = tuple(_check_label(lab, loc, "symbols", ch) for lab in labels)
        if len(set(checked)) != len(checked):
            raise loc.key(f"symbol {ch!r}: duplicate label", "symbols", ch)
        if door and START_LABEL in checked:
            raise loc.key("the start cell cannot be a door", "symbols", ch)
        symbols[ch] = Symbol(ch, checked, door, color)

    # ---- grid
    raw_rows = [r.rstrip() for r in grid.split("\n")]
    first_line_offset = 0
    while raw_rows and raw_rows[0] == "":
        raw_rows.pop(0)
        first_line_offset += 1
    while raw_rows and raw_rows[-1] == "":
        raw_rows.pop()
    if loc.grid_line is not None:
        if first_line_offset:
            loc.grid_col = 0
        loc.grid_line += first_line_offset
    if not raw_rows:
        raise loc.key("the grid is empty", None, "grid")
    indent = min(len(r) - len(r.lstrip()) for r in raw_rows if r)
    rows = [r[indent:] for r in raw_rows]
    width = len(rows[0])
    known = {WALL_CHAR, FLOOR_CHAR, *symbols}
    max_cells = env_limit("MOPRL_MAX_GRID_CELLS", MAX_GRID_CELLS)
    if len(rows) * width > max_cells:
        raise loc.key(f"the grid has {len(rows):,} x {width:,} = {len(rows) * width:,} cells; "
                      f"the limit is {max_cells:,} (raise it with the environment variable "
                      "MOPRL_MAX_GRID_CELLS)", None, "grid")
    for y, row in enumerate(rows):
        if row == "":
            raise loc.grid("empty grid row", y, 0, indent)
        if len(row) != width:
            raise loc.grid(f"the grid is not rectangular: row {y} has {len(row)} cells, "
                           f"row 0 has {width}", y, min(len(row), width), indent)
        if not set(row) <= known:  # per row, not per cell, until a row has a stranger
            x, ch = next((x, ch) for x, ch in enumerate(row) if ch not in known)
            raise loc.grid(f"unknown symbol {ch!r}: declare it in [symbols] "
                           f"(e.g. {ch} = {{ labels = [\"...\"] }})", y, x, indent)

    # ---- start
    start_chars = {c for c, s in symbols.items() if START_LABEL in s.labels}
    starts = [(x, y) for y, row in enumerate(rows) for ch in start_chars if ch in row
              for x in _offsets(row, ch)]
    starts.sort(key=lambda c: (c[1], c[0]))
    if not starts:
        raise loc.key("no start cell: give one symbol the label \"start\" and put it once "
                      "in the grid", None, "grid")
    if len(starts) > 1:
        x, y = starts[1]
        raise loc.grid(f"duplicate start cell (the first is at x={starts[0][0]}, "
                       f"y={starts[0][1]})", y, x, indent)

    # ---- obstacles (validated against the rooms of a provisional world)
    raw_obstacles = doc.get("obstacles", {})
    if not isinstance(raw_obstacles, dict):
        raise loc.key("[obstacles] must be a table of room label = count", None, "obstacles")
    for key, val in raw_obstacles.items():
        if not isinstance(val, int) or isinstance(val, bool) or val < 0:
            raise loc.key(f"obstacle count for {key!r} must be a non-negative integer",
                          "obstacles", key)
    world = World(name, description, tuple(rows), prefix, MappingProxyType(symbols),
                  MappingProxyType({k: int(v) for k, v in raw_obstacles.items()}), source)

    room_set = set(world.room_labels)
    clash = room_set & {lab for s in symbols.values() for lab in s.labels}
    if clash:
        lab = sorted(clash)[0]
        ch = next(c for c, s in symbols.items() if lab in s.labels)
        raise loc.key(f"label {lab!r} clashes with a room name (rooms are "
                      f"{prefix}1..{prefix}{world.num_rooms})", "symbols", ch)
    for key, val in raw_obstacles.items():
        if key not in room_set:
            raise loc.key(f"no room {key!r}: this world has rooms "
                          f"{', '.join(world.room_labels)}", "obstacles", key)
        free = int(np.count_nonzero(world.free_cells[world.room == world.room_labels.index(key)]))
        if val > free:
            raise loc.key(f"room {key} has {free} free cell(s) (room cells without labels) "
                          f"but {val} obstacles", "obstacles", key)

    # ---- reachability

    dist = distances_from(world, world.start)
    unreachable = np.argwhere((dist < 0) & ~world.wall)
    if unreachable.size:
        y, x = (int(v) for v in unreachable[0])
        room = world.room_of((x, y))
        what = f"room {room}" if room else "this door"
        raise loc.grid(f"{what} is not reachable from the start cell", y, x, indent)
    return world


def load_world(world: str | Path) -> World:
    """Load a built-in world by name (``four-rooms``) or a TOML file by path.

    :param world: a name from :data:`BUILTIN_WORLDS` or a path to a ``.toml`` file.
    :raises WorldError: if the file is missing or invalid.
    """
    name = str(world)
    if name in BUILTIN_WORLDS:
        text = resources.files("moprl.world").joinpath("maps", f"{name}.toml").read_text(
            encoding="utf-8")
        return loads_world(text, f"<built-in {name}>")
    path = Path(name)
    if not path.is_file():
        raise WorldError(f"no such world: {name!r} (built-in worlds: "
                         f"{', '.join(BUILTIN_WORLDS)}; or give a path to a .toml file)", name)
    try:
        text = read_input_text(path, "world file")
    except OSError as exc:
        raise WorldError(f"cannot read: {exc.strerror or exc}", name) from None
    except MoprlError as exc:
        raise WorldError(str(exc).removeprefix(f"{name}: "), name) from None
    return loads_world(text, name)
