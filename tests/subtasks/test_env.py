"""Subtask episodes: observation crops, rewards and termination."""

from __future__ import annotations

import numpy as np

from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskBatch, SubtaskEnv
from moprl.subtasks.spec import Subtask
from moprl.world import CellCode, load_world


def _sub(name: str) -> tuple[object, Subtask]:
    world = load_world("four-rooms")
    return world, next(s for s in generate(world) if s.name == name)


def test_goal_marker_in_local_coordinates() -> None:
    world, sub = _sub("d3->g")  # area (7, 7, 8, 8), goal (13, 13)
    batch = SubtaskBatch(world, sub, 4, seed=0)  # type: ignore[arg-type]
    batch.reset()
    obs = batch.observe()
    assert obs.shape == (4, 8, 8)
    ys, xs = np.nonzero(obs[0] == CellCode.GOAL)
    assert (int(xs[0]), int(ys[0])) == (13 - 7, 13 - 7)
    ys, xs = np.nonzero(obs[0] == CellCode.AGENT)
    assert (int(xs[0]), int(ys[0])) == (10 - 7, 7 - 7)  # d3 at (10, 7)
    assert obs[0][0, 0] == CellCode.WALL


def test_obstacles_outside_area_invisible() -> None:
    world, sub = _sub("start->d1")  # room r1 has 1 obstacle; 4 more elsewhere
    batch = SubtaskBatch(world, sub, 200, seed=3)  # type: ignore[arg-type]
    batch.reset()
    obs = batch.observe()
    visible = (obs == CellCode.OBSTACLE).sum(axis=(1, 2))
    assert visible.max() == 1  # only the r1 obstacle can be seen
    assert visible.min() == 1


def _scripted(sub_name: str, actions: list[int], place: dict[int, tuple[int, int]] | None = None,
              max_steps: int = 100) -> list[tuple[float, bool, bool, dict[str, bool]]]:
    world, sub = _sub(sub_name)
    env = SubtaskEnv(world, sub, max_steps=max_steps)  # type: ignore[arg-type]
    env.reset(seed=0)
    core = env.batch.core
    # park every obstacle far away so that scripted paths are deterministic
    core.obstacles[0] = core.flat((13, 13 - 1))
    parked = [core.flat(c) for c in ((12, 12), (12, 13), (11, 13), (10, 13), (9, 13))]
    core.obstacles[0] = parked[: core.k]
    core._python_tables()
    core._py_free_nbrs = [() for _ in core._py_free_nbrs or []]  # obstacles frozen
    for j, cell in (place or {}).items():
        core.obstacles[0, j] = core.flat(cell)
    out = []
    for a in actions:
        _, r, term, trunc, info = env.step(a)
        out.append((float(r), term, trunc, info))
        if term or trunc:
            break
    return out


def test_reward_goal() -> None:
    out = _scripted("start->d1", [1] * 5 + [2, 2, 1])
    assert [o[0] for o in out] == [-0.03] * 7 + [1.0]
    assert out[-1][1] and out[-1][3]["is_success"]


def test_reward_wall_bump_is_a_step() -> None:
    out = _scripted("start->d1", [0, 3, 1])
    assert [o[0] for o in out] == [-0.03] * 3 and not any(o[1] for o in out)


def test_reward_collision() -> None:
    out = _scripted("start->d1", [1, 1], place={0: (3, 1)})
    assert out[-1][0] == -1.0 and out[-1][1] and out[-1][3]["collision"]
    assert len(out) == 2


def test_reward_leave_area() -> None:
    # from d1 (7, 3) step right out of the 8 x 8 area of r1
    out = _scripted("d1->d2", [1, 1])
    assert out[-1][0] == -1.0 and out[-1][3]["left_area"] and out[-1][1]
    assert len(out) == 1  # ends the moment it leaves


def test_stepping_onto_another_waypoint_is_leaving() -> None:
    """d1 (7, 3) is r1's other door for start->d2: excluded from its area."""
    world, sub = _sub("start->d2")
    assert sub.exclude == {(7, 3)}
    out = _scripted("start->d2", [1] * 6 + [2, 2, 1, 1])
    assert out[-1][0] == -1.0 and out[-1][3]["left_area"] and out[-1][1]
    assert not out[-1][3]["is_success"]
    assert len(out) == 9  # (6, 3) -> (7, 3), the door, ends it
    # the crop marks it, and the same walk is fine for start->d1 (its goal)
    batch = SubtaskBatch(world, sub, 1, seed=0)  # type: ignore[arg-type]
    batch.reset()
    assert batch.observe()[0][3, 7] == CellCode.OUTSIDE
    assert _scripted("start->d1", [1] * 6 + [2, 2, 1])[-1][3]["is_success"]


def test_truncation() -> None:
    out = _scripted("start->d1", [0] * 10, max_steps=5)
    assert len(out) == 5 and out[-1][2] and not out[-1][1]


