"""Batched dynamics: the thesis's rules as properties over many random steps."""

from __future__ import annotations

import numpy as np
import pytest

from moprl.world import WorldBatch, load_world


@pytest.fixture(scope="module", params=["four-rooms", "nine-rooms", "l-shape"])
def world_name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def test_rules_hold_over_random_steps(world_name: str) -> None:
    w = load_world(world_name)
    n = 32
    b = WorldBatch(w, n, seed=7)
    b.reset()
    rng = np.random.default_rng(3)
    room_of_obstacle = w.obstacle_rooms
    free = np.zeros((w.height + 2) * (w.width + 2), dtype=bool)
    free[[b.flat((x, y)) for y in range(w.height) for x in range(w.width)
          if w.free_cells[y, x]]] = True
    for _ in range(400):
        before_agent = b.agent.copy()
        actions = rng.integers(0, 4, n)
        b.move_obstacles()
        obs = b.obstacles.copy()
        # obstacles: on free cells of their own room, distinct, never on the agent
        assert free[obs].all()
        oxy = b.xy(obs)
        assert (w.room[oxy[..., 1], oxy[..., 0]] == room_of_obstacle[None, :]).all()
        srt = np.sort(obs, axis=1)
        assert not (srt[:, 1:] == srt[:, :-1]).any()
        assert not (obs == before_agent[:, None]).any()
        target = before_agent + b.offsets[actions]
        blocked = ~b.is_open(target)
        collided = b.move_agents(actions)
        expect_collision = ~blocked & (target[:, None] == obs).any(axis=1)
        np.testing.assert_array_equal(collided, expect_collision)
        np.testing.assert_array_equal(b.agent[collided | blocked], before_agent[collided | blocked])
        np.testing.assert_array_equal(b.agent[~collided & ~blocked], target[~collided & ~blocked])
        if collided.any():
            b.reset(indices=collided)


def test_obstacle_steps_are_single_moves_and_uniform() -> None:
    w = load_world("four-rooms")
    b = WorldBatch(w, 4000, seed=1)
    b.reset()
    before = b.xy(b.obstacles)
    b.move_obstacles()
    after = b.xy(b.obstacles)
    manhattan = np.abs(after - before).sum(axis=-1)
    # forced moves: one cell unless boxed in (impossible at spawn with 5 obstacles)
    assert set(np.unique(manhattan)) <= {0, 1}
    assert (manhattan == 1).mean() > 0.99
    # the r1 obstacle from a cell with 4 free neighbours picks each direction ~1/4
    d = (after - before)[:, 0]
    inner = (before[:, 0, 0] >= 2) & (before[:, 0, 0] <= 5) & (before[:, 0, 1] >= 2) & \
        (before[:, 0, 1] <= 5)
    moves = {tuple(v) for v in d[inner]}
    assert moves == {(0, -1), (1, 0), (0, 1), (-1, 0)}
    counts = [np.mean([tuple(v) == m for v in d[inner]]) for m in sorted(moves)]
    assert all(0.2 < c < 0.3 for c in counts)


def test_spawn_is_uniform_over_free_cells() -> None:
    w = load_world("l-shape")
    b = WorldBatch(w, 20000, seed=5)
    b.reset()
    xy = b.xy(b.obstacles[:, 2])  # the r3 obstacle
    cells = {tuple(c) for c in xy}
    free_r3 = {c for c in w.room_cells("r3") if not w.cell_labels(c)}
    assert cells == free_r3
    _, counts = np.unique(xy[:, 0] * 100 + xy[:, 1], return_counts=True)
    assert counts.min() > 0.6 * counts.mean()


