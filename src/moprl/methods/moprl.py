"""MOPRL as a :class:`~moprl.methods.Method`: one policy per subtask of a set,
trained once for every task; each task planned over the run and its safest Pareto
path run as the controller."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from moprl.control.report import PathReport
from moprl.defaults import EPISODES
from moprl.domains.base import Domain
from moprl.domains.grid import GridDomain
from moprl.learning.config import PpoConfig
from moprl.learning.runs import TrainedRun
from moprl.learning.store import load_grid_run
from moprl.learning.train import train_run
from moprl.pipeline import evaluate, plan_task
from moprl.subtasks import load_subtasks
from moprl.world.spec import World


@dataclass(frozen=True)
class MoprlRun:
    """A trained MOPRL run (:class:`~moprl.methods.Trained`).

    :param run: the run directory, loaded.
    :param pick: which Pareto path runs: ``"safest"`` (default), ``"cheapest"`` or
        a rank.
    """

    run: TrainedRun
    pick: str = "safest"

    def report(self, task: str, episodes: int, seed: int) -> PathReport | None:
        """Plan ``task`` over the run and simulate the picked path (``None``: no
        subtask sequence satisfies it)."""
        result = plan_task(self.run, task)
        if not result.satisfiable:
            return None
        return evaluate(self.run, result, self.pick, episodes, seed).report


@dataclass(frozen=True)
class Moprl:
    """MOPRL with a built-in subtask set (:class:`~moprl.methods.Method`).

    :param name: the method's name in records.
    :param subtasks: the subtask set (e.g. ``"four-rooms/small"``).
    :param tag: appended to the run directory's name (e.g. a learning-curve budget).
    """

    name: str
    subtasks: str
    tag: str = ""
    per_task: bool = False
    estimates: bool = True

    def train(self, world: World | Domain, tasks: Sequence[str], steps: int, seed: int, *,
              episodes: int, out: Path, workers: int, config: PpoConfig | None,
              ) -> MoprlRun:
        """Train the set into ``out/runs/<name><tag>-seed<seed>``, the per-task budget
        split evenly over its subtasks, each estimated on ``min(600, episodes)``
        episodes (resumed when already there).

        On a grid world the subtasks are the built-in set :attr:`subtasks`; a grid
        domain brings its own; any other domain trains its own subtasks with the
        domain learner (:func:`moprl.learning.domain.train_domain`, one process)."""
        run_dir = out / "runs" / f"{self.name}{self.tag}-seed{seed}"
        if not isinstance(world, World | GridDomain):
            from moprl.learning.domain import train_domain

            per = max(1, steps // max(1, len(world.subtasks)))
            return MoprlRun(train_domain(world, run_dir / world.name, per, seed,
                                         episodes=min(EPISODES, episodes), config=config))
        if isinstance(world, GridDomain):
            subtasks = list(world.grid_subtasks.values())
            world = world.world
        else:
            subtasks = load_subtasks(self.subtasks, world)
        train_run(world, subtasks, run_dir, max(1, steps // len(subtasks)),
                  min(EPISODES, episodes), workers, seed=seed, config=config)
        return MoprlRun(load_grid_run(run_dir))
