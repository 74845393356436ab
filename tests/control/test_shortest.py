"""The obstacle-free shortest cost of a task (the cost bound's ``a``): the thesis's
values, and a world where the avoid part of the task makes the path longer."""

from __future__ import annotations

import pytest

from moprl.control.shortest import shortest_task_cost
from moprl.tasks import compile
from moprl.world import load_world


@pytest.mark.parametrize(("world", "task", "cost"), [
    ("four-rooms", "F p | F g", 16), ("four-rooms", "F (g & F p)", 42),
    ("four-rooms", "F g", 24), ("four-rooms", "F g & G !r3", 24),
    ("four-rooms", "F (g & F (p & F (g & F start)))", 84),
    ("nine-rooms", "F g | F y", 26), ("nine-rooms", "(!R4 U p) & (!R7 U g)", 63),
    ("nine-rooms", "F y & F c & F p & F g", 92),
])
def test_obstacle_free_costs_match_thesis(world: str, task: str, cost: int) -> None:
    w = load_world(world)
    assert shortest_task_cost(w, compile(task, letters=w.letters)) == cost


def test_unsatisfiable_and_immediate() -> None:
    w = load_world("four-rooms")
    assert shortest_task_cost(w, compile("G !r1", letters=w.letters)) is None
    assert shortest_task_cost(w, compile("F start", letters=w.letters)) == 0


DETOUR = '''name = "detour"
room_prefix = "r"
grid = """
#########
#S.1.2.g#
#.#####.#
#.......#
#########
"""
[symbols]
S = { labels = ["start"] }
g = { labels = ["g"] }
1 = { labels = ["d1"], door = true }
2 = { labels = ["d2"], door = true }
'''


def test_the_cost_bound_follows_the_avoid_part() -> None:
    """Along the top row through r2 the goal is 6 steps away; avoiding r2 it takes
    the corridor below, 10 steps: the bound ``a`` must tell the two tasks apart."""
    from moprl.world import loads_world

    w = loads_world(DETOUR)
    assert w.room_of((4, 1)) == "r2" and w.room_of((1, 3)) == "r1"
    assert shortest_task_cost(w, compile("F g", letters=w.letters)) == 6
    assert shortest_task_cost(w, compile("F g & G !r2", letters=w.letters)) == 10
    assert shortest_task_cost(w, compile("!d1 U g", letters=w.letters)) == 10
    assert shortest_task_cost(w, compile("F d2 & F g", letters=w.letters)) == 6
    assert shortest_task_cost(w, compile("G !g", letters=w.letters)) == 0  # the start
    assert shortest_task_cost(w, compile("F g & G !r1", letters=w.letters)) is None
