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

    :param world: the world.
    :param source: the ``(x, y)`` cell to start from.
    :param passable: optional ``[y, x]`` mask of cells that may be entered
        (default: every non-wall cell).
    :return: ``int64`` array of shape ``(height, width)`` indexed ``[y, x]``.
    """
    open_ = ~world.wall if passable is None else passable & ~world.wall
    x, y = source
    if not (0 <= x < world.width and 0 <= y < world.height) or not open_[y, x]:
        raise ValueError(f"cell {source} is not an open cell of world {world.name!r}")
    sources = np.zeros_like(open_)
    sources[y, x] = True
    return distances_to(world, sources, passable)


def distances_to(world: World, targets: NDArray[np.bool_],
                 passable: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
    """Steps from every cell to the nearest ``targets`` cell without obstacles (the
    moves are symmetric, so this is also the distance from the nearest target);
    -1 where no target can be reached.

    The search expands whole wavefronts with numpy shifts (one array operation per
    distance level, no Python loop over cells). Target cells count as reached
    even when they are not ``passable``; every other cell on a path must be.

    :param world: the world.
    :param targets: ``[y, x]`` mask of target cells (walls are ignored).
    :param passable: optional ``[y, x]`` mask of cells that may be crossed
        (default: every non-wall cell).
    :return: ``int64`` array of shape ``(height, width)`` indexed ``[y, x]``.
    """
    open_ = ~world.wall if passable is None else passable & ~world.wall
    frontier = targets & ~world.wall
    dist = np.where(frontier, 0, -1).astype(np.int64)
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
