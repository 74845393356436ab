"""Obstacle-free BFS distances."""

from __future__ import annotations

import numpy as np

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
