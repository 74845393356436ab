"""Obstacle-free BFS distances."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from moprl.world import distance, distances_from, load_world


def test_thesis_distances() -> None:
    w = load_world("four-rooms")
    assert distance(w, (1, 1), (13, 1)) == 16  # through d1
    assert distance(w, (1, 1), (13, 13)) == 24
    assert distance(w, (1, 1), (7, 3)) == 8
    assert distance(w, (13, 13), (13, 13)) == 0


def test_distances_match_python_bfs() -> None:
    from collections import deque

    w = load_world("nine-rooms")
    src = (1, 1)
    ref = {src: 0}
    queue = deque([src])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((0, -1), (1, 0), (0, 1), (-1, 0)):
            nxt = (x + dx, y + dy)
            if not w.is_wall(nxt) and nxt not in ref:
                ref[nxt] = ref[(x, y)] + 1
                queue.append(nxt)
    dist = distances_from(w, src)
    for (x, y), d in ref.items():
        assert dist[y, x] == d
    assert int(np.count_nonzero(dist >= 0)) == len(ref)


def test_distances_to_a_set_is_the_nearest_source() -> None:
    """Multi-source distances equal the minimum over single-source searches, and
    cells that are not passable are neither crossed nor reached."""
    from moprl.world.paths import distances_to

    w = load_world("four-rooms")
    sources = [(1, 1), (13, 13), (7, 3)]
    mask = np.zeros_like(w.wall)
    for x, y in sources:
        mask[y, x] = True
    got = distances_to(w, mask)
    ref = np.min([distances_from(w, c) for c in sources], axis=0)
    assert np.array_equal(got[~w.wall], ref[~w.wall]) and (got[w.wall] == -1).all()
    blocked = ~w.wall.copy()
    blocked[3, 7] = False  # close door d1: r2 is then reached only through r4
    only = np.zeros_like(w.wall)
    only[1, 1] = True
    far = distances_to(w, only, blocked)
    assert far[3, 7] == -1 and far[1, 13] > distances_from(w, (1, 1))[1, 13]


def _python_bfs(open_: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """The plain queue-based reference: sources at 0, moves onto open cells only."""
    from collections import deque

    h, w = open_.shape
    dist = np.full((h, w), -1, dtype=np.int64)
    queue = deque()
    for y, x in zip(*np.nonzero(sources), strict=True):
        dist[y, x] = 0
        queue.append((int(y), int(x)))
    while queue:
        y, x = queue.popleft()
        for dy, dx in ((-1, 0), (0, 1), (1, 0), (0, -1)):
            ny, nx = y + dy, x + dx
            if 0 <= ny < h and 0 <= nx < w and open_[ny, nx] and dist[ny, nx] < 0:
                dist[ny, nx] = dist[y, x] + 1
                queue.append((ny, nx))
    return dist


@settings(max_examples=150, deadline=None)
@given(h=st.integers(1, 14), w=st.integers(1, 14), seed=st.integers(0, 2**32 - 1),
       density=st.floats(0.0, 0.6))
def test_both_searches_match_a_plain_bfs(h: int, w: int, seed: int, density: float) -> None:
    """The wavefront search (small grids) and the graph search (large grids) both
    equal a queue-based BFS, with sources that are not open (reached, never crossed)."""
    from moprl.world.paths import _graph_search, _wavefront

    rng = np.random.default_rng(seed)
    open_ = rng.random((h, w)) >= density
    sources = rng.random((h, w)) < 0.08
    ref = _python_bfs(open_, sources)
    assert np.array_equal(_wavefront(open_, sources), ref)
    assert np.array_equal(_graph_search(open_, sources), ref)


def test_a_large_maze_is_searched_in_linear_time() -> None:
    """A 601 x 601 serpentine maze (distances up to 181,200): the graph search is
    used past WAVEFRONT_CELLS and gives the exact end-to-end distance."""
    from moprl.world.paths import WAVEFRONT_CELLS, grid_distances

    n = 601
    open_ = np.ones((n, n), dtype=bool)
    for r in range(1, n, 2):
        open_[r, :] = False
        open_[r, n - 1 if (r // 2) % 2 == 0 else 0] = True
    assert open_.size > WAVEFRONT_CELLS
    src = np.zeros_like(open_)
    src[0, 0] = True
    dist = grid_distances(open_, src)
    corridors = (n + 1) // 2
    assert dist.max() == corridors * (n - 1) + 2 * (corridors - 1)  # through each gap