def test_same_seed_same_trajectory() -> None:
    w = load_world("nine-rooms")
    runs = []
    for _ in range(2):
        b = WorldBatch(w, 8, seed=42)
        b.reset()
        rng = np.random.default_rng(0)
        trace = []
        for _ in range(50):
            b.step(rng.integers(0, 4, 8))
            trace.append(b.obstacles.copy())
        runs.append(np.stack(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    b = WorldBatch(w, 8, seed=43)
    b.reset()
    assert not np.array_equal(b.obstacles, runs[0][0])


def test_world_independent_of_batch() -> None:
    w = load_world("four-rooms")
    big = WorldBatch(w, 5)
    big.reset(seed=[10, 11, 12, 13, 14])
    one = WorldBatch(w, 1)
    one.reset(seed=[12])
    np.testing.assert_array_equal(big.obstacles[2], one.obstacles[0])
    acts = np.random.default_rng(1).integers(0, 4, (30, 5))
    for a in acts:
        big.step(a)
        one.step(a[2:3])
        np.testing.assert_array_equal(big.obstacles[2], one.obstacles[0])
        assert big.agent[2] == one.agent[0]


def test_inactive_worlds_do_not_change() -> None:
    w = load_world("four-rooms")
    b = WorldBatch(w, 4, seed=0)
    b.reset()
    frozen = b.obstacles[1].copy(), b.agent[1]
    active = np.array([True, False, True, True])
    for _ in range(20):
        b.step(np.ones(4, dtype=np.int64), active=active)
    assert (b.obstacles[1] == frozen[0]).all() and b.agent[1] == frozen[1]
    assert b.steps[1] == 0 and b.steps[0] == 20


def test_collision_scripted() -> None:
    """An agent told to walk into an obstacle collides and does not move."""
    w = load_world("four-rooms")
    b = WorldBatch(w, 1, seed=0)
    b.reset()
    # place the r1 obstacle right of the agent and box it in conceptually: we
    # move only the agent (no obstacle step) to test the collision rule itself.
    b.obstacles[0, 0] = b.flat((2, 1))
    collided = b.move_agents(np.array([1]))
    assert collided[0] and tuple(b.agent_xy[0]) == (1, 1)
    collided = b.move_agents(np.array([0]))  # wall above: stays, no collision
    assert not collided[0] and tuple(b.agent_xy[0]) == (1, 1)
    collided = b.move_agents(np.array([2]))
    assert not collided[0] and tuple(b.agent_xy[0]) == (1, 2)


def test_bad_actions() -> None:
    b = WorldBatch(load_world("four-rooms"), 2, seed=0)
    b.reset()
    with pytest.raises(ValueError):
        b.step([0, 4])
    with pytest.raises(ValueError):
        b.step([0])


CORRIDOR = '''
name = "corridor"
grid = """
#######
#S....#
#######
"""
[symbols]
S = { labels = ["start"] }
[obstacles]
r1 = 1
'''


@pytest.mark.parametrize("batched", [True, False])
def test_obstacles_move_before_the_agent(batched: bool) -> None:
    """The agent at (3, 1) steps right onto (4, 1); the obstacle at (5, 1) has only
    (4, 1) to go to. Obstacles first: it moves there, the agent runs into it (a
    collision). Were the agent first, it would block the cell and nothing happen."""
    from moprl.world import loads_world

    w = loads_world(CORRIDOR)
    b = WorldBatch(w, 1, seed=0)
    b.reset()
    b.agent[0] = b.flat((3, 1))
    b.obstacles[0, 0] = b.flat((5, 1))
    collided = bool(b.step(np.array([1]))[0]) if batched else bool(b.step_one(0, 1))
    assert collided
    assert int(b.obstacles[0, 0]) == b.flat((4, 1))
    # the other way round: the agent steps away, the obstacle follows into (4, 1)
    b.reset()
    b.agent[0] = b.flat((3, 1))
    b.obstacles[0, 0] = b.flat((5, 1))
    collided = bool(b.step(np.array([3]))[0]) if batched else bool(b.step_one(0, 3))
    assert not collided and int(b.agent[0]) == b.flat((2, 1))


@pytest.mark.parametrize("world_name", ["four-rooms", "nine-rooms", "generated"])
def test_a_batch_of_some_rooms_moves_them_as_the_full_batch(world_name: str) -> None:
    """Obstacles of the kept rooms spawn and move exactly as in the batch of every
    obstacle (keyed by their index among all; counters advance by the total), in the
    batched step and in ``step_one``, for any subset of rooms."""
    from moprl.world.generate import generated_world

    world = (generated_world(3, 3, obstacles=2, seed=4) if world_name == "generated"
             else load_world(world_name))
    rng = np.random.default_rng(5)
    starts = [world.start, *world.doors]
    for trial in range(6):
        rooms = sorted(int(r) for r in rng.choice(world.num_rooms, rng.integers(1, 4),
                                                   replace=False))
        full = WorldBatch(world, 24, seed=trial)
        part = WorldBatch(world, 24, seed=trial, rooms=rooms)
        kept = np.isin(np.asarray(world.obstacle_rooms), rooms)
        assert part.k == int(kept.sum())
        cells = np.array([starts[int(i)] for i in rng.integers(0, len(starts), 24)])
        full.reset(start=cells)
        part.reset(start=cells)
        assert (part.obstacles == full.obstacles[:, kept]).all()
        for _ in range(40):
            acts = rng.integers(0, 4, 24)
            active = rng.random(24) < 0.8
            full.step(acts, active)
            part.move_obstacles(active)
            part.agent = full.agent.copy()
            assert (part.obstacles == full.obstacles[:, kept]).all()
        for _ in range(10):
            a = int(rng.integers(0, 4))
            full.step_one(3, a)
            part.move_obstacles(np.arange(24) == 3)
            part.agent = full.agent.copy()
            assert (part.obstacles == full.obstacles[:, kept]).all()
        one = WorldBatch(world, 24, seed=trial, rooms=rooms)
        many = WorldBatch(world, 24, seed=trial, rooms=rooms)
        one.reset(start=cells)
        many.reset(start=cells)
        for _ in range(10):  # step_one of a restricted batch equals its batched step
            a = int(rng.integers(0, 4))
            hit = one.step_one(5, a)
            assert hit == bool(many.step(np.full(24, a), np.arange(24) == 5)[5])
            assert (one.obstacles[5] == many.obstacles[5]).all()
            assert one.agent[5] == many.agent[5]


def test_an_agent_on_a_free_cell_spawns_every_room_correctly() -> None:
    """A start on a free cell of a room with obstacles (a subtask file may start
    mid-room): the spawn never fails and never takes the agent's cell, and the next
    room's obstacles stay uniform over its free cells (the agent's sort key once
    spilled into the next room's band: "room r2 has no free cell left")."""
    world = load_world("four-rooms")
    batch = WorldBatch(world, 20_000, seed=1)
    batch.reset(start=(3, 3))  # a free cell of r1
    assert not (batch.obstacles == batch.agent[:, None]).any()
    r2 = [j for j, r in enumerate(world.obstacle_rooms.tolist()) if world.room_labels[r] == "r2"]
    cells = np.concatenate([batch.obstacles[:, j] for j in r2])
    ys, xs = np.nonzero((world.room == world.room_labels.index("r2")) & world.free_cells)
    free = (ys + 1) * batch.pw + xs + 1
    counts = np.array([np.count_nonzero(cells == c) for c in free])
    assert counts.sum() == cells.size  # only r2's free cells
    expected = cells.size / free.size
    assert (np.abs(counts - expected) < 5 * np.sqrt(expected)).all()
