"""The thesis's product construction reproduces Table 5.6 (needs Spot)."""

from __future__ import annotations

import pytest

pytest.importorskip("spot")

from moprl.planning.thesis import (
    thesis_four_rooms_small,
    thesis_nine_rooms,
    thesis_product_size,
    thesis_reachable_size,
)
from moprl.world import load_world


@pytest.mark.parametrize(("formula", "size"), [
    ("F g", (7, 18)),
    ("F (p & F g)", (13, 36)),
    ("F (g & F (p & F (g & F start)))", (25, 72)),
    ("F g & F start & F p & F d1 & F d2", (143, 422)),
    ("F g & F start & F p & F d1 & F d2 & F d3 & F d4", (449, 1282)),
])
def test_four_room_tests_1_to_5_exact(formula: str, size: tuple[int, int]) -> None:
    assert thesis_product_size(thesis_four_rooms_small(), "1,1", formula) == size


@pytest.mark.parametrize(("formula", "size"), [
    ("F g & F p & G !R5", (46, 128)),
    ("F y & F c & F p & F g", (227, 796)),
    ("F y & F c & F p & F g & F d3", (452, 1596)),
    ("F y & F c & F p & F g & F d3 & F d7", (885, 3118)),
])
def test_nine_room_tests_exact(formula: str, size: tuple[int, int]) -> None:
    subs = thesis_nine_rooms(load_world("nine-rooms"))
    assert thesis_product_size(subs, "1,1", formula) == size


def test_nine_room_test_8_vertices() -> None:
    """Test 8: the vertex count matches (276); Spot 2.13 splits some guards of the
    19-state automaton differently, giving 1006 edges where the thesis had 1033."""
    f = ("F (g & F (p & F (g & F start))) | (F y & (F (g & F y & (F p & (F c & (F g & "
         "(F p & F start)))))))")
    v, e = thesis_product_size(thesis_nine_rooms(load_world("nine-rooms")), "1,1", f)
    assert v == 276 and 950 <= e <= 1033


def test_thesis_pruning_keeps_unreachable_vertices() -> None:
    """The thesis's 885x3118 for test 10 holds vertices the start cannot reach."""
    subs = thesis_nine_rooms(load_world("nine-rooms"))
    f = "F y & F c & F p & F g & F d3 & F d7"
    assert thesis_reachable_size(subs, "1,1", f) == (673, 2461)
