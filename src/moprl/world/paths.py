"""Obstacle-free shortest paths between cells (breadth-first search).

Distances count agent steps with the four moves of the dynamics (up, right, down,
left); every non-wall cell can be entered, doors and labelled cells included.
They are the obstacle-free lower bounds of the thesis's cost guarantee and serve
as admissible heuristics in planning.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from moprl.world.spec import Cell, World


def distances_from(world: World, source: Cell, passable: NDArray[np.bool_] | None = None,
                   ) -> NDArray[np.int64]:
    """Steps from ``source`` to every cell without obstacles; -1 where unreachable.

    The search expands whole wavefronts with numpy shifts (one array operation per
    distance level, no Python loop over cells).

    :param world: the world.
    :param source: the ``(x, y)`` cell to start from.
    :param passable: optional ``[y, x]`` mask of cells that may be entered
        (default: every non-wall cell).
    :return: ``int64`` array of shape ``(height, width)`` indexed ``[y, x]``.
    """
    open_ = ~world.wall if passable is None else passable & ~world.wall
    dist = np.full(open_.shape, -1, dtype=np.int64)
    x, y = source
    if not (0 <= x < world.width and 0 <= y < world.height) or not open_[y, x]:
        raise ValueError(f"cell {source} is not an open cell of world {world.name!r}")
    frontier = np.zeros_like(open_)
    frontier[y, x] = True
    dist[y, x] = 0
    d = 0
    while frontier.any():
        d += 1
        grown = np.zeros_like(frontier)
        grown[1:, :] |= frontier[:-1, :]
        grown[:-1, :] |= frontier[1:, :]
        grown[:, 1:] |= frontier[:, :-1]
        grown[:, :-1] |= frontier[:, 1:]
        frontier = grown & open_ & (dist < 0)
        dist[frontier] = d
    return dist


def distance(world: World, a: Cell, b: Cell) -> int:
    """Obstacle-free number of steps from cell ``a`` to cell ``b`` (-1 if unreachable)."""
    return int(distances_from(world, a)[b[1], b[0]])
