"""Generated worlds (``moprl worlds generate``): shape, determinism, reachability,
goals and obstacles, the file round trip and the command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.cli import main
from moprl.subtasks import generate
from moprl.world import load_world
from moprl.world.generate import GOALS, generated_world
from moprl.world.paths import distances_from


@settings(max_examples=25, deadline=None)
@given(rows=st.integers(1, 6), cols=st.integers(1, 6), w=st.integers(3, 7),
       h=st.integers(3, 7), obstacles=st.integers(0, 2), seed=st.integers(0, 2**32))
def test_shape_goals_obstacles_and_reachability(rows: int, cols: int, w: int, h: int,
                                                obstacles: int, seed: int) -> None:
    goals = min(4, rows * cols - 1)
    world = generated_world(rows, cols, (w, h), obstacles=obstacles, goals=goals, seed=seed)
    assert (world.width, world.height) == (cols * (w + 1) + 1, rows * (h + 1) + 1)
    assert world.num_rooms == rows * cols
    assert len(world.doors) == rows * (cols - 1) + cols * (rows - 1)
    assert world.num_obstacles == obstacles * rows * cols
    assert world.start == (1, 1) and world.room_of(world.start) == "R1"
    labelled = {lab: c for c, labs in world.labelled_cells.items() for lab in labs}
    names = [lab for lab, _ in GOALS[:goals]]
    assert set(names) <= set(labelled)
    rooms = [world.room_of(labelled[n]) for n in names]
    assert len(set(rooms)) == goals and "R1" not in rooms  # each its own room
    if goals:
        assert rooms[0] == f"R{rows * cols}"  # g: the room farthest from the start
    dist = distances_from(world, world.start)
    free = world.room >= 0
    assert np.isfinite(dist[free]).all()  # every room cell is reachable from the start
    for door in world.doors:
        assert np.isfinite(dist[door[1], door[0]])


def test_deterministic_and_seeded() -> None:
    a = generated_world(4, 5, seed=7).to_toml()
    assert a == generated_world(4, 5, seed=7).to_toml()
    assert a != generated_world(4, 5, seed=8).to_toml()


def test_ten_by_ten_has_a_thousand_subtasks() -> None:
    world = generated_world(10, 10)
    assert world.num_rooms == 100 and len(world.doors) == 180
    subs = generate(world)
    assert len(subs) == 1000
    assert len({s.name for s in subs}) == 1000
    assert {s.area[2:] for s in subs} == {(7, 7)}  # one crop shape: full batched groups


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="rooms"):
        generated_world(0, 3)
    with pytest.raises(ValueError, match="goals need"):
        generated_world(1, 2, goals=2)
    with pytest.raises(ValueError, match="do not fit"):
        generated_world(2, 2, (3, 3), obstacles=9)
    with pytest.raises(ValueError, match="at least 3"):
        generated_world(2, 2, (2, 5))


def test_cli_writes_a_world_that_loads(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       ) -> None:
    out = tmp_path / "big.toml"
    assert main(["worlds", "generate", "--rooms", "3x4", "--room-size", "4x6",
                 "--obstacles", "2", "--seed", "5", "-o", str(out)]) == 0
    assert "12 rooms, 17 doors, 24 obstacles" in capsys.readouterr().err
    world = load_world(str(out))
    assert out.read_text() == generated_world(3, 4, (4, 6), obstacles=2, seed=5).to_toml()
    assert world.to_toml() == out.read_text()
    assert main(["worlds", "generate", "--rooms", "2x1", "--json"]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert (doc["rooms"], doc["doors"], doc["subtasks"]) == (2, 1, 4)  # start<->d1, d1<->g
    assert doc["toml"].startswith('name = "rooms-2x1"')
    assert "g" in doc["atoms"] and "p" not in doc["atoms"]  # one goal fits two rooms


@pytest.mark.parametrize("argv", [
    ["--rooms", "0x3"], ["--rooms", "ten"], ["--room-size", "2x5", "--rooms", "2x2"],
    ["--rooms", "2x2", "--goals", "9"], ["--rooms", "1x2", "--goals", "3"],
    ["--rooms", "2x2", "--room-size", "3x3", "--obstacles", "9"]])
def test_cli_bad_input_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = main(["worlds", "generate", *argv])
    except SystemExit as exc:  # argparse's own refusals
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()


@pytest.mark.parametrize("name", ['x" # hi', "back\\slash\\n", "plain"])
def test_generated_names_are_taken_as_given(name: str, tmp_path: Path) -> None:
    out = tmp_path / "g.toml"
    assert main(["worlds", "generate", "--rooms", "2x2", "--name", name, "-o", str(out)]) == 0
    assert load_world(str(out)).name == name


@pytest.mark.parametrize("name", ["", "  ", "two\nlines"])
def test_generated_names_that_cannot_be_are_refused(name: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "g.toml"
    assert main(["worlds", "generate", "--rooms", "2x2", "--name", name, "-o", str(out)]) == 2
    assert "name may not" in capsys.readouterr().err and not out.exists()


def test_door_symbols_are_safe_and_enough() -> None:
    """Door symbols once ran out at 7,936 doors and included combining marks and a
    space (U+1680) from 17 x 17 rooms on: every size up to MAX_ROOMS must work."""
    import unicodedata

    from moprl.world.generate import MAX_ROOMS, door_chars

    chars = door_chars()
    side = int(MAX_ROOMS ** 0.5)
    assert len(chars) >= 2 * side * (side - 1)                  # 100 x 100: 19,800
    assert len(set(chars)) == len(chars)
    assert all(unicodedata.category(c).startswith("L") and not c.isspace()
               and len(f"a{c}b".splitlines()) == 1 for c in chars)
    assert chars[:450] == tuple(chr(c) for c in range(0x100, 0x100 + 450))  # 0.1's worlds


def test_a_world_past_the_old_symbols_loads(tmp_path: Path) -> None:
    out = tmp_path / "w.toml"
    assert main(["worlds", "generate", "--rooms", "20x20", "--room-size", "3x3",
                 "--obstacles", "0", "-o", str(out)]) == 0
    world = load_world(str(out))
    assert len(world.doors) == 2 * 20 * 19


@pytest.mark.slow
def test_the_largest_generated_world_loads(tmp_path: Path) -> None:
    out = tmp_path / "w.toml"
    assert main(["worlds", "generate", "--rooms", "100x100", "--room-size", "3x3",
                 "--obstacles", "0", "-o", str(out)]) == 0
    assert len(load_world(str(out)).doors) == 19_800
