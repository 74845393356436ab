"""A domain's costs conditioned like its success: a subtask placed anywhere in a wide
region costs more on average than right after the subtask that hands it over at the
region's edge, and the plan must predict the controller's cost, not the estimate's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces

from moprl.domains.base import SubtaskSpec

pytest.importorskip("stable_baselines3")

LENGTH, START, EDGE, GOAL = 16, 8, 5, 15
ATOMS = ("a", "b")


def _spec(start: str, goal: str) -> SubtaskSpec:
    return SubtaskSpec(f"{start}->{goal}", start, goal, labels=frozenset({goal}),
                       possible=frozenset(ATOMS) - {goal}, max_steps=40)


class WideRegion:
    """Cells ``0 .. 15``, moves left or right. Region ``a`` is the whole left part
    (cells 0-5), ``b`` the last cell. From the start (cell 8) ``start->a`` hands over
    at cell 5, while a fresh ``a->b`` is placed uniformly in 0-5: 12.5 steps to ``b``
    on average against 10 after ``start->a``."""

    name, atoms, start, start_letter, letters = "wide-region", ATOMS, "start", frozenset(), None
    subtasks = (_spec("start", "a"), _spec("a", "b"))

    def episodes(self, n: int, seed: int) -> WideEpisodes:
        return WideEpisodes(n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (LENGTH,), dtype=np.float32)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Discrete:
        return spaces.Discrete(2)

    def fingerprint(self) -> str:
        return "wide-region-1"


class WideEpisodes:
    def __init__(self, n: int, seed: int) -> None:
        self.n, self.rng = n, np.random.default_rng(seed)
        self.cell = np.full(n, START)

    def reset(self, at: SubtaskSpec | None = None, indices: Any = None) -> None:
        idx = np.arange(self.n) if indices is None else np.asarray(indices)
        if at is None or at.start == "start":
            self.cell[idx] = START
        else:  # a region's start: anywhere in it
            self.cell[idx] = self.rng.integers(0, EDGE + 1, size=idx.size)

    def step(self, actions: Any, active: Any) -> Any:
        move = np.where(np.asarray(actions) == 1, 1, -1)
        self.cell = np.where(active, np.clip(self.cell + move, 0, LENGTH - 1), self.cell)
        return np.zeros(self.n, dtype=bool)

    def _in(self, region: str) -> Any:
        return self.cell <= EDGE if region == "a" else self.cell == GOAL

    def letters(self) -> Any:
        return (self._in("a") * 1 + self._in("b") * 2).astype(np.uint64)

    def observe(self, subtask: SubtaskSpec, idx: Any) -> Any:
        return np.eye(LENGTH, dtype=np.float32)[self.cell[idx]]

    def reached(self, subtask: SubtaskSpec) -> Any:
        return self._in(subtask.goal)

    def inside(self, subtask: SubtaskSpec) -> Any:
        return np.ones(self.n, dtype=bool)

    def distance(self, subtask: SubtaskSpec) -> Any:  # shaping: steps to the goal region
        if subtask.goal == "a":
            return np.maximum(self.cell - EDGE, 0).astype(np.float64)
        return (GOAL - self.cell).astype(np.float64)

    def snapshot(self, i: int) -> int:
        return int(self.cell[i])


def test_the_plan_predicts_the_controllers_cost(tmp_path: Path) -> None:
    from moprl.control.pairs import PAIRS_FILE
    from moprl.learning.domain import train_domain
    from moprl.pipeline import evaluate_paths, plan_task, run_model

    domain = WideRegion()
    run = train_domain(domain, tmp_path / "run", 4000, 0, episodes=200)
    fresh = run.statistics["a->b"]
    assert fresh.success == 1.0 and fresh.cost == pytest.approx(12.5, abs=0.6)
    task = "F (a & F b)"
    plan = plan_task(run, task, run_model(run))
    thesis = plan_task(run, task, run_model(run, conditioned=False))
    (path,) = plan.paths
    (old,) = thesis.paths
    assert list(path.subtasks) == list(old.subtasks) == ["start->a", "a->b"]
    (ev,) = evaluate_paths(run, plan, [path], episodes=300, seed=1)
    measured = ev.report.measured
    assert measured.success == 1.0 and measured.cost is not None
    # greedy policies on a windless line: 3 steps to the edge, then 10 to the goal
    assert measured.cost == pytest.approx(13.0, abs=0.3)
    assert path.cost == pytest.approx(measured.cost, abs=0.3)     # conditioned
    assert old.cost - measured.cost > 2.0                          # the estimate's 12.5
    # the steps are kept with the counts and read back: the same model again
    kept = (tmp_path / "run" / PAIRS_FILE).read_text()
    assert '"steps"' in kept
    assert plan_task(run, task, run_model(run)).paths[0].cost == path.cost
