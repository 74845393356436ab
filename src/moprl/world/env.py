"""A single grid world as a Gymnasium environment (a thin view over :class:`WorldBatch`).

``gymnasium.make("moprl/FourRooms-v0")``, ``"moprl/NineRooms-v0"``,
``"moprl/LShape-v0"``, or ``GridWorldEnv(world="path/to/world.toml")``.

- **Actions**: ``Discrete(4)``: 0 up, 1 right, 2 down, 3 left. Walls block.
- **Observation**: the full grid as ``uint8`` codes of :class:`~moprl.world.core.CellCode`
  (floor 0, wall 1, door 2, labelled cell 3, obstacle 4, agent 5, goal 6), shape
  ``(height, width)``; with ``goal`` set, cells carrying the goal label show 6.
- **Dynamics**: the thesis's (obstacles move first, then the agent; see
  :mod:`moprl.world.core`).
- **Reward**: ``collision_reward`` (default -1) on a collision, ``goal_reward``
  (default +1) on reaching a cell whose letter contains ``goal``, else
  ``step_reward`` (default 0).
- **Termination**: collision, or reaching the goal label. **Truncation**: after
  ``max_steps`` steps (default 300, the thesis's controller cap).
- **info**: ``letter`` (sorted list of the atoms true at the agent's cell),
  ``collision`` (bool), ``agent`` ``(x, y)``.
- **Render modes**: ``"ansi"`` (text map, ``A`` agent, ``o`` obstacles) and
  ``"rgb_array"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.defaults import CONTROLLER_STEPS
from moprl.world.core import CellCode, WorldBatch, key_from_generator
from moprl.world.render import ascii_map, cell_colors, rgb_array
from moprl.world.spec import World, load_world


class GridWorldEnv(gym.Env[NDArray[np.uint8], np.int64]):
    """One grid world with moving obstacles.

    :param world: a :class:`World`, a built-in world name or a TOML path.
    :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
    :param max_steps: truncation cap in steps.
    :param goal: optional label whose cells end the episode with ``goal_reward``.
    :param goal_reward: reward for reaching ``goal``.
    :param collision_reward: reward for colliding with an obstacle.
    :param step_reward: reward of every other step.
    :param cell_px: pixels per cell in ``rgb_array`` mode.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, world: World | str | Path = "four-rooms", render_mode: str | None = None,
                 max_steps: int = CONTROLLER_STEPS, goal: str | None = None,
                 goal_reward: float = 1.0,
                 collision_reward: float = -1.0, step_reward: float = 0.0,
                 cell_px: int = 16) -> None:
        self.world = world if isinstance(world, World) else load_world(world)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if goal is not None and goal not in self.world.atoms:
            raise ValueError(f"goal label {goal!r} never occurs in world {self.world.name!r}")
        self.render_mode = render_mode
        self.max_steps = int(max_steps)
        self.goal = goal
        self.goal_reward = float(goal_reward)
        self.collision_reward = float(collision_reward)
        self.step_reward = float(step_reward)
        self.cell_px = int(cell_px)
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(0, max(CellCode), (self.world.height, self.world.width),
                                            dtype=np.uint8)
        self.batch = WorldBatch(self.world, 1)
        letters, ids = self.world.letter_table
        self._goal_letter = np.array([goal in lt for lt in letters]) if goal else None
        self._goal_mask = (np.isin(ids, np.flatnonzero(self._goal_letter))
                           if self._goal_letter is not None else None)
        self._colors = cell_colors(self.world)
        self._sorted_letters = [tuple(sorted(lt)) for lt in letters]
        static = self.batch.static_codes.copy()
        if self._goal_mask is not None:
            static[self._goal_mask] = int(CellCode.GOAL)
        self._static = static

    def _obs(self) -> NDArray[np.uint8]:
        obs = self._static.copy()
        flat = obs.reshape(-1)
        pw, w = self.batch.pw, self.world.width
        for c in self.batch.obstacles[0].tolist():
            flat[(c // pw - 1) * w + c % pw - 1] = int(CellCode.OBSTACLE)
        a = int(self.batch.agent[0])
        flat[(a // pw - 1) * w + a % pw - 1] = int(CellCode.AGENT)
        return obs

    def _info(self, collision: bool = False, letter_id: int | None = None) -> dict[str, Any]:
        if letter_id is None:
            letter_id = int(self.batch.letter_ids()[0])
        a = int(self.batch.agent[0])
        pw = self.batch.pw
        return {"letter": list(self._sorted_letters[letter_id]), "collision": collision,
                "agent": (a % pw - 1, a // pw - 1)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[NDArray[np.uint8], dict[str, Any]]:
        """Start an episode; ``options={"start": (x, y)}`` moves the agent's start."""
        super().reset(seed=seed)
        start = None if options is None else options.get("start")
        self.batch.reset(keys=key_from_generator(self.np_random),
                         start=None if start is None else np.asarray([start]))
        return self._obs(), self._info()

    def step(self, action: np.int64 | int,
             ) -> tuple[NDArray[np.uint8], SupportsFloat, bool, bool, dict[str, Any]]:
        """Advance one step (obstacles, then the agent)."""
        try:
            act = int(action)
        except (TypeError, ValueError):
            raise ValueError(f"invalid action {action!r}; expected 0..3") from None
        if not 0 <= act <= 3 or act != action:
            raise ValueError(f"invalid action {action!r}; expected 0..3")
        collided = self.batch.step_one(0, act)
        letter_id = int(self.batch.letter_ids()[0])
        reached = bool(self._goal_letter is not None and self._goal_letter[letter_id])
        if collided:
            reward = self.collision_reward
        elif reached:
            reward = self.goal_reward
        else:
            reward = self.step_reward
        terminated = collided or reached
        truncated = not terminated and int(self.batch.steps[0]) >= self.max_steps
        return self._obs(), reward, terminated, truncated, self._info(collided, letter_id)

    def render(self) -> Any:
        """``"ansi"``: a text map; ``"rgb_array"``: an image; ``None``: nothing."""
        agent = tuple(int(v) for v in self.batch.agent_xy[0])
        obstacles = self.batch.obstacles_xy[0]
        if self.render_mode == "ansi":
            return ascii_map(self.world, (agent[0], agent[1]), obstacles) + "\n"
        if self.render_mode == "rgb_array":
            return rgb_array(self.world, (agent[0], agent[1]), obstacles, self.cell_px,
                             base=self._colors)
        return None
