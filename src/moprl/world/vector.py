"""N grid worlds as one Gymnasium vector environment, stepped by :class:`WorldBatch`.

``gymnasium.make_vec("moprl/FourRooms-Goal-v0", num_envs=64,
vectorization_mode="vector_entrypoint")`` gives a :class:`GridWorldVectorEnv`: the same
rules, rewards, termination and observations as ``num_envs`` copies of
:class:`~moprl.world.env.GridWorldEnv` in a :class:`gymnasium.vector.SyncVectorEnv`
(the same numbers for the same seeds), with every step one numpy call over all worlds
instead of a Python loop over environments.

- **Seeding**: ``reset(seed=s)`` seeds world ``i`` with ``s + i`` (a list gives one seed
  per world), as the sync vector env does; each world then draws its later episodes
  from its own generator.
- **Autoreset**: Gymnasium's default ``NEXT_STEP`` mode: the step after a world's
  episode ended resets that world (its action is ignored; reward 0, not terminated,
  not truncated) and returns its first observation.
- **info**: ``is_success`` and ``collision`` (bool arrays) and ``agent`` (``(N, 2)``
  cells), each with its ``_name`` mask, as the sync vector env merges them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from moprl.defaults import CONTROLLER_STEPS
from moprl.world.core import CellCode, WorldBatch, key_from_generator
from moprl.world.spec import World, load_world

__all__ = ["GridWorldVectorEnv"]


class GridWorldVectorEnv(VectorEnv[NDArray[np.uint8], NDArray[np.int64], NDArray[Any]]):
    """``num_envs`` grid worlds with moving obstacles, stepped together.

    :param num_envs: number of worlds.
    :param world: a :class:`World`, a built-in world name or a TOML path.
    :param max_steps: truncation cap in steps per episode.
    :param goal: optional label whose cells end an episode with ``goal_reward``
        (``is_success``).
    :param goal_reward: reward for reaching ``goal``.
    :param collision_reward: reward for colliding with an obstacle.
    :param step_reward: reward of every other step.
    :param obs_layout: ``"grid"`` (``(N, H, W)``), ``"channel"`` (``(N, 1, H, W)``) or
        ``"flat"`` (``(N, H * W)``), as :class:`~moprl.world.env.GridWorldEnv`'s.
    :param max_episode_steps: accepted for ``make_vec`` compatibility (a registered
        cap); overrides ``max_steps`` when given.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, world: World | str | Path = "four-rooms",
                 max_steps: int = CONTROLLER_STEPS, goal: str | None = None,
                 goal_reward: float = 1.0, collision_reward: float = -1.0,
                 step_reward: float = 0.0, obs_layout: str = "grid",
                 max_episode_steps: int | None = None, render_mode: str | None = None) -> None:
        from moprl.world.env import OBS_LAYOUTS, goal_cells

        if num_envs < 1:
            raise ValueError("num_envs must be >= 1")
        if obs_layout not in OBS_LAYOUTS:
            raise ValueError(f"obs_layout must be one of {OBS_LAYOUTS}, not {obs_layout!r}")
        if render_mode is not None:
            raise ValueError("the vector environment does not render; make single "
                             "environments (gymnasium.make) to render")
        self.world = world if isinstance(world, World) else load_world(world)
        self.num_envs = int(num_envs)
        self.max_steps = int(max_episode_steps if max_episode_steps is not None else max_steps)
        self.goal = goal
        self.goal_reward = float(goal_reward)
        self.collision_reward = float(collision_reward)
        self.step_reward = float(step_reward)
        self.obs_layout = obs_layout
        self.render_mode = None
        self.core = WorldBatch(self.world, self.num_envs)
        self._goal_letter, goal_mask = goal_cells(self.world, goal)
        self._goal_flat = None if goal_mask is None else goal_mask.ravel()
        from moprl.world.env import observation_space

        self.single_observation_space = observation_space(self.world, obs_layout)
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def _keys(self, idx: NDArray[np.int64]) -> NDArray[np.uint64]:
        """One key per world in ``idx``, each from that world's generator (a fresh,
        unseeded one if it never had a seed), as a single env's ``reset``."""
        keys = np.empty(idx.size, dtype=np.uint64)
        for k, i in enumerate(idx.tolist()):
            rng = self._rngs[i]
            if rng is None:
                rng, _ = seeding.np_random()
                self._rngs[i] = rng
            keys[k] = key_from_generator(rng)[0]
        return keys

    def _obs(self) -> NDArray[np.uint8]:
        obs = self.core.grid_observation()
        if self._goal_flat is not None:
            flat = obs.reshape(self.num_envs, -1)
            flat[(flat != int(CellCode.AGENT)) & self._goal_flat[None, :]] = int(CellCode.GOAL)
        h, w = obs.shape[1:]
        if self.obs_layout == "channel":
            return obs.reshape(self.num_envs, 1, h, w)
        if self.obs_layout == "flat":
            return obs.reshape(self.num_envs, h * w)
        return obs

    def _info(self, collided: NDArray[np.bool_], reached: NDArray[np.bool_]) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=bool)
        return {"is_success": reached.copy(), "_is_success": every,
                "collision": collided.copy(), "_collision": every.copy(),
                "agent": self.core.agent_xy.copy(), "_agent": every.copy()}

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None,
              ) -> tuple[NDArray[np.uint8], dict[str, Any]]:
        """Start an episode in every world (``options={"start": (x, y)}`` moves every
        agent's start)."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i], _ = seeding.np_random(int(s))
        start = None if options is None else options.get("start")
        idx = np.arange(self.num_envs)
        self.core.reset(keys=self._keys(idx),
                        start=None if start is None else np.broadcast_to(
                            np.asarray(start, dtype=np.int64), (self.num_envs, 2)))
        self._autoreset[:] = False
        none = np.zeros(self.num_envs, dtype=bool)
        return self._obs(), self._info(none, none)

    def step(self, actions: NDArray[np.int64],
             ) -> tuple[NDArray[np.uint8], NDArray[Any], NDArray[Any], NDArray[Any],
                        dict[str, Any]]:
        """One step of every world (obstacles, then agents); worlds whose episode ended
        on the previous step are reset instead."""
        acts = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
        live = ~self._autoreset
        collided = np.zeros(self.num_envs, dtype=bool)
        if live.any():
            collided = self.core.step(np.where(live, acts, 0), live if not live.all() else None)
        restart = np.flatnonzero(self._autoreset)
        if restart.size:
            self.core.reset(keys=self._keys(restart), indices=restart)
        if self._goal_letter is not None:
            reached = self._goal_letter[self.core.letter_ids()] & ~collided & live
        else:
            reached = np.zeros(self.num_envs, dtype=bool)
        reward = np.where(collided, self.collision_reward,
                          np.where(reached, self.goal_reward, self.step_reward))
        reward[~live] = 0.0
        terminated = collided | reached
        truncated = ~terminated & (self.core.steps >= self.max_steps) & live
        self._autoreset = terminated | truncated
        return self._obs(), reward.astype(np.float64), terminated, truncated, \
            self._info(collided, reached)
