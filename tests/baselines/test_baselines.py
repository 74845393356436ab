"""Baselines: decomposition, and each baseline trains into a runnable controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from moprl.baselines.dirl import decompose, dijkstra, region_sequences
from moprl.tasks import compile
from moprl.world import load_world

WORLD = load_world("four-rooms")


@pytest.mark.parametrize(("task", "sequences"), [
    ("F g | F p", [["start", "p"], ["start", "g"]]),
    ("F (g & F p)", [["start", "g", "p"]]),
    ("F g", [["start", "g"]]),
    ("F g & G !r3", [["start", "g"]]),
    ("F (g & F (p & F (g & F start)))", [["start", "g", "p", "g", "start"]]),
])
def test_dirl_decomposition(task: str, sequences: list[list[str]]) -> None:
    got = region_sequences(WORLD, compile(task, letters=WORLD.letters))
    assert sorted(got) == sorted(sequences)


def test_dirl_avoid_cells_and_dijkstra() -> None:
    dfa = compile("F g & G !r3", letters=WORLD.letters)
    _, edges = decompose(WORLD, dfa)
    assert len(edges) == 1
    assert set(edges[0].avoid) == set(WORLD.room_cells("r3"))
    dfa2 = compile("F g | F p", letters=WORLD.letters)
    start2, edges2 = decompose(WORLD, dfa2)
    names = [WORLD.cell_name(e.target) for e in edges2]
    probs = [0.9 if n == "g" else 0.5 for n in names]
    best = dijkstra(start2, edges2, probs, dfa2)
    assert best is not None and WORLD.cell_name(edges2[best[0]].target) == "g"
    assert dijkstra(start2, edges2, [0.0] * len(edges2), dfa2) is None


def test_dfa_distances() -> None:
    pytest.importorskip("stable_baselines3")
    from moprl.baselines.product import dfa_distances

    dfa = compile("F (g & F p)", letters=WORLD.letters)  # g and p never hold together
    d = dfa_distances(dfa)
    q1 = dfa.step(dfa.initial, {"r1", "start"})
    q2 = dfa.step(q1, {"g", "r4"})
    assert d[q1] == 2 and d[q2] == 1 and d[dfa.step(q2, {"p", "r2"})] == 0


@pytest.mark.slow
@pytest.mark.timeout(1500)
@pytest.mark.parametrize("method", ["flat", "spectrl", "dirl"])
def test_each_baseline_runs_on_f_g(method: str) -> None:
    pytest.importorskip("stable_baselines3")
    from moprl.experiments.reproduce import _baseline_job

    rec = _baseline_job(method, "F g", seed=0, steps=1024, episodes=40)
    assert rec["method"] == method and rec["train_steps"] == 1024
    assert 0.0 <= rec["success"] <= 1.0
    assert rec["cost"] is None or (rec["cost"] >= 24 and not math.isnan(rec["cost"]))
    assert rec["path"]


def test_product_batch_rewards() -> None:
    pytest.importorskip("stable_baselines3")
    from moprl.baselines.product import ProductBatch

    world = WORLD
    dfa = compile("F d1", letters=world.letters)
    for mode, reward in (("flat", 1.0), ("spectrl", 0.99)):
        b = ProductBatch(world, dfa, 1, mode, seed=0)
        b.reset()
        b.core.obstacles[0] = [b.core.flat(c) for c in ((12, 12), (12, 13), (11, 13),
                                                         (10, 13), (9, 13))]
        b.core._free[:] = False  # freeze obstacles
        moves = [1] * 5 + [2, 2, 1]
        rewards = []
        for a in moves:
            res = b.step(np.array([a]))
            rewards.append(float(res.reward[0]))
            if res.done[0]:
                break
        assert res.accepted[0]
        assert rewards[-1] == pytest.approx(reward)
        assert all(r == pytest.approx(0.0 if mode == "flat" else -0.01) for r in rewards[:-1])
