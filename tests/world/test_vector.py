"""Gymnasium as shipped: ids with a goal (is_success), the subtask env with start/goal
kwargs, the WorldBatch vector env against N single envs, observations SB3 accepts."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import moprl  # noqa: F401  (registers the ids)
from moprl.world import CellCode
from moprl.world.vector import GridWorldVectorEnv

WORLDS = ["FourRooms", "NineRooms", "LShape"]


@pytest.mark.parametrize("world", WORLDS)
def test_goal_ids_pass_check_env_and_report_success(world: str) -> None:
    env = gym.make(f"moprl/{world}-Goal-v0")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=0)
    assert info["is_success"] is False
    assert (obs == CellCode.GOAL).sum() >= 1           # the goal is visible
    goal = env.unwrapped.goal
    # walk the agent to the goal along a shortest path (obstacles may collide: retry)
    from moprl.world.env import goal_cells
    from moprl.world.paths import distances_to

    w = env.unwrapped.world
    dist = distances_to(w, goal_cells(w, goal)[1])
    successes = 0
    for seed in range(20):
        env.reset(seed=seed)
        for _ in range(200):
            x, y = env.unwrapped.batch.agent_xy[0]
            moves = [(0, (x, y - 1)), (1, (x + 1, y)), (2, (x, y + 1)), (3, (x - 1, y))]
            action = min(moves, key=lambda m: dist[m[1][1], m[1][0]]
                         if dist[m[1][1], m[1][0]] >= 0 else 10**9)[0]
            _, reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        if info["is_success"]:
            successes += 1
            assert reward == 1.0 and terminated and goal in info["letter"]
        else:
            assert not (terminated and not info["collision"])
    assert successes >= 3                                # and the others collided


def _rollout(env: gym.vector.VectorEnv, seed: int | list[int], steps: int,
             ) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(7)
    obs, info = env.reset(seed=seed)
    out = [(obs, info["is_success"])]
    for _ in range(steps):
        o, r, term, trunc, info = env.step(rng.integers(0, 4, env.num_envs))
        out.append((o, r, term, trunc, info["is_success"], info["collision"]))
    return out


@pytest.mark.parametrize(("world", "kwargs"), [
    ("FourRooms-Goal", {}), ("NineRooms-Goal", {"max_steps": 60}), ("LShape", {}),
    ("FourRooms-Goal", {"obs_layout": "channel", "max_steps": 40}),
])
def test_vector_entry_point_steps_like_n_single_envs(world: str, kwargs: dict) -> None:
    """make_vec(..., "vector_entrypoint") gives the WorldBatch env, and it returns exactly
    what the sync vector env of N single envs returns (observations, rewards,
    terminations, truncations, success) for the same seed, across autoresets."""
    n = 6
    vec = gym.make_vec(f"moprl/{world}-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       **kwargs)
    assert isinstance(vec, GridWorldVectorEnv)
    sync = gym.make_vec(f"moprl/{world}-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    assert vec.single_observation_space == sync.single_observation_space
    a, b = _rollout(vec, 11, 400), _rollout(sync, 11, 400)
    ends = 0
    for t, (x, y) in enumerate(zip(a, b, strict=True)):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v, err_msg=f"step {t}")
        if len(x) > 2:
            ends += int(x[2].sum() + x[3].sum())
    assert ends >= 6                                     # autoresets were exercised


def test_vector_seed_list_and_start_option() -> None:
    vec = GridWorldVectorEnv(3, "four-rooms", goal="g")
    sync = gym.make_vec("moprl/FourRooms-Goal-v0", num_envs=3, vectorization_mode="sync")
    a, b = _rollout(vec, [5, 9, 2], 50), _rollout(sync, [5, 9, 2], 50)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)
    _, info = vec.reset(seed=0, options={"start": (13, 1)})
    assert (info["agent"] == [13, 1]).all()
    with pytest.raises(ValueError, match="seeds for 3"):
        vec.reset(seed=[1, 2])


def test_subtask_env_from_start_and_goal_kwargs() -> None:
    env = gym.make("moprl/FourRooms-Subtask-v0", start=(1, 1), goal=(7, 3))
    check_env(env.unwrapped)
    sub = env.unwrapped.batch.subtask
    assert (tuple(sub.start), tuple(sub.goal)) == ((1, 1), (7, 3))
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and info == {"is_success": False}
    first = gym.make("moprl/NineRooms-Subtask-v0").unwrapped.batch.subtask
    assert first.name
    with pytest.raises(ValueError, match="no subtask of world 'four-rooms' goes from"):
        gym.make("moprl/FourRooms-Subtask-v0", start=(1, 1), goal=(13, 13))
    with pytest.raises(ValueError, match="both start and goal"):
        gym.make("moprl/FourRooms-Subtask-v0", start=(1, 1))


def test_flat_observation_passes_sb3_checker_without_warnings() -> None:
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("moprl/FourRooms-Goal-v0", obs_layout="flat")
    assert env.observation_space.shape == (15 * 15,)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3.check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    grid, _ = gym.make("moprl/FourRooms-Goal-v0").reset(seed=4)
    flat, _ = env.reset(seed=4)
    np.testing.assert_array_equal(flat, grid.ravel())
