"""Exact bi-objective search over the product: every Pareto-optimal path.

Objectives, both additive and non-negative, both minimised: the cost (sum of
the subtasks' costs) and ``-log p`` (``p`` = product of the subtasks' success
probabilities). Every goal (accepting) product vertex feeds one virtual sink,
so one search returns the global front.

- :func:`boa_star`: bi-objective A* (Hernández, Yeoh, Baier, Zhang, Koenig,
  Salzman: "Simple and efficient bi-objective search algorithms via fast
  dominance checks", AIJ 2023; BOA* of SoCS 2020). Labels leave the open list in
  lexicographic order of ``(f1, f2)``; a label is pruned in O(1) when its ``g2``
  is not below ``g2_min`` of its vertex or its ``f2`` not below ``g2_min`` of the
  sink. Heuristics: exact reverse-Dijkstra distances to the goals on each
  objective (consistent, so BOA* is exact).
- :func:`martins`: Martins' multi-label-setting algorithm (Martins, EJOR 1984;
  the thesis's choice): lexicographic extraction, non-dominated label sets per
  vertex (kept sorted, so dominance is a binary search), lazy deletion in the
  queue and pruning against the found front.
- :func:`brute_force`: enumerates every simple path to a goal, then filters
  (exponential; a test reference).

No rounding happens inside a search. Two values are *tied* when they differ by
at most a relative 1e-9; a label tied with or dominated by a kept one is
dropped, so the first path found for a point (lexicographically smallest by the
exact values, then in search order) represents it. The answer is the
non-dominated set of (cost, -log p) points, sorted by cost.
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from moprl.planning.product import Product

REL_TOL = 1e-9


@dataclass(frozen=True)
class Solution:
    """One Pareto-optimal point with one path.

    :param cost: total cost (steps).
    :param neglogp: ``-log`` of the success probability.
    :param edges: the path as product edge indices, in order.
    """

    cost: float
    neglogp: float
    edges: tuple[int, ...]

    @property
    def success(self) -> float:
        """Estimated success probability (product of the subtasks')."""
        return math.exp(-self.neglogp)


def _leq(a: float, b: float) -> bool:
    """``a <= b`` up to the relative tie tolerance."""
    if b == math.inf:
        return True
    return a <= b + REL_TOL * max(abs(a), abs(b))


def _dominates(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """``a`` weakly dominates ``b`` (ties count)."""
    return _leq(a[0], b[0]) and _leq(a[1], b[1])


def pareto_filter(points: list[Solution]) -> list[Solution]:
    """The non-dominated solutions (ties: the lexicographically first kept),
    sorted by cost."""
    ordered = sorted(points, key=lambda s: (s.cost, s.neglogp, s.edges))
    kept: list[Solution] = []
    for s in ordered:
        if not any(_dominates((k.cost, k.neglogp), (s.cost, s.neglogp)) for k in kept):
            kept = [k for k in kept if not _dominates((s.cost, s.neglogp), (k.cost, k.neglogp))]
            kept.append(s)
    return sorted(kept, key=lambda s: (s.cost, s.neglogp))


def _trivial(product: Product) -> list[Solution] | None:
    if product.num_vertices == 0:
        return []
    if product.goal[0]:
        return [Solution(0.0, 0.0, ())]
    return None


def _reverse_distances(product: Product, weights: NDArray[np.float64]) -> list[float]:
    """Exact distance from every vertex to the nearest goal on one objective."""
    n = product.num_vertices
    sources = np.repeat(np.arange(n), np.diff(product.offsets))
    incoming: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for s, t, w in zip(sources.tolist(), product.targets.tolist(), weights.tolist(),
                       strict=True):
        incoming[t].append((s, w))
    dist = [math.inf] * n
    heap: list[tuple[float, int]] = []
    for v in np.flatnonzero(product.goal).tolist():
        dist[v] = 0.0
        heap.append((0.0, v))
    heapq.heapify(heap)
    while heap:
        d, v = heapq.heappop(heap)
        if d > dist[v]:
            continue
        for u, w in incoming[v]:
            nd = d + w
            if nd < dist[u]:
                dist[u] = nd
                heapq.heappush(heap, (nd, u))
    return dist


def _lists(product: Product) -> tuple[list[int], list[int], list[float], list[float],
                                     list[bool]]:
    """The product's arrays as Python lists (fast scalar access in the searches)."""
    return (product.offsets.tolist(), product.targets.tolist(), product.cost.tolist(),
            product.neglogp.tolist(), product.goal.tolist())


def _unwind(pred: list[int], edge: list[int], label: int) -> tuple[int, ...]:
    path = []
    while pred[label] >= 0:
        path.append(edge[label])
        label = pred[label]
    return tuple(reversed(path))


def boa_star(product: Product, heuristic: bool = True) -> list[Solution]:
    """Every Pareto-optimal (cost, -log p) point with one path, by BOA*.

    :param product: the product graph.
    :param heuristic: use reverse-Dijkstra heuristics (exact, consistent);
        ``False`` runs the blind variant (the same answer).
    """
    trivial = _trivial(product)
    if trivial is not None:
        return trivial
    n = product.num_vertices
    offsets, targets, cost, nlp, goal = _lists(product)
    if heuristic:
        h1 = _reverse_distances(product, product.cost)
        h2 = _reverse_distances(product, product.neglogp)
    else:
        h1 = [0.0] * n
        h2 = [0.0] * n
    if h1[0] == math.inf:
        return []
    g2_min = [math.inf] * n
    g2_sink = math.inf
    pred: list[int] = [-1]
    edge: list[int] = [-1]
    g1s: list[float] = [0.0]
    g2s: list[float] = [0.0]
    verts: list[int] = [0]
    heap: list[tuple[float, float, int]] = [(h1[0], h2[0], 0)]
    found: list[Solution] = []
    tol = REL_TOL
    while heap:
        _, f2, lab = heapq.heappop(heap)
        v = verts[lab]
        g2 = g2s[lab]
        m = g2_min[v]
        if m != math.inf and g2 >= m - tol * max(g2, m):
            continue
        if g2_sink != math.inf and f2 >= g2_sink - tol * max(f2, g2_sink):
            continue
        g2_min[v] = g2
        if goal[v]:
            g2_sink = g2
            found.append(Solution(g1s[lab], g2, _unwind(pred, edge, lab)))
            continue
        g1 = g1s[lab]
        for e in range(offsets[v], offsets[v + 1]):
            t = targets[e]
            if h1[t] == math.inf:
                continue
            ng2 = g2 + nlp[e]
            mt = g2_min[t]
            if mt != math.inf and ng2 >= mt - tol * max(ng2, mt):
                continue
            nf2 = ng2 + h2[t]
            if g2_sink != math.inf and nf2 >= g2_sink - tol * max(nf2, g2_sink):
                continue
            ng1 = g1 + cost[e]
            pred.append(lab)
            edge.append(e)
            g1s.append(ng1)
            g2s.append(ng2)
            verts.append(t)
            heapq.heappush(heap, (ng1 + h1[t], nf2, len(verts) - 1))
    return pareto_filter(found)


def martins(product: Product, heuristic: bool = True) -> list[Solution]:
    """Every Pareto-optimal (cost, -log p) point with one path, by Martins'
    multi-label-setting algorithm.

    Labels leave the queue in lexicographic order of ``(cost, -log p)`` plus, with
    ``heuristic``, the exact remaining distance to a goal on each objective
    (reverse Dijkstra; consistent, so the order is the same at every vertex and
    the algorithm stays label-setting: its goal-directed form, as in NAMOA*), and
    become permanent. Every permanent label of a vertex then has a cost no larger
    than any label still to come there, so dominance by the permanent labels is
    one comparison with their smallest ``-log p``; the temporary labels of a
    vertex are kept as a non-dominated list sorted by cost (``-log p`` then
    strictly decreasing), so a new label's dominance check and the removal of the
    labels it dominates are a binary search and a contiguous slice. Removed labels
    stay in the queue and are skipped when they come out (lazy deletion). A label
    is also dropped when its ``-log p`` plus the lower bound of the rest is no
    better than the found front: every point found so far costs no more than the
    label's completions, so it would dominate them.

    :param product: the product graph.
    :param heuristic: order by ``g + h`` (default); ``False``: the textbook order
        by ``g`` alone (the same answer, more labels).
    """
    trivial = _trivial(product)
    if trivial is not None:
        return trivial
    n = product.num_vertices
    offsets, targets, cost, nlp, goal = _lists(product)
    h2 = _reverse_distances(product, product.neglogp)
    if h2[0] == math.inf:
        return []
    h1 = _reverse_distances(product, product.cost) if heuristic else [0.0] * n
    if not heuristic:
        h2 = [0.0 if d < math.inf else d for d in h2]
    tol = REL_TOL
    pred: list[int] = [-1]
    edge: list[int] = [-1]
    g1s: list[float] = [0.0]
    g2s: list[float] = [0.0]
    verts: list[int] = [0]
    alive: list[bool] = [True]
    perm_min = [math.inf] * n  # smallest -log p of the permanent labels per vertex
    temp_c: list[list[float]] = [[] for _ in range(n)]  # temporary labels, by cost
    temp_w: list[list[float]] = [[] for _ in range(n)]
    temp_id: list[list[int]] = [[] for _ in range(n)]
    temp_c[0].append(0.0)
    temp_w[0].append(0.0)
    temp_id[0].append(0)
    sink_min = math.inf  # smallest -log p on the found front
    found: list[Solution] = []
    heap: list[tuple[float, float, int]] = [(h1[0], h2[0], 0)]

    def below(a: float, b: float) -> bool:  # a < b beyond the tie tolerance
        return b == math.inf or a < b - tol * max(a, b)

    while heap:
        _, _, lab = heapq.heappop(heap)
        if not alive[lab]:
            continue
        v = verts[lab]
        c, w = g1s[lab], g2s[lab]
        ids = temp_id[v]
        i = ids.index(lab)
        del ids[i], temp_c[v][i], temp_w[v][i]
        if not below(w, sink_min):
            continue
        perm_min[v] = min(perm_min[v], w)
        if goal[v]:
            sink_min = w
            found.append(Solution(c, w, _unwind(pred, edge, lab)))
            continue
        for e in range(offsets[v], offsets[v + 1]):
            t = targets[e]
            nw = w + nlp[e]
            if (h2[t] == math.inf or not below(nw, perm_min[t])
                    or not below(nw + h2[t], sink_min)):
                continue
            nc = c + cost[e]
            cs, ws, tid = temp_c[t], temp_w[t], temp_id[t]
            # dominated by a temporary label: the last one with cost <= nc (ties)
            j = bisect.bisect_right(cs, nc + tol * nc)
            if j and not below(nw, ws[j - 1]):
                continue
            # remove the temporary labels the new one dominates (a contiguous run)
            k = bisect.bisect_left(cs, nc - tol * nc)
            m = k
            while m < len(cs) and not below(ws[m], nw):
                alive[tid[m]] = False
                m += 1
            new = len(verts)
            pred.append(lab)
            edge.append(e)
            g1s.append(nc)
            g2s.append(nw)
            verts.append(t)
            alive.append(True)
            del cs[k:m], ws[k:m], tid[k:m]
            pos = bisect.bisect_left(cs, nc)
            cs.insert(pos, nc)
            ws.insert(pos, nw)
            tid.insert(pos, new)
            heapq.heappush(heap, (nc + h1[t], nw + h2[t], new))
    return pareto_filter(found)


def brute_force(product: Product, max_paths: int = 200_000,
                max_steps: int = 2_000_000) -> list[Solution]:
    """Every simple product path to a goal, Pareto-filtered (exponential; for tests).

    Pareto-optimal points never need a repeated product vertex: with
    non-negative objectives, cutting a cycle out never makes a path worse. Only
    vertices from which a goal can be reached are entered.

    :raises RuntimeError: after ``max_paths`` paths to a goal or ``max_steps``
        vertices entered (a dense multigraph has too many simple paths to list, even
        where few or none reach a goal).
    """
    trivial = _trivial(product)
    if trivial is not None:
        return trivial
    out: list[Solution] = []
    offsets, targets = product.offsets, product.targets
    on_path = np.zeros(product.num_vertices, dtype=bool)
    alive = _reaches_goal(product)
    steps = 0

    def walk(v: int, c: float, w: float, path: list[int]) -> None:
        nonlocal steps
        steps += 1
        if len(out) > max_paths or steps > max_steps:
            raise RuntimeError("too many paths for brute force")
        if product.goal[v]:
            out.append(Solution(c, w, tuple(path)))
            return
        on_path[v] = True
        for e in range(int(offsets[v]), int(offsets[v + 1])):
            t = int(targets[e])
            if not on_path[t] and alive[t]:
                path.append(e)
                walk(t, c + float(product.cost[e]), w + float(product.neglogp[e]), path)
                path.pop()
        on_path[v] = False

    walk(0, 0.0, 0.0, [])
    return pareto_filter(out)


def _reaches_goal(product: Product) -> NDArray[np.bool_]:
    """Which product vertices have a path to a goal vertex."""
    n = product.num_vertices
    sources = np.repeat(np.arange(n), np.diff(product.offsets))
    alive = np.asarray(product.goal, dtype=bool).copy()
    while True:
        grown = alive.copy()
        np.logical_or.at(grown, sources, alive[product.targets])
        if (grown == alive).all():
            return alive
        alive = grown


ALGORITHMS: dict[str, Callable[[Product], list[Solution]]] = {
    "boa": boa_star, "martins": martins, "brute": brute_force}
