"""World format: the built-in maps and validation of bad maps."""

from __future__ import annotations

import pytest

from moprl.errors import WorldError
from moprl.world import load_world, loads_world

FOUR_DOORS = {"d1": (7, 3), "d2": (3, 7), "d3": (10, 7), "d4": (7, 10)}
NINE_DOORS = {"d1": (7, 3), "d2": (14, 3), "d3": (3, 7), "d4": (10, 7), "d5": (17, 7),
              "d6": (7, 10), "d7": (14, 10), "d8": (3, 14), "d9": (10, 14), "d10": (17, 14),
              "d11": (7, 17), "d12": (14, 17)}


def test_four_rooms_layout() -> None:
    w = load_world("four-rooms")
    assert (w.width, w.height) == (15, 15)
    assert w.start == (1, 1)
    assert w.room_labels == ("r1", "r2", "r3", "r4")
    for label, cell in FOUR_DOORS.items():
        assert w.cells_with_label(label) == [cell]
        assert w.letter(cell) == frozenset({label})
        assert w.door[cell[1], cell[0]]
    assert w.letter((1, 1)) == {"start", "r1"}
    assert w.letter((13, 1)) == {"p", "r2"}
    assert w.letter((13, 13)) == {"g", "r4"}
    assert w.letter((1, 8)) == {"r3"}
    assert w.room_of((3, 3)) == "r1" and w.room_of((10, 3)) == "r2"
    assert w.room_of((3, 10)) == "r3" and w.room_of((10, 10)) == "r4"
    assert dict(w.obstacle_counts) == {"r1": 1, "r2": 2, "r3": 1, "r4": 1}
    assert w.num_obstacles == 5
    assert w.doors == tuple(sorted(FOUR_DOORS.values(), key=lambda c: (c[1], c[0])))
    assert w.room_bbox("r1") == (0, 0, 8, 8)
    assert w.room_bbox("r4") == (7, 7, 8, 8)
    assert w.atoms == {"start", "p", "g", "d1", "d2", "d3", "d4", "r1", "r2", "r3", "r4"}


