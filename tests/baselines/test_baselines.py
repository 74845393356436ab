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
@pytest.mark.parametrize(("method", "task", "steps", "shortest"), [
    ("dirl", "F g", 10_000, 24),
    ("spectrl", "F g", 30_000, 24),
    # flat PPO is the sparse-reward reference: on F g it never sees a reward at
    # these budgets (0 at 100,000 steps on three seeds), so it is checked on a goal
    # that random exploration reaches now and then
    ("flat", "F d1", 20_000, 8),
])
def test_each_baseline_beats_a_random_policy(method: str, task: str, steps: int,
                                             shortest: int) -> None:
    """At a small budget each baseline's controller succeeds far more often than
    the untrained (near-uniform) policy of the same method (F g: 0.047 on seed 0)."""
    pytest.importorskip("stable_baselines3")
    from moprl.experiments.reproduce import _baseline_job

    untrained = _baseline_job(method, task, seed=0, steps=0, episodes=300)
    rec = _baseline_job(method, task, seed=0, steps=steps, episodes=300)
    assert rec["method"] == method and rec["train_steps"] == steps and rec["path"]
    assert untrained["success"] <= (0.05 if task == "F g" else 0.3)
    assert rec["success"] >= max(0.5, 3 * untrained["success"])
    assert rec["cost"] >= shortest and not math.isnan(rec["cost"])


def test_product_batch_rewards() -> None:
    """Flat pays only acceptance; SPECTRL-style pays the step penalty plus the
    undiscounted quantitative-monitor term on every step (+0.3 per step nearer d1)
    and +1 and the jump to the accepting potential on acceptance."""
    pytest.importorskip("stable_baselines3")
    from moprl.baselines.product import MonitorRewards, ProductBatch

    world = WORLD
    dfa = compile("F d1", letters=world.letters)
    for mode in ("flat", "spectrl"):
        b = ProductBatch(world, dfa, 1, mode, seed=0)
        b.reset()
        b.core.obstacles[0] = [b.core.flat(c) for c in ((12, 12), (12, 13), (11, 13),
                                                         (10, 13), (9, 13))]
        b.core._free[:] = False  # freeze obstacles
        moves = [1] * 5 + [2, 2, 1]  # start (1, 1) -> (6, 1) -> (6, 3) -> d1 (7, 3)
        rewards = []
        for a in moves:
            res = b.step(np.array([a]))
            rewards.append(float(res.reward[0]))
            if res.done[0]:
                break
        assert res.accepted[0] and len(rewards) == 8
        if mode == "flat":
            assert rewards == [0.0] * 7 + [1.0]
            continue
        q0 = dfa.step(dfa.initial, world.letter(world.start))
        big_d = -float(b.phi[q0, b.core.flat((1, 1))]) - 8  # phi = -(8 + D * 1) at start
        from moprl.world.paths import distances_from

        assert big_d == distances_from(world, (7, 3)).max() + 1  # D: the longest d + 1
        r = MonitorRewards()
        assert all(x == pytest.approx(r.step + r.shaping) for x in rewards[:-1])
        # the last step: progress, and the potential jumps from -(1 + D) to 0
        assert rewards[-1] == pytest.approx(r.progress + r.step + r.shaping * (1 + big_d))


def test_monitor_potential_follows_the_task() -> None:
    """phi(q, c) = -(d_q(c) + D k(q)): d_q is the obstacle-free distance to the next
    progress cell through cells that keep the task alive, so under G !r3 the way
    through r3 does not count; accepting states are worth 0 and every state nearer
    acceptance in the monitor is worth more than every state farther from it."""
    pytest.importorskip("stable_baselines3")
    from moprl.baselines.product import dfa_distances, monitor_potential
    from moprl.world.paths import distances_from

    letters, ids = WORLD.letter_table
    g = WORLD.cells_with_label("g")[0]
    for task, avoid in (("F g", None), ("F g & G !r3", "r3")):
        dfa = compile(task, letters=WORLD.letters)
        col = np.array([dfa.column(dfa.mask(lt)) for lt in letters])
        phi = monitor_potential(WORLD, dfa, col)
        q = dfa.step(dfa.initial, WORLD.letter(WORLD.start))
        passable = ~WORLD.wall.copy()
        if avoid is not None:
            for c in WORLD.room_cells(avoid):
                passable[c[1], c[0]] = False
        ref = distances_from(WORLD, g, passable)
        d = -phi[q]
        big = d[ids >= 0].max()  # D + D * k(q): where g cannot be reached
        reach = ref >= 0
        assert np.array_equal(d[reach] - d[reach].min(), ref[reach])
        assert (d[~reach & (ids >= 0)] == big).all()
        if avoid is not None:
            # (1, 9) in r3 is nearer g through r3 than around it; here it counts as lost
            assert ref[9, 1] == -1 and d[9, 1] == big
        assert (phi[dfa.accepting] == 0).all()
    dfa = compile("F (g & F p)", letters=WORLD.letters)
    col = np.array([dfa.column(dfa.mask(lt)) for lt in letters])
    phi = monitor_potential(WORLD, dfa, col)
    k = dfa_distances(dfa)
    live = [q for q in range(dfa.num_states) if not dfa.rejecting[q]]
    for a in live:
        for b in live:
            if k[a] < k[b]:
                assert phi[a][ids >= 0].min() > phi[b][ids >= 0].max()
