"""Which subtasks a task can use: the lever of training only those.

Before anything is trained, a domain's subtasks can be planned over with a prior:
every subtask succeeds and costs what its geometry says (:func:`useful_subtasks`
takes those costs). The product with the task's automaton then tells which
subtasks lie on a way to the task's acceptance, and of those, which lie on one at
most ``slack`` more expensive than the cheapest: the subtasks worth training for
the task. Everything else in the product can never be part of a plan that is not
dominated by a much cheaper one under the prior.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping

import numpy as np

from moprl.planning.hlm import Hlm, HlmEdge
from moprl.planning.product import build_product, task_automaton


def _dijkstra(n: int, adjacency: list[list[tuple[int, float]]],
              sources: list[int]) -> np.ndarray:
    dist = np.full(n, np.inf)
    heap = [(0.0, s) for s in sources]
    for s in sources:
        dist[s] = 0.0
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, c in adjacency[u]:
            if d + c < dist[v]:
                dist[v] = d + c
                heapq.heappush(heap, (d + c, v))
    return dist


def useful_subtasks(hlm: Hlm, task: str, slack: float = 0.0,
                    cost: Mapping[str, float] | None = None) -> list[str]:
    """The subtasks on some way to the task's acceptance at most ``slack`` more
    expensive than the cheapest way, in the model's order.

    :param hlm: the model (successes are ignored: the prior is that all succeed).
    :param task: the task.
    :param slack: how much more a way may cost than the cheapest (same units).
    :param cost: per subtask name, its prior cost (default: the model's costs).
    :return: names; empty when no way satisfies the task.
    """
    prior = hlm if cost is None else Hlm(hlm.start, hlm.start_letter, tuple(
        HlmEdge(e.name, e.source, e.target, e.completion, e.before, e.possible, 1.0,
                float(cost.get(e.name, e.cost)), e.subtask) for e in hlm.edges))
    product = build_product(prior, task_automaton(task, prior))
    n = product.num_vertices
    fwd: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    bwd: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for u in range(n):
        for k in product.out_edges(u):
            v, c = int(product.targets[k]), float(product.cost[k])
            fwd[u].append((v, c))
            bwd[v].append((u, c))
    goals = np.flatnonzero(product.goal).tolist()
    if n == 0 or not goals:
        return []
    to_goal = _dijkstra(n, bwd, goals)
    best = float(to_goal[0])
    if not np.isfinite(best):
        return []
    from_start = _dijkstra(n, fwd, [0])
    keep: set[str] = set()
    for u in range(n):
        for k in product.out_edges(u):
            v = int(product.targets[k])
            if from_start[u] + float(product.cost[k]) + to_goal[v] <= best + slack + 1e-9:
                keep.add(prior.edges[int(product.edge_ids[k])].runs)
    return [e.name for e in hlm.edges if e.name in keep]