def test_nine_rooms_layout() -> None:
    w = load_world("nine-rooms")
    assert (w.width, w.height) == (22, 22)
    assert w.start == (1, 1)
    assert w.room_labels == tuple(f"R{i}" for i in range(1, 10))
    for label, cell in NINE_DOORS.items():
        assert w.cells_with_label(label) == [cell], label
        assert w.room_of(cell) is None
    goals = {"g": ((20, 20), "R9"), "p": ((1, 20), "R7"), "y": ((20, 6), "R3"),
             "c": ((10, 10), "R5")}
    for label, (cell, room) in goals.items():
        assert w.cells_with_label(label) == [cell]
        assert w.letter(cell) == {label, room}
    assert w.room_of((1, 1)) == "R1"
    expected = {"R1": 1, "R2": 2, "R3": 0, "R4": 1, "R5": 1, "R6": 1, "R7": 0, "R8": 2,
                "R9": 1}
    assert {r: w.obstacle_counts.get(r, 0) for r in w.room_labels} == expected
    assert w.num_obstacles == 9
    for i, lab in enumerate(w.room_labels):  # 3 x 3 rooms, row-major, 8 x 8 boxes
        assert w.room_bbox(lab) == (7 * (i % 3), 7 * (i // 3), 8, 8)


def test_own_world_is_general() -> None:
    w = load_world("l-shape")
    assert w.num_rooms == 3
    assert w.room_of(w.cells_with_label("key")[0]) == "r2"
    assert w.room_of(w.cells_with_label("home")[0]) == "r3"
    assert w.to_toml() and loads_world(w.to_toml()).rows == w.rows


def test_round_trip_toml() -> None:
    w = load_world("nine-rooms")
    again = loads_world(w.to_toml())
    assert again.rows == w.rows and again.room_labels == w.room_labels
    assert dict(again.obstacle_counts) == dict(w.obstacle_counts)
    assert again.letters == w.letters


GOOD = '''name = "t"
grid = """
#####
#S.a#
#####
"""
[symbols]
S = { labels = ["start"] }
a = { labels = ["a"] }
[obstacles]
r1 = 1
'''


def test_minimal_world() -> None:
    w = loads_world(GOOD)
    assert w.room_labels == ("r1",) and w.letter((3, 1)) == {"a", "r1"}


@pytest.mark.parametrize(("text", "line", "column", "needle"), [
    (GOOD.replace("#S.a#", "#S.Z#"), 4, 4, "unknown symbol 'Z'"),
    (GOOD.replace("#S.a#", "#..a#"), None, None, "no start cell"),
    (GOOD.replace("#S.a#", "#SSa#"), 4, 3, "duplicate start"),
    (GOOD.replace("r1 = 1", "r1 = 2"), 11, 1, "free cell"),
    (GOOD.replace("r1 = 1", "r7 = 1"), 11, 1, "no room 'r7'"),
    (GOOD.replace("#S.a#\n#####", "#S.a#\n####"), 5, 5, "not rectangular"),
    (GOOD.replace("#S.a#\n#####", "#S.a#\n##.##\n#.###\n#####"), 6, 2, "not reachable"),
    (GOOD.replace('["a"]', '["F"]'), 9, 1, "reserved word"),
    (GOOD.replace('["a"]', '["r1"]'), 9, 1, "clashes with a room"),
    (GOOD.replace("r1 = 1", "r1 = -1"), 11, 1, "non-negative"),
    (GOOD.replace('name = "t"', 'name = "t"\ncolour = 3'), 2, 1, "unknown key"),
    (GOOD.replace('grid = """', 'grid = """'[:-1]), None, None, "invalid TOML"),
])
def test_bad_maps(text: str, line: int | None, column: int | None, needle: str) -> None:
    with pytest.raises(WorldError) as info:
        loads_world(text, "bad.toml")
    err = info.value
    assert needle in str(err)
    if line is not None:
        assert (err.line, err.column) == (line, column), str(err)
        assert str(err).startswith(f"bad.toml:{line}:{column}:")


def test_missing_file() -> None:
    with pytest.raises(WorldError, match="no such world"):
        load_world("/nonexistent/world.toml")


@pytest.mark.parametrize("name", ["four-rooms", "nine-rooms", "l-shape", "generated"])
def test_letter_table_equals_the_per_cell_letters(name: str) -> None:
    """The vectorised letter table: every cell's letter as World.letter says, the
    letters numbered in row-major order of their first cell, and cells_with_label
    the row-major list of cells whose letter holds the label."""
    from moprl.world.generate import rooms_grid

    w = rooms_grid(5, 4) if name == "generated" else load_world(name)
    letters, ids = w.letter_table
    order: dict[frozenset[str], int] = {}
    for y in range(w.height):
        for x in range(w.width):
            if w.wall[y, x]:
                assert ids[y, x] == -1
                continue
            lt = w.letter((x, y))
            assert letters[ids[y, x]] == lt
            order.setdefault(lt, len(order))
    assert list(order) == list(letters)
    for label in sorted(w.atoms):
        assert w.cells_with_label(label) == [
            (x, y) for y in range(w.height) for x in range(w.width)
            if not w.wall[y, x] and label in w.letter((x, y))]


@pytest.mark.parametrize("name", ['two"\\lines', "x\" # hi", "tab and 'quote'", "ünï ☃"])
def test_any_printable_name_is_written_as_valid_toml(name: str) -> None:
    """A world's TOML (a run keeps it) reads back with the same name and description,
    whatever quotes, backslashes or comment signs they hold."""
    w = loads_world(GOOD.replace('name = "t"', "name = 'x'"))
    from dataclasses import replace

    odd = replace(w, name=name, description=name + " described")
    again = loads_world(odd.to_toml())
    assert (again.name, again.description) == (name, name + " described")


@pytest.mark.parametrize("bad", ["two\\nlines", "evil\\u001b]0;X\\u0007\\u001b[2J", "del\\u007f",
                                 "c1\\u009b2J"])
def test_names_with_control_characters_are_refused(bad: str) -> None:
    """A name with a newline once broke its run directory for good (its TOML could
    not be written back); one with terminal escapes set the terminal's title and
    cleared the screen when shown."""
    for key in ("name", "description"):
        text = GOOD.replace('name = "t"', f'name = "t"\n{key} = "{bad}"' if key != "name"
                            else f'name = "{bad}"')
        with pytest.raises(WorldError, match=f"{key} may not hold control characters"):
            loads_world(text)


@pytest.mark.parametrize("color", ["notacolor", "#12345", "gren", "tab:nope"])
def test_an_invalid_colour_is_refused_where_it_is_written(color: str, tmp_path) -> None:
    """An invalid colour once loaded and crashed every picture (matplotlib's
    ValueError, exit 1); now the loader names the symbol and the line (exit 2)."""
    from moprl.cli import main

    text = GOOD.replace('a = { labels = ["a"] }', f'a = {{ labels = ["a"], color = "{color}" }}')
    with pytest.raises(WorldError, match=r"<string>:\d+:\d+: symbol 'a': color .* is not a "
                                         "colour"):
        loads_world(text)
    path = tmp_path / "w.toml"
    path.write_text(text)
    assert main(["show", str(path), "--out", str(tmp_path / "m.png")]) == 2
    assert not (tmp_path / "m.png").exists()


@pytest.mark.parametrize("color", ["green", "#a0b0c0", "tab:blue", "C3", "xkcd:sky blue",
                                   "0.5", "Purple"])
def test_valid_colours_load(color: str) -> None:
    text = GOOD.replace('a = { labels = ["a"] }', f'a = {{ labels = ["a"], color = "{color}" }}')
    assert loads_world(text).label_color("a") == color
