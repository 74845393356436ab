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
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from moprl.planning.hlm import Hlm, HlmEdge, hlm_from_domain
from moprl.planning.product import build_product, task_automaton

if TYPE_CHECKING:
    from moprl.domains.base import Domain
    from moprl.planning.planner import ParetoPath


class _Trained(Protocol):
    """What :func:`train_for` reads of a run: per subtask, how its training stopped."""

    @property
    def training(self) -> Mapping[str, Mapping[str, Any]]: ...


R = TypeVar("R", bound=_Trained)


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


def target_gains(paths: Sequence[ParetoPath], target: float) -> list[dict[str, Any]]:
    """Where training to ``target`` pays, before it is spent (``moprl plan --target``):
    for each path, its subtasks whose estimated success (as the plan used it, so
    conditioned on the subtask before where the model is) is below ``target``, and the
    path's success if each of them reached ``target`` (the others unchanged).

    :param paths: Pareto paths (:attr:`moprl.planning.Plan.paths`).
    :param target: the success each subtask would reach.
    :return: per path (in the order given): ``success``, ``cost``, ``subtasks``,
        ``weak`` (a list of ``{"subtask", "success"}``), ``at_target`` (the path's
        success with the weak ones at the target) and ``gain`` (the difference).
    """
    out = []
    for p in paths:
        edges = list(p.edge_success) if p.edge_success else None
        if edges is None or len(edges) != len(p.subtasks):
            raise ValueError("a path without its subtasks' estimates (edge_success)")
        weak = [{"subtask": n, "success": e} for n, e in zip(p.subtasks, edges, strict=True)
                if e < target]
        raised = float(np.prod([max(e, target) for e in edges]))
        out.append({"success": p.success, "cost": p.cost, "subtasks": list(p.subtasks),
                    "weak": weak, "at_target": raised, "gain": raised - p.success})
    return out


def train_for(domain: Domain, formula: str,
              train: Callable[[list[str]], R]) -> tuple[R, list[str]]:
    """Train what ``formula`` can use, and the ways round what could not be trained.

    First the subtasks on the task's cheapest ways under the prior that every subtask
    succeeds at its step cap (:func:`useful_subtasks`); then, as long as some of them
    stopped at their cap of steps below the target (the run's ``training[name]
    ["stopped"] == "cap"``), the useful subtasks of the model without those, until no
    new one appears. A single subtask a seed cannot learn would otherwise leave the
    task without a path although a detour exists (PointMaze, seed 4: ``r3c1->r3c4`` at
    0 after 300,000 steps, while ``F b`` can go by ``a``).

    :param domain: the domain (its subtasks, their step caps and letters).
    :param formula: the task (LTLf over the domain's atoms).
    :param train: trains the given subtask names into one run (those trained before
        are kept) and returns it.
    :returns: the last run ``train`` returned and the names trained for the task
        (``train`` is called with an empty list when no sequence of subtasks satisfies
        the task).
    """
    prior = {s.name: (1.0, float(s.max_steps)) for s in domain.subtasks}
    names = useful_subtasks(hlm_from_domain(domain, prior), formula)
    missed: set[str] = set()
    while True:
        run = train(names)
        missed |= {n for n in names if run.training.get(n, {}).get("stopped") == "cap"}
        more = [n for n in useful_subtasks(hlm_from_domain(
            domain, {k: v for k, v in prior.items() if k not in missed}), formula)
            if n not in names]
        if not more:
            return run, names
        names = names + more
