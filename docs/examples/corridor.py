"""A minimal moprl domain, written from scratch: a windy corridor (numpy, batched).

Cells ``0 .. LENGTH-1`` in a row. Actions: 0 left, 1 right; with probability
``WIND`` the step goes left instead. Cell 0 is a pit: falling in fails the episode.
Atoms: ``a`` at cell 3, ``b`` at cell 8. Every episode starts at cell 5. A policy
sees its cell, one-hot. Subtasks: start -> a, start -> b, a -> b, b -> a, each
confined to the corridor (the area is everywhere) with at most 30 steps.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from moprl.domains.base import SubtaskSpec

LENGTH, WIND, START = 10, 0.2, 5
CELLS = {"start": START, "a": 3, "b": 8}
ATOMS = ("a", "b")


def spec(start: str, goal: str) -> SubtaskSpec:
    return SubtaskSpec(f"{start}->{goal}", start, goal, labels=frozenset({goal}),
                       possible=frozenset(ATOMS) - {goal}, max_steps=30)


class Corridor:
    """The domain: static facts and a factory of episode batches."""

    name, atoms, start, start_letter, letters = "corridor", ATOMS, "start", frozenset(), None
    subtasks = (spec("start", "a"), spec("start", "b"), spec("a", "b"), spec("b", "a"))

    def episodes(self, n: int, seed: int) -> CorridorEpisodes:
        return CorridorEpisodes(n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (LENGTH,), dtype=np.float32)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Discrete:
        return spaces.Discrete(2)

    def fingerprint(self) -> str:
        return f"corridor-{LENGTH}-{WIND}-{START}"


class CorridorEpisodes:
    """``n`` agents in their own corridors, stepped together."""

    def __init__(self, n: int, seed: int) -> None:
        self.n, self.rng = n, np.random.default_rng(seed)
        self.cell = np.full(n, START)

    def reset(self, at: SubtaskSpec | None = None, indices: np.ndarray | None = None) -> None:
        idx = slice(None) if indices is None else indices
        self.cell[idx] = CELLS[at.start] if at is not None else START

    def step(self, actions: np.ndarray, active: np.ndarray) -> np.ndarray:
        move = np.where((actions == 1) & (self.rng.random(self.n) >= WIND), 1, -1)
        self.cell = np.where(active, np.clip(self.cell + move, 0, LENGTH - 1), self.cell)
        return active & (self.cell == 0)  # fell into the pit

    def letters(self) -> np.ndarray:
        return ((self.cell == 3) * 1 + (self.cell == 8) * 2).astype(np.uint64)

    def observe(self, subtask: SubtaskSpec, idx: np.ndarray) -> np.ndarray:
        return np.eye(LENGTH, dtype=np.float32)[self.cell[idx]]

    def reached(self, subtask: SubtaskSpec) -> np.ndarray:
        return self.cell == CELLS[subtask.goal]

    def inside(self, subtask: SubtaskSpec) -> np.ndarray:
        return np.ones(self.n, dtype=bool)

    def snapshot(self, i: int) -> int:
        return int(self.cell[i])
