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

# docs/thesis.md: (start, goal, area top-left), every area 8 x 8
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
    # the thesis's declared rooms are enforced: start->p may not enter r3 or r4,
    # p->g not r1 or r3, start->g anything
    rooms = {s.name: {a for lt in s.letters_before(world) or () for a in lt
                      if a.startswith("r")} for s in big}
    assert rooms["start->p"] == rooms["p->start"] == {"r1", "r2"}
    assert rooms["p->g"] == rooms["g->p"] == {"r2", "r4"}
    assert rooms["start->g"] == {"r1", "r2", "r3", "r4"}
    by = {s.name: s for s in big}
    assert (1, 13) in by["start->p"].exclude and not by["start->g"].exclude
    assert not by["start->p"].in_area((13, 13)) and by["start->p"].in_area((3, 7))


def test_letters_before_and_completion() -> None:
    world = load_world("four-rooms")
    s = next(x for x in generate(world) if x.name == "d1->p")
    assert s.completion_letter(world) == {"p", "r2"}
    before = set(s.letters_before(world) or ())
    assert before == {frozenset({"r2"}), frozenset({"d1"})}  # d3 is excluded


#: the letters before completion of every four-room small subtask: the room's
#: letter and the start's own letter, never another waypoint's
FOUR_ROOMS_BEFORE = {
    "start->d1": ["r1", "r1 start"], "start->d2": ["r1", "r1 start"],
    "d1->start": ["d1", "r1"], "d1->d2": ["d1", "r1"], "d2->start": ["d2", "r1"],
    "d2->d1": ["d2", "r1"], "p->d1": ["p r2", "r2"], "p->d3": ["p r2", "r2"],
    "d1->p": ["d1", "r2"], "d1->d3": ["d1", "r2"], "d3->p": ["d3", "r2"],
    "d3->d1": ["d3", "r2"], "d2->d4": ["d2", "r3"], "d4->d2": ["d4", "r3"],
    "d3->d4": ["d3", "r4"], "d3->g": ["d3", "r4"], "d4->d3": ["d4", "r4"],
    "d4->g": ["d4", "r4"], "g->d3": ["g r4", "r4"], "g->d4": ["g r4", "r4"],
}


def test_letters_before_of_every_four_room_subtask() -> None:
    world = load_world("four-rooms")
    subs = generate(world)
    got = {s.name: sorted(" ".join(sorted(lt)) for lt in s.letters_before(world) or ())
           for s in subs}
    assert got == FOUR_ROOMS_BEFORE
    doors = {(7, 3), (3, 7), (10, 7), (7, 10)}
    for s in subs:  # every other waypoint of the room is excluded, nothing else
        waypoints = {c for c in doors | {(1, 1), (13, 1), (13, 13)} if s.in_box(c)}
        assert s.exclude == waypoints - {s.start, s.goal}


def test_exclude_round_trip_and_validation() -> None:
    world = load_world("four-rooms")
    text = ("[[subtask]]\nstart = [1, 1]\ngoal = [7, 3]\narea = [0, 0, 8, 8]\n"
            "exclude = [[3, 7], [2, 2]]\n")
    (s,) = loads_subtasks(text, world)
    assert s.exclude == {(3, 7), (2, 2)} and not s.in_area((2, 2)) and s.in_box((2, 2))
    assert frozenset({"r1"}) in (s.letters_before(world) or ())
    assert loads_subtasks(dumps_subtasks([s], world), world) == [s]
    for bad, needle in (("[[1, 1]]", "also an excluded cell"), ("[[9, 9]]", "outside its area"),
                        ("[[1]]", "[x, y]"), ("3", "list of [x, y]")):
        with pytest.raises(SubtaskError, match=needle.replace("[", r"\[")):
            loads_subtasks(text.replace("[[3, 7], [2, 2]]", bad), world, "s.toml")


def test_generated_names_unique_with_shared_labels() -> None:
    """Three cells labelled g in one room and a door label used twice: every
    generated name is unique and the written file loads back."""
    from moprl.world import loads_world

    toml = (
        'name = "dup"\nroom_prefix = "r"\ngrid = """\n'
        "#########\n#S.g.#..#\n#.g..1..#\n#..g.#..#\n###1###.#\n#.......#\n#########\n"
        '"""\n[symbols]\nS = { labels = ["start"] }\ng = { labels = ["g"] }\n'
        '1 = { labels = ["d"], door = true }\n'
    )
    world = loads_world(toml)
    subs = generate(world)
    names = [s.name for s in subs]
    assert len(names) == len(set(names))
    gg = {s.name for s in subs if world.cell_labels(s.start) == world.cell_labels(s.goal)
          == ("g",)}
    assert gg == {"g->g", "g(3,1)->g(3,3)", "g(2,2)->g(3,1)", "g(2,2)->g(3,3)",
                  "g(3,3)->g(3,1)", "g(3,3)->g(2,2)"}  # 3 x 2 ordered pairs: coordinates
    # the same pair of doors through the second room: qualified with that room
    assert {s.name: s.area for s in subs if s.start == (5, 2) and s.goal == (3, 4)} == {
        "d->d": world.room_bbox("r1"), "d->d@r2": world.room_bbox("r2")}
    assert loads_subtasks(dumps_subtasks(subs, world), world) == subs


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
