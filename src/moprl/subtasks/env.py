"""Subtask episodes over the batched world core (numpy only, no torch).

:class:`SubtaskBatch` runs N episodes of one subtask at once: every episode
starts at the subtask's start cell with freshly spawned obstacles.

- **Observation**: the operation-area crop ``(h, w)`` of ``uint8`` codes
  (:class:`~moprl.world.core.CellCode`): floor 0, wall 1, door 2, other labelled
  cell 3, obstacle 4, agent 5, this subtask's goal 6, an excluded cell (outside
  the area: entering it fails) 7, in the area's *local*
  coordinates (cell ``(x, y)`` of the world is ``[y - area_y, x - area_x]``).
  Obstacles outside the area are not visible.
- **Reward** (configurable, :class:`Rewards`; the thesis's section 3.2.1 is
  :data:`THESIS_REWARDS`): reaching the goal, colliding and leaving the area each
  replace the step's reward and end the episode at once; every other step gets the
  step reward. Optionally plus potential-based shaping (Ng, Harada & Russell,
  ICML 1999) ``shaping * (gamma * phi(s') - phi(s))`` with ``phi = -d``, ``d`` the
  obstacle-free distance to the goal inside the area (:func:`goal_distances`) and
  ``phi = 0`` after a terminal transition (goal, collision, leaving): every
  episode's discounted shaping sums to ``-phi(s_0)``, so the optimal policies do
  not change. Truncation is not terminal (the value bootstraps), so there the
  shaping uses the real next state. With ``Rewards.failure_shaping=False`` (the
  default learner's), failure transitions get no shaping term: a failure then
  earns exactly its penalty, where the pure potential form would add
  ``shaping * d(s)`` to it (leaving at 8 steps from the goal with weight 0.3:
  -1 + 2.4 = +1.4, a myopic bonus that can make a policy learn to leave at
  once). That equals potential-based shaping with a failure penalty that grows
  with the distance to the goal, so success is still always preferred to failure.
- **Termination**: goal, collision, leaving the area. **Truncation**: after
  ``max_steps`` steps (default 100).

:class:`SubtaskEnv` is the single-episode Gymnasium view of the same rules.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.defaults import SUBTASK_STEPS
from moprl.subtasks.spec import Subtask
from moprl.world.core import CellCode, WorldBatch, key_from_generator, rooms_near
from moprl.world.render import ascii_map
from moprl.world.spec import Cell, World, load_world

NUM_CODES = len(CellCode)


@dataclass(frozen=True)
class Rewards:
    """Reward of each event (thesis defaults).

    :param goal: reaching the goal cell.
    :param collision: moving into an obstacle.
    :param leave: leaving the operation area.
    :param step: every other step.
    :param shaping: weight of the potential-based shaping term (0: none).
    :param gamma: discount of the shaping term (must be the learner's discount).
    :param failure_shaping: also shape failure transitions (collision, leaving),
        the pure potential form; ``False``: failures earn exactly their penalty.
    """

    goal: float = 1.0
    collision: float = -1.0
    leave: float = -1.0
    step: float = -0.03
    shaping: float = 0.0
    gamma: float = 0.99
    failure_shaping: bool = True


@dataclass(frozen=True)
class StepResult:
    """Per-episode outcome of one batched step (arrays of shape (N,))."""

    reward: NDArray[np.float64]
    reached: NDArray[np.bool_]
    collided: NDArray[np.bool_]
    left: NDArray[np.bool_]
    truncated: NDArray[np.bool_]

    @property
    def terminated(self) -> NDArray[np.bool_]:
        """Goal, collision or leaving the area."""
        out: NDArray[np.bool_] = self.reached | self.collided | self.left
        return out

    @property
    def done(self) -> NDArray[np.bool_]:
        """Terminated or truncated."""
        out: NDArray[np.bool_] = self.terminated | self.truncated
        return out


def area_static_codes(world: World, subtask: Subtask) -> NDArray[np.uint8]:
    """The crop's static codes: walls, floor, doors, labelled cells, the goal and
    the excluded cells (:attr:`CellCode.OUTSIDE`)."""
    x0, y0, w, h = subtask.area
    codes = np.full((h, w), int(CellCode.FLOOR), dtype=np.uint8)
    region = (slice(y0, y0 + h), slice(x0, x0 + w))
    codes[world.labelled[region]] = int(CellCode.LABEL)
    codes[world.door[region]] = int(CellCode.DOOR)
    codes[world.wall[region]] = int(CellCode.WALL)
    codes[subtask.goal[1] - y0, subtask.goal[0] - x0] = int(CellCode.GOAL)
    for x, y in subtask.exclude:
        codes[y - y0, x - x0] = int(CellCode.OUTSIDE)
    return codes


def in_area_mask(world: World, core: WorldBatch, subtask: Subtask,
                 avoid: frozenset[Cell] = frozenset()) -> NDArray[np.bool_]:
    """Flat padded cells (of ``core``'s layout) where an episode of ``subtask`` may be:
    inside its operation area, not one of its excluded cells and not an avoided
    cell. Stepping anywhere else is leaving the area."""
    x0, y0, w, h = subtask.area
    inside = np.zeros((world.height + 2) * core.pw, dtype=bool)
    ys, xs = np.mgrid[y0:y0 + h, x0:x0 + w]
    inside[((ys + 1) * core.pw + xs + 1).ravel()] = True
    for cell in avoid | subtask.exclude:
        inside[core.flat(cell)] = False
    return inside


def goal_distances(inside: NDArray[np.bool_], open_: NDArray[np.bool_], nbr4: NDArray[np.int64],
                   goal: int) -> NDArray[np.float64]:
    """Obstacle-free steps from every flat cell to ``goal`` moving only through cells
    that are ``inside`` and ``open_`` (``inf`` where the goal cannot be reached).

    :param inside: flat padded cells inside the area (:func:`in_area_mask`).
    :param open_: flat padded non-wall cells.
    :param nbr4: ``(P, 4)`` neighbour of each flat cell per move.
    :param goal: flat padded goal cell.
    """
    passable = inside & open_
    dist = np.full(passable.size, np.inf)
    dist[goal] = 0.0
    frontier = np.array([goal], dtype=np.int64)
    d = 0
    while frontier.size:
        d += 1
        cand = np.unique(nbr4[frontier].ravel())
        cand = cand[passable[cand] & np.isinf(dist[cand])]
        dist[cand] = d
        frontier = cand
    return dist


#: The thesis's rewards (section 3.2.1).
THESIS_REWARDS = Rewards()
#: The default learner's rewards: the thesis's events, a smaller step penalty and
#: potential-based shaping by the distance to the goal (see moprl.learning.ppo).
DEFAULT_REWARDS = Rewards(goal=1.0, collision=-1.0, leave=-1.0, step=-0.01, shaping=0.3,
                          failure_shaping=False)


class CropView:
    """The operation-area crop of a subtask over a :class:`WorldBatch`'s state.

    :param world: the world.
    :param core: the batched core whose agents and obstacles are observed.
    :param subtask: the subtask whose area is cropped.
    """

    def __init__(self, world: World, core: WorldBatch, subtask: Subtask) -> None:
        x0, y0, w, h = subtask.area
        self.subtask = subtask
        self.shape = (h, w)
        self.static = area_static_codes(world, subtask).ravel()
        local = np.full((world.height + 2) * core.pw, -1, dtype=np.int64)
        ys, xs = np.mgrid[y0:y0 + h, x0:x0 + w]
        local[((ys + 1) * core.pw + xs + 1).ravel()] = ((ys - y0) * w + (xs - x0)).ravel()
        #: flat padded cell -> index in the crop (-1 outside the area's rectangle)
        self.local = local
        #: flat padded index of the goal cell
        self.goal = core.flat(subtask.goal)

    def observe(self, core: WorldBatch, idx: NDArray[np.int64] | None = None,
                ) -> NDArray[np.uint8]:
        """Crops ``(len(idx), h, w)`` of the given worlds (all by default)."""
        agent = core.agent if idx is None else core.agent[idx]
        obstacles = core.obstacles if idx is None else core.obstacles[idx]
        m = agent.size
        h, w = self.shape
        out = np.broadcast_to(self.static, (m, h * w)).copy()
        if core.k:
            loc = self.local[obstacles]
            r, c = np.nonzero(loc >= 0)
            out[r, loc[r, c]] = int(CellCode.OBSTACLE)
        aloc = self.local[agent]
        inside = aloc >= 0
        out[np.flatnonzero(inside), aloc[inside]] = int(CellCode.AGENT)
        return out.reshape(m, h, w)


class SubtaskBatch:
    """N simultaneous episodes of one subtask.

    :param world: the world.
    :param subtask: the subtask.
    :param n: number of parallel episodes.
    :param seed: seed of the world keys (see :class:`~moprl.world.core.WorldBatch`).
    :param max_steps: truncation cap.
    :param rewards: the reward of each event.
    :param avoid: cells that end an episode as a failure like leaving the area
        (used by the DiRL-style baseline for the avoid part of a task).
    """

    def __init__(self, world: World, subtask: Subtask, n: int,
                 seed: int | np.random.Generator | None = None, max_steps: int = SUBTASK_STEPS,
                 rewards: Rewards = THESIS_REWARDS, avoid: frozenset[Cell] = frozenset(),
                 ) -> None:
        self.world = world
        self.subtask = subtask
        self.n = n
        self.max_steps = int(max_steps)
        self.rewards = rewards
        # only the obstacles an episode can meet (it fails on leaving the area)
        self.core = WorldBatch(world, n, seed, rooms=rooms_near(world, [subtask.area]))
        self.view = CropView(world, self.core, subtask)
        self.shape = self.view.shape
        self._in_area = in_area_mask(world, self.core, subtask, avoid)
        self._goal = self.view.goal
        dist = goal_distances(self._in_area, self.core.open_cells, self.core.neighbours, self._goal)
        finite = dist[np.isfinite(dist)]
        #: the shaping potential of every flat cell: -distance (cells that cannot
        #: reach the goal get the largest distance plus one)
        self.potential = -np.where(np.isfinite(dist), dist, finite.max() + 1.0)
        self._start = np.asarray(subtask.start, dtype=np.int64)

    def reset(self, indices: NDArray[np.bool_] | None = None,
              seed: int | list[int] | None = None) -> None:
        """Start new episodes (all, or the masked ones) at the subtask's start."""
        idx = None if indices is None else np.flatnonzero(indices)
        if idx is not None and idx.size == 0:
            return
        m = self.n if idx is None else idx.size
        self.core.reset(seed=seed, indices=idx, start=np.broadcast_to(self._start, (m, 2)))

    def observe(self) -> NDArray[np.uint8]:
        """Observation crops, shape (N, h, w)."""
        return self.view.observe(self.core)

    def step(self, actions: NDArray[np.int64], active: NDArray[np.bool_] | None = None,
             ) -> StepResult:
        """Step every (active) episode; inactive ones do not change."""
        before = self.core.agent.copy()
        if self.n == 1 and active is None:  # plain-Python fast path for one episode
            collided = np.array([self.core.step_one(0, int(actions[0]))])
        else:
            collided = self.core.step(actions, active)
        agent = self.core.agent
        left = ~self._in_area[agent] & ~collided
        reached = (agent == self._goal) & ~collided
        truncated = (self.core.steps >= self.max_steps) & ~(left | reached | collided)
        if active is not None:
            left &= active
            reached &= active
            truncated &= active
        rw = self.rewards
        reward = np.full(self.n, rw.step, dtype=np.float64)
        reward[reached] = rw.goal
        reward[collided] = rw.collision
        reward[left] = rw.leave
        if rw.shaping:
            terminal = reached | collided | left
            after = np.where(terminal, 0.0, rw.gamma * self.potential[agent])
            shaped = rw.shaping * (after - self.potential[before])
            if not rw.failure_shaping:
                shaped[collided | left] = 0.0
            reward += shaped
        if active is not None:
            reward[~active] = 0.0
        return StepResult(reward, reached, collided, left, truncated)


class SubtaskEnv(gym.Env[NDArray[np.uint8], np.int64]):
    """One subtask as a Gymnasium environment (a view over :class:`SubtaskBatch`).

    :param world: the world.
    :param subtask: the subtask.
    :param max_steps: truncation cap (default 100).
    :param rewards: the reward of each event.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, world: World, subtask: Subtask, max_steps: int = SUBTASK_STEPS,
                 rewards: Rewards = THESIS_REWARDS, render_mode: str | None = None) -> None:
        self.batch = SubtaskBatch(world, subtask, 1, max_steps=max_steps, rewards=rewards)
        self.render_mode = render_mode
        h, w = self.batch.shape
        self.observation_space = spaces.Box(0, NUM_CODES - 1, (h, w), dtype=np.uint8)
        self.action_space = spaces.Discrete(4)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[NDArray[np.uint8], dict[str, Any]]:
        super().reset(seed=seed)

        self.batch.core.reset(keys=key_from_generator(self.np_random),
                              start=self.batch._start[None, :])
        return self.batch.observe()[0], {"is_success": False}

    def step(self, action: np.int64 | int,
             ) -> tuple[NDArray[np.uint8], SupportsFloat, bool, bool, dict[str, Any]]:
        res = self.batch.step(np.array([int(action)], dtype=np.int64))
        info = {"is_success": bool(res.reached[0]), "collision": bool(res.collided[0]),
                "left_area": bool(res.left[0])}
        return (self.batch.observe()[0], float(res.reward[0]), bool(res.terminated[0]),
                bool(res.truncated[0]), info)

    def render(self) -> str | None:
        if self.render_mode != "ansi":
            return None

        core = self.batch.core
        ax, ay = (int(v) for v in core.agent_xy[0])
        return ascii_map(self.batch.world, (ax, ay), core.obstacles_xy[0]) + "\n"


def make_subtask_env(world: World | str | Path = "four-rooms",
                     start: tuple[int, int] | list[int] | None = None,
                     goal: tuple[int, int] | list[int] | None = None,
                     subtasks: str | Path | None = None, max_steps: int = SUBTASK_STEPS,
                     rewards: str = "thesis", render_mode: str | None = None) -> SubtaskEnv:
    """One subtask of a world as a Gymnasium environment (the entry point of the
    ``moprl/<World>-Subtask-v0`` ids): :class:`~moprl.subtasks.env.SubtaskEnv`, whose
    observation is the operation-area crop and whose episode ends on reaching ``goal``
    (``info["is_success"]``), a collision or leaving the area.

    :param world: a :class:`World`, a built-in world name or a TOML path.
    :param start: the subtask's start cell ``(x, y)``; with ``goal``, picks the subtask
        of ``subtasks`` that goes from ``start`` to ``goal`` (its area comes with it).
        Neither: the set's first subtask.
    :param goal: the subtask's goal cell ``(x, y)``.
    :param subtasks: a subtask set name or TOML file (default: the world's built-in set,
        ``small`` for four rooms, otherwise the generated one).
    :param max_steps: truncation cap (default 100, the thesis's subtask cap).
    :param rewards: ``"thesis"`` (+1 goal, -1 collision or leaving, -0.03 per step) or
        ``"default"`` (moprl's default learner's rewards, shaping included).
    :param render_mode: ``None`` or ``"ansi"``.
    :raises ValueError: when no subtask of the set goes from ``start`` to ``goal``.
    """
    from moprl.subtasks.spec import load_subtasks

    w = world if isinstance(world, World) else load_world(world)
    if rewards not in ("thesis", "default"):
        raise ValueError(f"rewards must be 'thesis' or 'default', not {rewards!r}")
    default_set = "small" if w.name == "four-rooms" and subtasks is None else subtasks
    subs = load_subtasks(default_set, w)
    if (start is None) != (goal is None):
        raise ValueError("give both start and goal, or neither (the set's first subtask)")
    if start is None or goal is None:
        chosen = subs[0]
    else:
        want = (tuple(int(v) for v in start), tuple(int(v) for v in goal))
        found = [s for s in subs if (tuple(s.start), tuple(s.goal)) == want]
        if not found:
            pairs = ", ".join(f"{tuple(s.start)}->{tuple(s.goal)}" for s in subs[:12])
            more = f" and {len(subs) - 12} more" if len(subs) > 12 else ""
            raise ValueError(f"no subtask of world {w.name!r} goes from {want[0]} to "
                             f"{want[1]}; its subtasks: {pairs}{more}")
        chosen = found[0]
    return SubtaskEnv(w, chosen, max_steps=max_steps,
                      rewards=THESIS_REWARDS if rewards == "thesis" else DEFAULT_REWARDS,
                      render_mode=render_mode)
