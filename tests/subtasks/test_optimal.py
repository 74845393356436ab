"""The exact optimum of a subtask: a hand-computed case and Monte-Carlo agreement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binomtest

from moprl.errors import MoprlError
from moprl.subtasks import Subtask, builtin_set
from moprl.subtasks.env import SubtaskBatch
from moprl.subtasks.optimal import OptimalPolicy, TooLargeError, optimum, solve
from moprl.world import load_world
from moprl.world.spec import World, loads_world

# S and g are labelled (obstacles never enter them); the obstacle lives on the two
# free cells (2,1) and (2,2) and, unless the agent blocks it, must swap between them.
TINY = '''name = "tiny"
grid = """
#####
#S.g#
##.##
#####
"""
[symbols]
S = { labels = ["start"] }
g = { labels = ["g"] }
[obstacles]
r1 = 1
'''


def tiny() -> tuple[World, Subtask]:
    world = loads_world(TINY)
    return world, Subtask("S->g", (1, 1), (3, 1), (0, 0, 5, 4))


@pytest.mark.parametrize(("max_steps", "success", "cost"), [
    # obstacle spawns on (2,1) w.p. 1/2: it moves down, the agent goes right twice
    # (the agent on (2,1) blocks its only move); on (2,2): the agent first bumps the
    # wall once while it comes up, then the same, 3 steps.
    (1, 0.0, None), (2, 0.5, 2.0), (3, 1.0, 2.5), (50, 1.0, 2.5)])
def test_tiny_world_by_hand(max_steps: int, success: float, cost: float | None) -> None:
    world, sub = tiny()
    opt = optimum(world, sub, max_steps)
    assert opt.success == pytest.approx(success, abs=1e-12)
    if cost is None:
        assert opt.cost is None
    else:
        assert opt.cost == pytest.approx(cost, abs=1e-12)
    assert opt.states == 2 * 3  # agent on S, (2,1), (2,2) x two placements
    assert opt.to_json()["success"] == opt.success


def _run_policy(world: World, sub: Subtask, policy: OptimalPolicy, max_steps: int, n: int,
                seed: int) -> tuple[int, float]:
    batch = SubtaskBatch(world, sub, n, seed=seed, max_steps=max_steps)
    batch.reset()
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    steps = np.zeros(n)
    while active.any():
        idx = np.flatnonzero(active)
        actions = np.zeros(n, dtype=np.int64)
        actions[idx] = policy.act(max_steps - batch.core.steps[idx], batch.core.agent[idx],
                                  batch.core.obstacles[idx], batch.core.obstacle_ids)
        res = batch.step(actions, active)
        done = res.done & active
        success |= res.reached & active
        steps[done] = batch.core.steps[done]
        active &= ~done
    return int(success.sum()), float(steps[success].mean())


@pytest.mark.parametrize(("name", "max_steps"), [("p->d3", 10), ("d3->p", 11), ("d2->d4", 7)])
def test_monte_carlo_agrees_with_the_optimum(name: str, max_steps: int) -> None:
    """The optimal policy run in the real core (two obstacles in r2: order matters)
    succeeds as often as computed, within a 99.9% binomial interval."""
    world = load_world("four-rooms")
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == name)
    opt, policy = solve(world, sub, max_steps, keep_policy=True)
    assert policy is not None
    assert 0.5 < opt.success < 1.0  # tight caps: a real trade-off between speed and risk
    n = 6000
    k, cost = _run_policy(world, sub, policy, max_steps, n, seed=3)
    ci = binomtest(k, n).proportion_ci(0.999)
    assert ci.low <= opt.success <= ci.high
    assert cost == pytest.approx(opt.cost, abs=0.1)


def test_four_room_subtasks_are_solvable_with_certainty() -> None:
    world = load_world("four-rooms")
    for sub in builtin_set("four-rooms/small", world):
        opt = optimum(world, sub, 100)
        assert opt.success > 1 - 1e-9, sub.name
        # never faster than the obstacle-free shortest path
        dx, dy = abs(sub.goal[0] - sub.start[0]), abs(sub.goal[1] - sub.start[1])
        assert opt.cost >= dx + dy - 1e-9


def test_avoided_cells_count() -> None:
    world, sub = tiny()
    # avoiding the only way to the goal makes it unreachable
    assert optimum(world, sub, 10, avoid=frozenset({(2, 1)})).success == 0.0


def test_too_large_is_refused() -> None:
    world = load_world("four-rooms")
    big = builtin_set("four-rooms/big", world)[0]
    with pytest.raises(TooLargeError, match="exceed the limit"):
        optimum(world, big, 100)
    with pytest.raises(MoprlError, match="at least 1"):
        optimum(world, big, 0)


def test_stopping_at_the_fixed_point_is_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    """Backward induction stops once a step repeats the last bit for bit: the same
    numbers and policy as running every step, a longer cap gives the same numbers
    and repeats the last policy row, and caps before that point still differ."""
    world = load_world("four-rooms")
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == "d1->p")
    fast, fast_policy = solve(world, sub, 100, keep_policy=True)
    with monkeypatch.context() as m:  # no early stop: every one of the 100 steps
        m.setattr(np, "array_equal", lambda *_: False)
        full, full_policy = solve(world, sub, 100, keep_policy=True)
    assert (fast.success, fast.cost) == (full.success, full.cost)
    assert fast_policy is not None and full_policy is not None
    assert (fast_policy.actions == full_policy.actions).all()
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == "p->d3")
    short = [optimum(world, sub, cap) for cap in (8, 10, 12, 20)]
    assert [o.success for o in short] == sorted(o.success for o in short)
    assert len({o.success for o in short}) == 4 and short[-1].success < 1.0
    long, policy = solve(world, sub, 160, keep_policy=True)
    ref = optimum(world, sub, 100)
    assert (long.success, long.cost) == (ref.success, ref.cost) and ref.success == 1.0
    assert policy is not None
    last = np.flatnonzero((policy.actions[1:] != policy.actions[:-1]).any(axis=1))
    assert last.size and last[-1] + 1 < 100  # the policy stopped changing before 100
    assert (policy.actions[100:] == policy.actions[99]).all()


def test_obstacle_moves_match_the_core() -> None:
    """The model's obstacle step (all blockers built at once) is the core's: from a
    fixed placement of the two obstacles of the room with ``p``, with the agent on a
    cell next to one of them, inside the room or outside it, 20,000 core worlds
    step once and the next placements' frequencies match the model's row (every one
    observed has positive probability, each within 5 standard deviations), and each
    blocker's block equals the one built for that blocker alone."""
    from moprl.subtasks.optimal import _Room
    from moprl.world.core import WorldBatch

    world = load_world("four-rooms")
    n = 20_000
    core = WorldBatch(world, n, 0)
    core.reset(seed=7)
    room = int(world.room[1, 13])  # the room of p = (13, 1)
    slots = np.flatnonzero(world.obstacle_rooms == room)
    assert slots.size == 2
    ys, xs = np.nonzero((world.room == room) & world.free_cells)
    flat = (ys + 1) * core.pw + xs + 1
    model = _Room.build(core, flat, 2)
    obstacles = [core.flat((10, 2)), core.flat((11, 2))]  # side by side
    blockers = [core.flat((10, 3)), core.flat((12, 2)), core.flat((7, 3))]  # (7, 3): a door
    local = np.array([model.local[b] for b in blockers], dtype=np.int64)
    assert local[2] == -1 and (local[:2] >= 0).all()
    batched = model.transitions(local)
    start = int(model.code[model.local[obstacles[0]] * flat.size + model.local[obstacles[1]]])
    for b, (rows, cols, probs), alone in zip(blockers, batched, local, strict=True):
        (r1, c1, p1), = model.transitions(np.array([alone]))
        assert (rows == r1).all() and (cols == c1).all() and (probs == p1).all()
        row = np.zeros(model.place.shape[0])
        np.add.at(row, cols[rows == start], probs[rows == start])
        assert row.sum() == pytest.approx(1.0)
        core.agent[:] = b
        core.obstacles[:, slots[0]] = obstacles[0]
        core.obstacles[:, slots[1]] = obstacles[1]
        core.move_obstacles()
        after = model.code[model.local[core.obstacles[:, slots[0]]] * flat.size
                           + model.local[core.obstacles[:, slots[1]]]]
        seen = np.bincount(after, minlength=row.size) / n
        assert (row[seen > 0] > 0).all()
        sd = np.sqrt(row * (1 - row) / n)
        assert (np.abs(seen - row) <= 5 * sd + 1e-12).all()
        assert np.count_nonzero(row) >= 4  # a real spread of outcomes, not a fixed move


def test_obstacle_moves_in_chunks_are_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """Building the moves a few blockers at a time (bounded memory for large rooms)
    gives the same optimum and policy, bit for bit."""
    import moprl.subtasks.optimal as optimal

    world = load_world("four-rooms")
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == "d3->p")
    whole, whole_policy = solve(world, sub, 30, keep_policy=True)
    monkeypatch.setattr(optimal, "_ROWS", 3000)  # two or three blockers per chunk
    parts, parts_policy = solve(world, sub, 30, keep_policy=True)
    assert (whole.success, whole.cost) == (parts.success, parts.cost)
    assert whole_policy is not None and parts_policy is not None
    assert (whole_policy.actions == parts_policy.actions).all()
