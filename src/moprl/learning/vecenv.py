"""A stable-baselines3 VecEnv over :class:`~moprl.subtasks.env.SubtaskBatch`.

All sub-environments of the VecEnv are the N episodes of one batched world core:
one numpy step advances them all. Finished episodes reset at once (SB3's
convention): the returned observation is the new episode's first, the final one
is in ``infos[i]["terminal_observation"]``, and ``infos[i]["TimeLimit.truncated"]``
marks truncations. ``infos[i]["is_success"]`` is set at the end of an episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from moprl.defaults import SUBTASK_STEPS
from moprl.subtasks.env import NUM_CODES, THESIS_REWARDS, Rewards, SubtaskBatch
from moprl.subtasks.spec import Subtask
from moprl.world.spec import Cell, World


class BatchVecEnv(VecEnv):
    """SB3 VecEnv plumbing over a batch of episodes stepped together.

    Subclasses give ``observe()``, ``reset_batch(mask | None)`` and
    ``step_batch(actions) -> (reward, done, truncated, success)``; this class
    auto-resets finished episodes with SB3's info conventions and counts
    finished and successful episodes (``episodes_done``, ``episode_successes``).

    :param n_envs: number of parallel episodes.
    :param observation_space: the space of one observation.
    :param action_space: the space of one action (default: the grid's four moves).
    """

    def __init__(self, n_envs: int, observation_space: spaces.Space[Any],
                 action_space: spaces.Space[Any] | None = None) -> None:
        self.render_mode = None
        super().__init__(n_envs, observation_space, action_space or spaces.Discrete(4))
        self._actions: NDArray[Any] = np.zeros(n_envs, dtype=np.int64)
        self.episode_successes = 0
        self.episodes_done = 0

    def observe(self) -> NDArray[Any]:
        raise NotImplementedError

    def reset_batch(self, mask: NDArray[np.bool_] | None) -> None:
        raise NotImplementedError

    def step_batch(self, actions: NDArray[np.int64],
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.bool_]]:
        raise NotImplementedError

    def reset(self) -> VecEnvObs:
        self.reset_batch(None)
        return self.observe()

    def step_async(self, actions: NDArray[Any]) -> None:
        if isinstance(self.action_space, spaces.Box):
            self._actions = np.asarray(actions, dtype=np.float32).reshape(
                self.num_envs, *self.action_space.shape)
        else:
            self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        reward, done, truncated, success = self.step_batch(self._actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            terminal = self.observe()
            for i in np.flatnonzero(done).tolist():
                infos[i] = {"terminal_observation": terminal[i],
                            "TimeLimit.truncated": bool(truncated[i]),
                            "is_success": bool(success[i])}
            self.episodes_done += int(done.sum())
            self.episode_successes += int(success.sum())
            self.reset_batch(done)
        return self.observe(), reward.astype(np.float32), done.copy(), infos

    def close(self) -> None:
        return None

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        fn = getattr(self, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        return [seed for _ in range(self.num_envs)]

    def get_images(self) -> Sequence[NDArray[Any] | None]:
        return [None for _ in range(self.num_envs)]


class SubtaskVecEnv(BatchVecEnv):
    """``n_envs`` episodes of one subtask, stepped together.

    :param world: the world.
    :param subtask: the subtask.
    :param n_envs: number of parallel episodes.
    :param seed: seed of the episodes' randomness.
    :param max_steps: truncation cap (default 100).
    :param rewards: reward of each event (thesis defaults).
    :param avoid: cells that end an episode as a failure.
    """

    def __init__(self, world: World, subtask: Subtask, n_envs: int, seed: int | None = None,
                 max_steps: int = SUBTASK_STEPS, rewards: Rewards = THESIS_REWARDS,
                 avoid: frozenset[Cell] = frozenset()) -> None:
        self.batch = SubtaskBatch(world, subtask, n_envs, seed=seed, max_steps=max_steps,
                                  rewards=rewards, avoid=avoid)
        h, w = self.batch.shape
        super().__init__(n_envs, spaces.Box(0, NUM_CODES - 1, (h, w), dtype=np.uint8))

    def observe(self) -> NDArray[Any]:
        return self.batch.observe()

    def reset_batch(self, mask: NDArray[np.bool_] | None) -> None:
        self.batch.reset(indices=mask)

    def step_batch(self, actions: NDArray[np.int64],
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.bool_]]:
        res = self.batch.step(actions)
        return res.reward, res.done, res.truncated, res.reached

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is not None:
            self.batch.core.reseed(seed)
        return [seed for _ in range(self.num_envs)]
