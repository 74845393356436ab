"""A single grid world as a Gymnasium environment (a thin view over :class:`WorldBatch`).

``gymnasium.make("moprl/FourRooms-v0")``, ``"moprl/NineRooms-v0"``,
``"moprl/LShape-v0"`` (no goal: an episode ends on a collision or at the cap), their
``-Goal-v0`` forms with a task as shipped (``moprl/FourRooms-Goal-v0``: reach the green
goal ``g``; ``NineRooms-Goal-v0``: ``g``; ``LShape-Goal-v0``: ``home``), or
``GridWorldEnv(world="path/to/world.toml", goal="label")``. Every id has a
``vector_entry_point`` (:class:`~moprl.world.vector.GridWorldVectorEnv`: N worlds in one
numpy step). One subtask as an environment: ``moprl/FourRooms-Subtask-v0`` (and the
other worlds), with ``start`` and ``goal`` cells as ``make`` keyword arguments
(:func:`moprl.subtasks.env.make_subtask_env`).

- **Actions**: ``Discrete(4)``: 0 up, 1 right, 2 down, 3 left. Walls block.
- **Observation**: the full grid as ``uint8`` codes of :class:`~moprl.world.core.CellCode`
  (floor 0, wall 1, door 2, labelled cell 3, obstacle 4, agent 5, goal 6), shape
  ``(height, width)``; with ``goal`` set, cells carrying the goal label show 6.
  ``obs_layout="channel"`` adds a leading channel axis ``(1, height, width)`` (for CNN
  policies), ``obs_layout="flat"`` gives ``(height * width,)``, which
  stable-baselines3's ``MlpPolicy`` and its ``check_env`` take without a warning.
- **Dynamics**: the thesis's (obstacles move first, then the agent; see
  :mod:`moprl.world.core`).
- **Reward**: ``collision_reward`` (default -1) on a collision, ``goal_reward``
  (default +1) on reaching a cell whose letter contains ``goal``, else
  ``step_reward`` (default 0).
- **Termination**: collision, or reaching the goal label. **Truncation**: after
  ``max_steps`` steps (default 300, the thesis's controller cap).
- **info**: ``letter`` (sorted list of the atoms true at the agent's cell),
  ``collision`` (bool), ``is_success`` (bool: the goal was reached on this step; always
  ``False`` without a goal), ``agent`` ``(x, y)``.
- **Render modes**: ``"ansi"`` (text map, ``A`` agent, ``o`` obstacles) and
  ``"rgb_array"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.defaults import CONTROLLER_STEPS
from moprl.world.core import CellCode, WorldBatch, key_from_generator
from moprl.world.render import ascii_map, cell_colors, rgb_array
from moprl.world.spec import World, load_world

__all__ = ["GOALS", "OBS_LAYOUTS", "GridWorldEnv", "goal_cells", "observation_space"]

#: The observation layouts: the grid, the grid with a channel axis, the grid flattened.
OBS_LAYOUTS = ("grid", "channel", "flat")

#: The goal label of each built-in world's ``-Goal-v0`` id.
GOALS = {"four-rooms": "g", "nine-rooms": "g", "l-shape": "home"}


def observation_space(world: World, obs_layout: str = "grid") -> spaces.Box:
    """The observation space of one world in a layout of :data:`OBS_LAYOUTS`."""
    shape = {"grid": (world.height, world.width), "channel": (1, world.height, world.width),
             "flat": (world.height * world.width,)}[obs_layout]
    return spaces.Box(0, max(CellCode), shape, dtype=np.uint8)


def goal_cells(world: World, goal: str | None,
               ) -> tuple[NDArray[np.bool_] | None, NDArray[np.bool_] | None]:
    """For a goal label: which letters (by id) contain it and which cells (``(H, W)``
    mask) carry it; ``(None, None)`` without a goal.

    :raises ValueError: for a label that never occurs in the world.
    """
    if goal is None:
        return None, None
    if goal not in world.atoms:
        raise ValueError(f"goal label {goal!r} never occurs in world {world.name!r}")
    letters, ids = world.letter_table
    goal_letter = np.array([goal in lt for lt in letters])
    return goal_letter, np.isin(ids, np.flatnonzero(goal_letter))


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
    :param obs_layout: ``"grid"`` (default), ``"channel"`` or ``"flat"``
        (:data:`OBS_LAYOUTS`).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, world: World | str | Path = "four-rooms", render_mode: str | None = None,
                 max_steps: int = CONTROLLER_STEPS, goal: str | None = None,
                 goal_reward: float = 1.0,
                 collision_reward: float = -1.0, step_reward: float = 0.0,
                 cell_px: int = 16, obs_layout: str = "grid") -> None:
        self.world = world if isinstance(world, World) else load_world(world)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if obs_layout not in OBS_LAYOUTS:
            raise ValueError(f"obs_layout must be one of {OBS_LAYOUTS}, not {obs_layout!r}")
        self._goal_letter, self._goal_mask = goal_cells(self.world, goal)
        self.obs_layout = obs_layout
        self.render_mode = render_mode
        self.max_steps = int(max_steps)
        self.goal = goal
        self.goal_reward = float(goal_reward)
        self.collision_reward = float(collision_reward)
        self.step_reward = float(step_reward)
        self.cell_px = int(cell_px)
        self.action_space = spaces.Discrete(4)
        self.observation_space = cast("spaces.Space[NDArray[np.uint8]]",
                                      observation_space(self.world, obs_layout))
        self.batch = WorldBatch(self.world, 1)
        letters, _ = self.world.letter_table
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
        return obs.reshape(self.observation_space.shape)

    def _info(self, collision: bool = False, letter_id: int | None = None,
              success: bool = False) -> dict[str, Any]:
        if letter_id is None:
            letter_id = int(self.batch.letter_ids()[0])
        a = int(self.batch.agent[0])
        pw = self.batch.pw
        return {"letter": list(self._sorted_letters[letter_id]), "collision": collision,
                "is_success": success, "agent": (a % pw - 1, a // pw - 1)}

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
        reached = bool(self._goal_letter is not None and self._goal_letter[letter_id]
                       and not collided)
        if collided:
            reward = self.collision_reward
        elif reached:
            reward = self.goal_reward
        else:
            reward = self.step_reward
        terminated = collided or reached
        truncated = not terminated and int(self.batch.steps[0]) >= self.max_steps
        return self._obs(), reward, terminated, truncated, self._info(collided, letter_id,
                                                                      reached)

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

