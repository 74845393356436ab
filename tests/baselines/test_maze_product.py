"""Flat RL on PointMaze x the task's automaton: acceptance, violation, the shaping's
potential, and a short training that solves the U-maze's reach task."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics", reason="the robotics extra")

from moprl.baselines.maze_product import (
    MazeProductBatch,
    simulate_maze_product,
    train_maze_product,
)
from moprl.domains.pointmaze import MAZES, PointMazeDomain
from moprl.tasks import compile


@pytest.fixture(scope="module")
def umaze() -> PointMazeDomain:
    return PointMazeDomain(MAZES["pointmaze-umaze"])


def _put(batch: MazeProductBatch, i: int, cell: tuple[int, int], speed: float = 0.0) -> None:
    batch.eps._set(i, batch.domain.maze.centre(cell), np.array([speed, 0.0]))


def test_acceptance_violation_and_the_flat_reward(umaze: PointMazeDomain) -> None:
    dfa = compile("F b & G !a", letters=umaze.letters)
    batch = MazeProductBatch(umaze, dfa, 4, "flat", seed=0)
    batch.reset()
    maze = umaze.maze
    _put(batch, 0, maze.labels["b"])          # at b, at rest: accepted
    _put(batch, 1, maze.labels["a"])          # at a: violated
    _put(batch, 2, maze.labels["b"], 4.0)     # through b at 4 m/s: not at b
    res = batch.step(np.zeros((4, 2)))
    assert res.accepted.tolist() == [True, False, False, False]
    assert res.violated.tolist() == [False, True, False, False]
    assert res.reward.tolist() == [1.0, 0.0, 0.0, 0.0]
    assert res.done.tolist() == [True, True, False, False]
    quiet = batch.steps.copy()
    batch.step(np.ones((4, 2)), np.array([False, False, True, True]))
    assert (batch.steps - quiet).tolist() == [0, 0, 1, 1]
    obs = batch.observe()
    assert obs.shape == (4, 4 + dfa.num_states) and (obs[:, 4:].sum(axis=1) == 1).all()


def test_the_shaping_rises_towards_progress_and_is_zero_on_violation(
        umaze: PointMazeDomain) -> None:
    maze = umaze.maze
    dfa = compile("F (b & F a)", letters=umaze.letters)
    batch = MazeProductBatch(umaze, dfa, 3, "shaped", seed=0)
    batch.reset()
    assert batch.phi_table is not None
    q0 = int(batch.q[0])
    phi = batch.phi_table[q0]
    s, mid, b = maze.start, (3, 2), maze.labels["b"]
    assert phi[s] < phi[mid] < phi[b]  # nearer b, worth more
    q1 = dfa.table[q0, dfa.column(dfa.mask({"b"}))]
    assert batch.phi_table[q1][maze.labels["b"]] > phi[b]  # past b: nearer acceptance
    # a violation gets no shaping term
    bad = compile("F b & G !a", letters=umaze.letters)
    vb = MazeProductBatch(umaze, bad, 1, "shaped", seed=0)
    vb.reset()
    _put(vb, 0, maze.labels["a"])
    res = vb.step(np.zeros((1, 2)))
    assert res.violated[0] and res.reward[0] == 0.0


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_short_training_reaches_b_in_the_u_maze(umaze: PointMazeDomain) -> None:
    """The shaped product reward is learnable: most seeds reach b. One PPO policy on
    the maze x automaton is unreliable (the reason moprl splits the task), so this
    judges five seeds, not one: at 200,000 steps seeds 0, 2, 3, 4 reached b in every
    one of 200 episodes, seed 1 in 3 (at 30,000 steps none did: the single seed this
    test once held passed or failed with the last digits of the CPU's rounding)."""
    from moprl.experiments.rooms import ROOMS_CONFIG

    dfa = compile("F b", letters=umaze.letters)
    reached = []
    for seed in range(5):
        policy = train_maze_product(umaze, dfa, 200_000, seed, ROOMS_CONFIG, "shaped",
                                    max_steps=300)
        sim = simulate_maze_product(umaze, dfa, policy, 200, 0, max_steps=300)
        assert set(sim.cause) <= {"", "step cap"}  # F b: nothing to violate
        reached.append(float(sim.success.mean()))
    assert sum(r >= 0.9 for r in reached) >= 3, reached
