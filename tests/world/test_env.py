"""The Gymnasium view: registration, check_env, agreement with the batched core."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from moprl.world import CellCode, WorldBatch, load_world
from moprl.world.env import GridWorldEnv


@pytest.mark.parametrize("env_id", ["moprl/FourRooms-v0", "moprl/NineRooms-v0",
                                    "moprl/LShape-v0"])
def test_check_env(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    assert (obs == CellCode.AGENT).sum() == 1
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3


def test_import_moprl_alone_registers_without_torch() -> None:
    """``import moprl`` registers every id, as ``import minigrid`` does, without
    importing torch or the env module (which loads when an env is made)."""
    import subprocess
    import sys

    code = ("import sys, gymnasium, moprl\n"
            "ids = [i for i in gymnasium.registry if i.startswith('moprl/')]\n"
            "heavy = [m for m in ('torch', 'moprl.world.env') if m in sys.modules]\n"
            "env = gymnasium.make('moprl/LShape-v0')\n"
            "print(sorted(ids), heavy, type(env.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    ids = [f"'moprl/{w}{kind}-v0'" for w in ("FourRooms", "LShape", "NineRooms")
           for kind in ("", "-Goal", "-Subtask")]
    assert out == f"[{', '.join(sorted(ids))}] [] GridWorldEnv"


def test_from_toml_file(tmp_path: object) -> None:
    import pathlib

    path = pathlib.Path(str(tmp_path)) / "w.toml"
    path.write_text(load_world("l-shape").to_toml())
    env = GridWorldEnv(str(path), render_mode="ansi")
    env.reset(seed=3)
    text = env.render()
    assert "A" in text and text.count("o") == 3


def test_env_matches_batched_core() -> None:
    w = load_world("four-rooms")
    env = GridWorldEnv(w)
    batch = WorldBatch(w, 3)
    batch.reset(seed=[5, 6, 7])
    env.reset(seed=6)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = int(rng.integers(0, 4))
        _, _, term, trunc, info = env.step(a)
        collided = batch.step(np.array([0, a, 0]))
        np.testing.assert_array_equal(env.batch.obstacles[0], batch.obstacles[1])
        assert env.batch.agent[0] == batch.agent[1]
        assert info["collision"] == bool(collided[1])
        if term or trunc:
            break


def test_goal_reward_and_truncation() -> None:
    env = GridWorldEnv("four-rooms", goal="d1", max_steps=50)
    env.reset(seed=0)
    core = env.batch
    # park the obstacles in room r4 and freeze them: the walk below is then exact
    parked = [core.flat(c) for c in ((12, 12), (12, 13), (11, 13), (10, 13), (9, 13))]
    core.obstacles[0] = parked[: core.k]
    core._python_tables()
    core._py_free_nbrs = [() for _ in core._py_free_nbrs or []]
    # down 2, then right 6 to (7, 3) = d1: seven steps without reward, the goal +1
    rewards, term = [], False
    for a in [2, 2] + [1] * 6:
        _, r, term, trunc, info = env.step(a)
        rewards.append(float(r))
        if term or trunc:
            break
    assert term and not trunc and not info["collision"]
    assert info["letter"] == ["d1"] and rewards == [0.0] * 7 + [1.0]
    env2 = GridWorldEnv("four-rooms", max_steps=5)
    env2.reset(seed=1)
    outs = [env2.step(0) for _ in range(5)]  # bump the wall: no collision possible at (1,1)
    assert [o[3] for o in outs] == [False] * 4 + [True]


def test_same_seed_same_episode() -> None:
    def roll(seed: int) -> list[int]:
        env = GridWorldEnv("nine-rooms")
        env.reset(seed=seed)
        out = []
        for a in [1, 2] * 20:
            env.step(a)
            out.extend(env.batch.obstacles[0].tolist())
        env.reset()  # a second episode continues the stream, does not repeat it
        out.extend(env.batch.obstacles[0].tolist())
        return out

    assert roll(3) == roll(3)
    assert roll(3) != roll(4)


def test_second_episode_differs() -> None:
    env = GridWorldEnv("nine-rooms")
    env.reset(seed=9)
    first = env.batch.obstacles[0].copy()
    env.reset()
    assert not np.array_equal(first, env.batch.obstacles[0])


def test_make_with_module_prefix() -> None:
    env = gym.make("moprl.world:moprl/LShape-v0")
    _, info = env.reset(seed=0)
    assert info["letter"] == ["r1", "start"]
