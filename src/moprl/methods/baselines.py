"""The baselines as :class:`~moprl.methods.Method` s: one controller per task.

- :class:`DirlStyle`: DiRL's decomposition of the task's automaton into region
  edges, one PPO policy per edge (an even share of the budget), each estimated,
  and Dijkstra over ``-log`` of the estimates for the path (:mod:`moprl.baselines.dirl`).
- :class:`ProductPolicy`: one PPO policy over the world x automaton product,
  rewarded SPECTRL-style (a quantitative monitor) or flat (only on acceptance)
  (:mod:`moprl.baselines.product`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from moprl.control.controller import Simulation, simulate, torch_policy
from moprl.control.report import PathReport, path_report
from moprl.domains.base import Domain
from moprl.learning.config import PpoConfig
from moprl.methods.common import grid_world
from moprl.tasks import compile
from moprl.tasks.automaton import Dfa
from moprl.world.spec import World

# Lazy imports: the baselines and the PPO learner (torch) are imported when a method
# trains.

#: DiRL-style: the step cap of an edge's training and estimation episodes.
DIRL_EDGE_STEPS = 150
#: DiRL-style: most episodes estimating one edge.
DIRL_ESTIMATE_EPISODES = 200
#: Offset of a baseline's simulation seed from the experiment's seed (apart from
#: the training seeds).
SIMULATION_SEED_OFFSET = 1000


@dataclass(frozen=True)
class BaselineController:
    """A baseline's controller for one task (:class:`~moprl.methods.Trained`).

    :param task: the task it was trained for.
    :param world: the world.
    :param dfa: the task's automaton over the world's letters.
    :param run: ``(episodes, seed) -> (subtask names, simulation)``, or ``None`` when
        the method found no path for the task.
    """

    task: str
    world: World
    dfa: Dfa
    run: Any

    def report(self, task: str, episodes: int, seed: int) -> PathReport | None:
        """Simulate the controller (seed ``seed + 1000``); ``None`` without a path."""
        if task != self.task:
            raise ValueError(f"this controller was trained for {self.task!r}, not {task!r}")
        if self.run is None:
            return None
        names, sim = self.run(episodes, seed + SIMULATION_SEED_OFFSET)
        return path_report(task, names, (math.nan, math.nan), self.world, self.dfa, sim)


@dataclass(frozen=True)
class DirlStyle:
    """DiRL-style (:class:`~moprl.methods.Method`)."""

    name: str = "dirl"
    per_task: bool = True
    estimates: bool = False

    def train(self, world: World | Domain, tasks: Sequence[str], steps: int, seed: int, *,
              episodes: int, out: Path, workers: int, config: PpoConfig | None,
              ) -> BaselineController:
        """One policy per region edge of the task's automaton (edge ``i`` seeded
        ``100 seed + i``, estimated on ``min(episodes, 200)`` episodes), the path by
        Dijkstra; an edge never completed in estimation keeps a tiny probability so
        that a path always exists (its measured success tells the truth)."""
        from moprl.baselines.dirl import DIRL_REWARDS, decompose, dijkstra
        from moprl.learning.ppo import estimate, train_policy

        world = grid_world(self.name, world)
        (task,) = tasks
        dfa = compile(task, letters=world.letters)
        base = config if config is not None else PpoConfig()
        start, edges = decompose(world, dfa)
        cfg = replace(base, rewards=DIRL_REWARDS, max_steps=DIRL_EDGE_STEPS)
        per_edge = steps // max(1, len(edges))  # 0: untrained policies
        policies, success = [], []
        for i, e in enumerate(edges):
            sub = e.subtask(world)
            pol = train_policy(world, sub, per_edge, seed * 100 + i, cfg, avoid=e.avoid)
            st = estimate(pol, world, sub, min(episodes, DIRL_ESTIMATE_EPISODES), seed + i,
                          max_steps=DIRL_EDGE_STEPS, avoid=e.avoid)
            policies.append(pol)
            success.append(st.success)
        chosen = dijkstra(start, edges, [max(p, 1e-6) for p in success], dfa)
        if chosen is None:
            return BaselineController(task, world, dfa, None)
        subs = [edges[i].subtask(world) for i in chosen]
        acting = [torch_policy(policies[i]) for i in chosen]

        def run(n: int, sim_seed: int) -> tuple[list[str], Simulation]:
            return [s.name for s in subs], simulate(world, subs, acting, dfa, n, sim_seed)

        return BaselineController(task, world, dfa, run)


@dataclass(frozen=True)
class ProductPolicy:
    """SPECTRL-style or flat PPO over the product (:class:`~moprl.methods.Method`).

    :param name: ``"spectrl"`` or ``"flat"`` (the reward, see
        :func:`moprl.baselines.product.train_product_policy`).
    """

    name: str
    per_task: bool = True
    estimates: bool = False

    def train(self, world: World | Domain, tasks: Sequence[str], steps: int, seed: int, *,
              episodes: int, out: Path, workers: int, config: PpoConfig | None,
              ) -> BaselineController:
        """One policy over world x automaton, seeded ``seed``."""
        from moprl.baselines.product import simulate_product, train_product_policy

        world = grid_world(self.name, world)
        (task,) = tasks
        dfa = compile(task, letters=world.letters)
        base = config if config is not None else PpoConfig()
        policy = train_product_policy(world, dfa, steps, seed, self.name, base)

        def run(n: int, sim_seed: int) -> tuple[list[str], Simulation]:
            return [self.name], simulate_product(world, dfa, policy, n, sim_seed)

        return BaselineController(task, world, dfa, run)
