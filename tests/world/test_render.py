"""Pictures and descriptions of a world: the room overlay, the JSON summary, GIFs."""

from __future__ import annotations

from pathlib import Path

from moprl.world import WorldBatch, load_world


def test_room_overlay_marks_rooms_doors_and_walls() -> None:
    from moprl.world.render import room_overlay

    w = load_world("four-rooms")
    rows = room_overlay(w)
    assert len(rows) == w.height and all(len(r) == w.width for r in rows)
    for y in range(w.height):
        for x in range(w.width):
            room = w.room_of((x, y))
            want = "#" if w.wall[y, x] else "+" if room is None else \
                "123456789"[w.room_labels.index(room)]
            assert rows[y][x] == want


def test_world_summary_is_the_show_json() -> None:
    import json

    from moprl.world.render import world_summary

    w = load_world("four-rooms")
    doc = json.loads(json.dumps(world_summary(w, [(2, 2), (9, 9)])))
    assert doc["start"] == [1, 1] and doc["obstacles"] == [[2, 2], [9, 9]]
    assert set(doc["rooms"]) == {"r1", "r2", "r3", "r4"}
    assert sum(r["obstacles"] for r in doc["rooms"].values()) == 5
    assert ["r1", "start"] in doc["letters"]


def test_a_gif_has_one_frame_per_step(tmp_path: Path) -> None:
    from PIL import Image

    from moprl.world.render import write_gif

    w = load_world("four-rooms")
    batch = WorldBatch(w, 1, seed=0)
    batch.reset()
    steps = [((1, 1), batch.obstacles_xy[0]), ((2, 1), batch.obstacles_xy[0]),
             ((3, 1), batch.obstacles_xy[0])]
    out = tmp_path / "e.gif"
    write_gif(w, steps, out)
    with Image.open(out) as img:
        assert img.format == "GIF" and img.n_frames == 3
        assert img.size == (w.width * 12, w.height * 12)
