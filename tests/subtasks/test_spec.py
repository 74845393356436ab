"""Subtask specs: generation reproduces the thesis's sets; files and validation."""

from __future__ import annotations

import pytest

from moprl.planning.thesis import FOUR_ROOMS_SMALL
from moprl.subtasks import (
    SubtaskError,
    builtin_set,
    dumps_subtasks,
    generate,
    load_subtasks,
    loads_subtasks,
)
from moprl.world import load_world

# THESIS_FACTS.md: (start, goal, area top-left), every area 8 x 8
THESIS_SMALL_AREAS = {
    ((1, 1), (7, 3)): (0, 0), ((7, 3), (1, 1)): (0, 0), ((1, 1), (3, 7)): (0, 0),
    ((3, 7), (1, 1)): (0, 0), ((3, 7), (7, 3)): (0, 0), ((7, 3), (3, 7)): (0, 0),
    ((7, 3), (10, 7)): (7, 0), ((10, 7), (7, 3)): (7, 0), ((7, 3), (13, 1)): (7, 0),
    ((13, 1), (7, 3)): (7, 0), ((10, 7), (13, 1)): (7, 0), ((13, 1), (10, 7)): (7, 0),
    ((3, 7), (7, 10)): (0, 7), ((7, 10), (3, 7)): (0, 7), ((7, 10), (13, 13)): (7, 7),
    ((13, 13), (7, 10)): (7, 7), ((10, 7), (13, 13)): (7, 7), ((13, 13), (10, 7)): (7, 7),
    ((10, 7), (7, 10)): (7, 7), ((7, 10), (10, 7)): (7, 7),
}


def test_generated_four_rooms_equals_thesis_small() -> None:
    world = load_world("four-rooms")
    subs = generate(world)
    got = {(s.start, s.goal): s.area for s in subs}
    assert len(subs) == 20
    assert got == {k: (*v, 8, 8) for k, v in THESIS_SMALL_AREAS.items()}
    # and the thesis's completion labels L_c are the goal cells' own labels
    lc = {(a, b): set(labels) for a, b, labels, _ in FOUR_ROOMS_SMALL}
    for s in subs:
        assert set(world.cell_labels(s.goal)) == lc[(s.start, s.goal)]
    assert builtin_set("four-rooms/small", world) == subs


def test_generated_nine_rooms_68() -> None:
    world = load_world("nine-rooms")
    subs = generate(world)
    assert len(subs) == 68
    pairs = [(s.start, s.goal) for s in subs]
    assert len(set(pairs)) == 68
    assert ((10, 7), (7, 3)) in pairs  # missing from the thesis's list
    assert pairs.count(((7, 3), (3, 7))) == 1  # duplicated in the thesis's list
    per_room = {}
    for s in subs:
        per_room[s.area] = per_room.get(s.area, 0) + 1
    assert sorted(per_room.values()) == [6] * 8 + [20]  # R5 has five waypoints
    assert all(a[2:] == (8, 8) for a in per_room)


def test_big_set() -> None:
    world = load_world("four-rooms")
    big = builtin_set("four-rooms/big", world)
    assert len(big) == 6 and all(s.area == (0, 0, 15, 15) for s in big)
    assert {(s.start, s.goal) for s in big} >= {((1, 1), (13, 1)), ((13, 13), (13, 1))}


def test_letters_before_and_completion() -> None:
    world = load_world("four-rooms")
    s = next(x for x in generate(world) if x.name == "d1->p")
    assert s.completion_letter(world) == {"p", "r2"}
    before = set(s.letters_before(world) or ())
    assert frozenset({"r2"}) in before and frozenset({"d1"}) in before
    assert frozenset({"d3"}) in before and frozenset({"p", "r2"}) not in before


def test_toml_round_trip(tmp_path: object) -> None:
    world = load_world("l-shape")
    subs = generate(world)
    again = loads_subtasks(dumps_subtasks(subs, world), world)
    assert again == subs


@pytest.mark.parametrize(("record", "needle"), [
    ("start = [1, 1]\ngoal = [7, 3]\narea = [0, 0, 8, 8]\nname = \"a\"\n"
     "[[subtask]]\nstart = [1, 1]\ngoal = [3, 7]\narea = [0, 0, 8, 8]\nname = \"a\"",
     "duplicate name"),
    ("start = [0, 0]\ngoal = [7, 3]\narea = [0, 0, 8, 8]", "is a wall"),
    ("start = [1, 1]\ngoal = [13, 1]\narea = [0, 0, 8, 8]", "outside its area"),
    ("start = [1, 1]\ngoal = [7, 3]\narea = [10, 10, 8, 8]", "not inside"),
    ("start = [1, 1]\ngoal = [99, 3]\narea = [0, 0, 8, 8]", "outside the grid"),
    ("start = [1, 1]\ngoal = [1, 1]\narea = [0, 0, 8, 8]", "same cell"),
    ("start = [1]\ngoal = [7, 3]\narea = [0, 0, 8, 8]", "[x, y]"),
    ("start = [1, 1]\ngoal = [7, 3]", "missing 'area'"),
    ("start = [1, 1]\ngoal = [7, 3]\narea = [0, 0, 8, 8]\ncolour = 1", "unknown key"),
    ("start = [1, 1]\ngoal = [7, 3]\narea = [0, 0, 8, 8]\n[[subtask]]\nstart = [1, 1]\n"
     "goal = [7, 3]\narea = [0, 0, 8, 8]\nname = \"b\"", "duplicate of subtask"),
])
def test_validation(record: str, needle: str) -> None:
    world = load_world("four-rooms")
    with pytest.raises(SubtaskError) as info:
        loads_subtasks("[[subtask]]\n" + record + "\n", world, "s.toml")
    assert needle in str(info.value)


def test_load_by_name_and_file(tmp_path: object) -> None:
    import pathlib

    world = load_world("four-rooms")
    assert len(load_subtasks("small", world)) == 20
    assert len(load_subtasks("big", world)) == 6
    path = pathlib.Path(str(tmp_path)) / "s.toml"
    path.write_text(dumps_subtasks(generate(world)[:3], world))
    assert len(load_subtasks(str(path), world)) == 3
    with pytest.raises(SubtaskError, match="no such subtask set"):
        load_subtasks("nope", world)
    with pytest.raises(SubtaskError, match="belongs to world"):
        load_subtasks("nine-rooms/all", world)
