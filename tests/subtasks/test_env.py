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
    core._py_free_nbrs = [() for _ in core._py_free_nbrs]  # obstacles frozen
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
    # from start go to d1 (7, 3) then step right out of the 8 x 8 area of r1
    out = _scripted("start->d2", [1] * 6 + [2, 2, 1, 1])
    assert out[-1][0] == -1.0 and out[-1][3]["left_area"] and out[-1][1]
    assert len(out) == 10  # ends the moment it leaves


def test_truncation() -> None:
    out = _scripted("start->d1", [0] * 10, max_steps=5)
    assert len(out) == 5 and out[-1][2] and not out[-1][1]


def test_check_env() -> None:
    from gymnasium.utils.env_checker import check_env

    world, sub = _sub("d1->p")
    check_env(SubtaskEnv(world, sub))  # type: ignore[arg-type]
