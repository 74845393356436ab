"""A domain's pairs measured after a real predecessor (``moprl.control.pairs.lead_ins``):
where a placement draws a state no real hand-over carries, the second subtask of a
pair must be measured from the first's real hand-over, not from its placement."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces

from moprl.control.pairs import DOMAIN_RULE, FRESH, PAIRS_FILE, domain_pair_counts, lead_ins
from moprl.domains.base import SubtaskSpec

pytest.importorskip("stable_baselines3")

CELLS = 13
PLACES = {"start": 0, "a": 4, "b": 8, "c": 12}
ATOMS = ("a", "b", "c")
#: Below this energy the agent cannot move.
WEAK = 5


def _spec(start: str, goal: str) -> SubtaskSpec:
    return SubtaskSpec(f"{start}->{goal}", start, goal, labels=frozenset({goal}),
                       possible=frozenset(ATOMS) - {goal}, max_steps=20)


class Energy:
    """Cells ``0 .. 12`` on a line, moves left or right; places ``start`` (0), ``a``
    (4), ``b`` (8), ``c`` (12). The agent carries an energy that never changes along
    an episode: 10 from the start, uniform in ``0 .. 10`` when placed elsewhere; below
    5 it cannot move. So ``b->c`` completes after ``start->a, a->b`` always, but after
    a placed ``a->b`` only 6 times in 11."""

    name, atoms, start, start_letter, letters = "energy", ATOMS, "start", frozenset(), None
    subtasks = (_spec("start", "a"), _spec("a", "b"), _spec("b", "c"))

    def episodes(self, n: int, seed: int) -> EnergyEpisodes:
        return EnergyEpisodes(n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (CELLS,), dtype=np.float32)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Discrete:
        return spaces.Discrete(2)

    def fingerprint(self) -> str:
        return "energy-1"


class EnergyEpisodes:
    def __init__(self, n: int, seed: int) -> None:
        self.n, self.rng = n, np.random.default_rng(seed)
        self.cell = np.zeros(n, dtype=np.int64)
        self.energy = np.full(n, 10, dtype=np.int64)

    def reset(self, at: SubtaskSpec | None = None, indices: Any = None) -> None:
        idx = np.arange(self.n) if indices is None else np.asarray(indices)
        where = "start" if at is None else at.start
        self.cell[idx] = PLACES[where]
        self.energy[idx] = (10 if where == "start"
                            else self.rng.integers(0, 11, size=idx.size))

    def step(self, actions: Any, active: Any) -> Any:
        move = np.where(np.asarray(actions) == 1, 1, -1) * (self.energy >= WEAK)
        self.cell = np.where(active, np.clip(self.cell + move, 0, CELLS - 1), self.cell)
        return np.zeros(self.n, dtype=bool)

    def letters(self) -> Any:
        out = np.zeros(self.n, dtype=np.uint64)
        for bit, atom in enumerate(ATOMS):
            out |= (self.cell == PLACES[atom]).astype(np.uint64) << np.uint64(bit)
        return out

    def observe(self, subtask: SubtaskSpec, idx: Any) -> Any:
        return np.eye(CELLS, dtype=np.float32)[self.cell[idx]]

    def reached(self, subtask: SubtaskSpec) -> Any:
        return self.cell == PLACES[subtask.goal]

    def inside(self, subtask: SubtaskSpec) -> Any:
        return np.ones(self.n, dtype=bool)

    def distance(self, subtask: SubtaskSpec) -> Any:
        return np.abs(PLACES[subtask.goal] - self.cell).astype(np.float64)

    def snapshot(self, i: int) -> tuple[int, int]:
        return int(self.cell[i]), int(self.energy[i])


def test_lead_ins_are_the_dependent_predecessors_in_order() -> None:
    chained = [("w", "x"), ("x", "y"), ("v", "x"), ("w", "x"), ("y", "z")]
    assert lead_ins(chained, "x") == ["w", "v"]
    assert lead_ins(chained, "w") == []
    assert lead_ins(chained, "z") == ["y"]


def test_a_pair_is_measured_after_a_real_predecessor(tmp_path: Path) -> None:
    from moprl.learning.domain import train_domain
    from moprl.pipeline import evaluate_paths, plan_task, run_model

    run = train_domain(Energy(), tmp_path / "run", 4000, 0, episodes=200)
    # the training estimates come from placements: weak agents stay put
    assert run.statistics["start->a"].success == 1.0
    assert run.statistics["b->c"].success < 0.8
    counts = {(c.first, c.second): c for c in domain_pair_counts(run, 300)}
    # b->c after a->b after start->a: the energy of a real start, always enough
    after = counts[("a->b", "b->c")]
    assert after.started == 300 and after.completed == 300
    # start->a has no predecessor: a->b after it from the initial state (energy 10)
    assert counts[("start->a", "a->b")].completed == 300
    # alone, from their placements, the weak ones fail (6 of 11 can move)
    assert 0.4 < counts[(FRESH, "b->c")].success < 0.7
    doc = json.loads((tmp_path / "run" / PAIRS_FILE).read_text())
    assert doc["rule"] == DOMAIN_RULE
    task = "F (a & F (b & F c))"
    plan = plan_task(run, task, run_model(run, pair_episodes=300))
    path = plan.safest()
    assert list(path.subtasks) == ["start->a", "a->b", "b->c"]
    (ev,) = evaluate_paths(run, plan, [path], episodes=300, seed=1)
    assert ev.report.measured.success == 1.0
    assert path.success == pytest.approx(1.0)  # a placed a->b would have said ~0.55


def test_counts_of_another_rule_are_measured_again(tmp_path: Path) -> None:
    from moprl.learning.domain import train_domain

    run = train_domain(Energy(), tmp_path / "run", 2000, 0, episodes=50)
    first = domain_pair_counts(run, 60)
    file = tmp_path / "run" / PAIRS_FILE
    doc = json.loads(file.read_text())
    del doc["rule"]  # as kept by 0.2.0, whose pairs started from placements
    file.write_text(json.dumps(doc))
    steps: list[int] = []
    again = domain_pair_counts(run, 60, on_steps=steps.append)
    assert steps, "counts without the rule were read back instead of measured"
    assert again == first
    steps.clear()
    assert domain_pair_counts(run, 60, on_steps=steps.append) == first and not steps


def test_without_fresh_starts_the_start_vertex_subtasks_are_still_measured(
        tmp_path: Path) -> None:
    """A path's first subtask starts from the domain's initial state, not from the
    placements its training estimate came from: measured even when the fresh starts
    of the others are not asked for."""
    from moprl.learning.domain import train_domain

    run = train_domain(Energy(), tmp_path / "run", 2000, 0, episodes=50)
    counts = domain_pair_counts(run, 60, fresh=False)
    assert [(c.first, c.second) for c in counts] == [
        (FRESH, "start->a"), ("start->a", "a->b"), ("a->b", "b->c")]


def test_workers_measure_the_same_counts(tmp_path: Path) -> None:
    """Each simulation has its own seed: forked workers give the counts one process
    gives, in the same order, and the same environment steps."""
    import shutil

    from moprl.learning.domain import train_domain
    from moprl.learning.domain_run import load_domain_run

    run = train_domain(Energy(), tmp_path / "run", 2000, 0, episodes=50)
    shutil.copytree(tmp_path / "run", tmp_path / "copy")
    one: list[int] = []
    two: list[int] = []
    alone = domain_pair_counts(run, 90, on_steps=one.append, workers=1)
    forked = domain_pair_counts(load_domain_run(Energy(), tmp_path / "copy"), 90,
                                on_steps=two.append, workers=2)
    assert forked == alone and two == one and len(one) == 5  # 3 alone, 2 chained
    assert (tmp_path / "copy" / PAIRS_FILE).read_text() == \
        (tmp_path / "run" / PAIRS_FILE).read_text()
