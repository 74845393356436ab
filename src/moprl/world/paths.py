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

# Lazy imports: scipy.sparse is imported only for grids past WAVEFRONT_CELLS.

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
    return grid_distances(open_, targets & ~world.wall)


def grid_distances(open_: NDArray[np.bool_], sources: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Steps from the nearest ``sources`` cell to every cell of a boolean grid, moving
    only onto ``open_`` cells (sources count as reached even when not open); -1 where
    none can be reached. Same shape as the masks (any 2-D grid, e.g. a crop)."""
    if open_.size <= WAVEFRONT_CELLS:
        return _wavefront(open_, sources)
    return _graph_search(open_, sources)


#: Grids up to this many cells are searched by wavefronts (one numpy pass per
#: distance level: fastest on small maps); larger ones by one search over the cell
#: graph (scipy.sparse.csgraph), about linear in the cells.
WAVEFRONT_CELLS = 4096


def _wavefront(open_: NDArray[np.bool_], sources: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Multi-source distances by whole wavefronts (time: cells x levels)."""
    frontier = sources.copy()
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


def _graph_search(open_: NDArray[np.bool_], sources: NDArray[np.bool_]) -> NDArray[np.int64]:
    """The same distances by one shortest-path search over the graph of cells (a
    virtual root joined to every source; moves between open cells, and from a source
    to an open neighbour; unit steps), in time about linear in the cells."""
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import dijkstra

    h, w = open_.shape
    n = h * w
    idx = np.arange(n, dtype=np.int64).reshape(h, w)
    may_leave = (open_ | sources).ravel()
    may_enter = open_.ravel()
    rows, cols = [], []
    for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :])):
        a, b = a.ravel(), b.ravel()
        for u, v in ((a, b), (b, a)):
            keep = may_leave[u] & may_enter[v]
            rows.append(u[keep])
            cols.append(v[keep])
    root = n
    src = np.flatnonzero(sources.ravel())
    rows.append(np.full(src.size, root, dtype=np.int64))
    cols.append(src)
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_array((np.ones(r.size, dtype=np.int8), (r, c)), shape=(n + 1, n + 1)).tocsr()
    from_root = dijkstra(graph, directed=True, indices=root, unweighted=True)[:n]
    reached = np.isfinite(from_root)
    dist = np.full(n, -1, dtype=np.int64)
    dist[reached] = from_root[reached].astype(np.int64) - 1
    return dist.reshape(h, w)


def distance(world: World, a: Cell, b: Cell) -> int:
    """Obstacle-free number of steps from cell ``a`` to cell ``b`` (-1 if unreachable)."""
    return int(distances_from(world, a)[b[1], b[0]])