def test_check_env() -> None:
    from gymnasium.utils.env_checker import check_env

    world, sub = _sub("d1->p")
    check_env(SubtaskEnv(world, sub))  # type: ignore[arg-type]


def test_shaping_keeps_terminals_and_telescopes() -> None:
    """Potential-based shaping: the same episodes end at the same steps with and
    without it, the shaping is -phi(s) (phi after a terminal transition is 0) on
    terminal steps, and over a terminated episode its discounted sum is exactly the
    start's distance to the goal, whatever the policy did (so it cannot change which
    policy is optimal)."""
    import dataclasses

    from moprl.subtasks.env import THESIS_REWARDS, Rewards, SubtaskBatch

    world = load_world("four-rooms")
    sub = next(s for s in generate(world) if s.name == "p->d3")
    gamma = 0.9
    only_shaping = Rewards(goal=0.0, collision=0.0, leave=0.0, step=0.0, shaping=1.0,
                           gamma=gamma)
    plain = SubtaskBatch(world, sub, 64, seed=5, rewards=THESIS_REWARDS)
    shaped = SubtaskBatch(world, sub, 64, seed=5, rewards=only_shaping)
    with_events = SubtaskBatch(world, sub, 64, seed=5,
                               rewards=dataclasses.replace(THESIS_REWARDS, shaping=1.0,
                                                           gamma=gamma))
    for b in (plain, shaped, with_events):
        b.reset()
    rng = np.random.default_rng(0)
    active = np.ones(64, dtype=bool)
    total = np.zeros(64)
    terminated = np.zeros(64, dtype=bool)
    t = 0
    start_distance = -shaped.potential[shaped.core.agent[0]]
    assert start_distance == 9  # (13,1) -> (10,7): obstacle-free steps inside r2
    while active.any() and t < 100:
        actions = rng.integers(0, 4, 64)
        r0 = plain.step(actions, active)
        before = shaped.core.agent.copy()
        r1 = shaped.step(actions, active)
        r2 = with_events.step(actions, active)
        assert np.array_equal(r0.done, r1.done) and np.array_equal(r0.reached, r1.reached)
        # events keep their rewards; the shaping is added on top
        np.testing.assert_allclose(r2.reward, r0.reward + r1.reward)
        ended = r1.terminated & active
        np.testing.assert_allclose(r1.reward[ended], -shaped.potential[before[ended]])
        total[active] += gamma ** t * r1.reward[active]
        terminated |= ended
        active &= ~r1.done
        t += 1
    assert terminated.sum() > 30  # truncated episodes (not terminal) are left out
    np.testing.assert_allclose(total[terminated], start_distance)


def test_goal_distances_stay_inside_the_area() -> None:
    from moprl.subtasks.env import SubtaskBatch

    world = load_world("four-rooms")
    sub = next(s for s in generate(world) if s.name == "d1->d2")
    b = SubtaskBatch(world, sub, 1, seed=0)
    assert -b.potential[b.core.flat((7, 3))] == 8  # d1 -> d2 through r1 only
    assert -b.potential[b.core.flat((3, 7))] == 0


def test_default_rewards_never_reward_a_failure() -> None:
    """Leaving from d1 at 8 steps from d2: the pure potential form would give
    -1 + 0.3 * 8 = +1.4; the default learner's rewards give exactly -1, and the goal
    step keeps its shaping."""
    import dataclasses

    from moprl.subtasks.env import DEFAULT_REWARDS

    world, sub = _sub("d1->d2")
    for rewards, expected in ((DEFAULT_REWARDS, -1.0),
                              (dataclasses.replace(DEFAULT_REWARDS, failure_shaping=True),
                               -1.0 + 0.3 * 8)):
        batch = SubtaskBatch(world, sub, 1, seed=0, rewards=rewards)  # type: ignore[arg-type]
        batch.reset()
        assert -batch.potential[batch.core.agent[0]] == 8
        res = batch.step(np.array([1]))  # right: out of the area
        assert res.left[0] and res.reward[0] == np.float64(expected)
    # the goal step: +1 plus shaping 0.3 * (0 - phi(previous cell)) = 1 + 0.3 * 1
    world, sub = _sub("start->d1")
    out = []
    batch = SubtaskBatch(world, sub, 1, seed=0, rewards=DEFAULT_REWARDS)  # type: ignore[arg-type]
    batch.reset()
    core = batch.core
    core.obstacles[0] = [core.flat((3, 6))]  # parked far from the path, frozen
    core._python_tables()
    core._py_free_nbrs = [() for _ in core._py_free_nbrs or []]
    for a in [1] * 5 + [2, 2, 1]:
        out.append(batch.step(np.array([a])))
    assert out[-1].reached[0] and abs(out[-1].reward[0] - 1.3) < 1e-12
