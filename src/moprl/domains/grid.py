"""The grid worlds as a domain: :class:`GridDomain` and its :class:`GridEpisodes`.

A thin view: every number comes from the same code as before the domain interface
existed (:class:`~moprl.world.core.WorldBatch` for the dynamics,
:class:`~moprl.subtasks.env.CropView` for what a policy sees,
:func:`~moprl.subtasks.env.in_area_mask` for the operation area), so a grid run
gives the same numbers through the interface as through those directly.

- **Regions**: a subtask's start and goal are cells; the vertex names are the
  cells' names (their labels, else their coordinates), as in
  :func:`moprl.planning.hlm.hlm_from_world`.
- **Failure**: a collision with an obstacle.
- **Observation**: the operation-area crop of cell codes (``uint8``, shape
  ``(h, w)``); **actions**: ``Discrete(4)`` (up, right, down, left).
- **Letters**: the letter of the agent's cell (walls never hold an agent).
- **Capabilities**: the exact optimum (:mod:`moprl.subtasks.optimal`) and the
  task's obstacle-free shortest cost (:mod:`moprl.control.shortest`), rendering.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.defaults import SUBTASK_STEPS
from moprl.domains.base import Capabilities, DomainError, Letter, SubtaskSpec
from moprl.subtasks.env import NUM_CODES, CropView, in_area_mask
from moprl.subtasks.optimal import Optimum, optimum
from moprl.subtasks.spec import Subtask
from moprl.world.core import WorldBatch, rooms_near
from moprl.world.spec import Cell, World


def vertex_names(world: World, cells: Sequence[Cell]) -> dict[Cell, str]:
    """A vertex name per cell, in order: the cell's name, or its coordinates when an
    earlier cell already has that name."""
    names: dict[Cell, str] = {}
    used: set[str] = set()
    for cell in cells:
        if cell in names:
            continue
        name = world.cell_name(cell)
        if name in used:
            name = f"({cell[0]},{cell[1]})"
        used.add(name)
        names[cell] = name
    return names


class GridDomain:
    """A grid world and its subtasks as a :class:`~moprl.domains.base.Domain`.

    :param world: the world.
    :param subtasks: its subtasks (grid specs: cells and rectangles).
    :param caps: per subtask name, the step cap it was (or will be) estimated with
        (default :data:`~moprl.defaults.SUBTASK_STEPS`).
    """

    capabilities = Capabilities(exact_optimum=True, shortest_cost=True, render=True)

    def __init__(self, world: World, subtasks: Sequence[Subtask],
                 caps: Mapping[str, int] | None = None) -> None:
        self.world = world
        self.grid_subtasks = {s.name: s for s in subtasks}
        self.name = world.name
        self.atoms: tuple[str, ...] = tuple(sorted(world.atoms))
        self.letters: tuple[Letter, ...] | None = world.letters
        cells = [world.start] + [c for s in subtasks for c in (s.start, s.goal)]
        names = vertex_names(world, cells)
        self.cells = {v: c for c, v in names.items()}
        self.start = names[world.start]
        self.start_letter = world.letter(world.start)
        caps = caps or {}
        self.subtasks = tuple(
            SubtaskSpec(s.name, names[s.start], names[s.goal], s.completion_letter(world),
                        s.possible or frozenset(), s.letters_before(world),
                        int(caps.get(s.name, SUBTASK_STEPS)), f"{s.area}")
            for s in subtasks)

    def grid_subtask(self, subtask: SubtaskSpec | str) -> Subtask:
        """The grid spec of a subtask."""
        name = subtask if isinstance(subtask, str) else subtask.name
        try:
            return self.grid_subtasks[name]
        except KeyError:
            raise DomainError(f"{name!r} is not a subtask of this grid domain") from None

    def episodes(self, n: int, seed: int | np.random.Generator | None, *,
                 every_obstacle: bool = False) -> GridEpisodes:
        """``n`` episodes (one :class:`~moprl.world.core.WorldBatch` seeded with ``seed``).

        :param every_obstacle: simulate every obstacle of the world (to draw them);
            by default only those of the rooms within one step of a subtask's area or
            of the start, the only ones an episode can meet (each fails on leaving its
            subtask's area): the same episodes, faster in a large world.
        """
        return GridEpisodes(self, n, seed, None if every_obstacle else self.near_rooms)

    @cached_property
    def near_rooms(self) -> list[int]:
        """The rooms whose obstacles the episodes simulate by default."""
        sx, sy = self.world.start
        return rooms_near(self.world, [s.area for s in self.grid_subtasks.values()]
                          + [(sx, sy, 1, 1)])

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """The operation-area crop of cell codes."""
        _, _, w, h = self.grid_subtask(subtask).area
        return spaces.Box(0, NUM_CODES - 1, (h, w), dtype=np.uint8)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Discrete:
        """Four moves: 0 up, 1 right, 2 down, 3 left."""
        return spaces.Discrete(4)

    def fingerprint(self) -> str:
        """SHA-256 of the world's TOML and the subtasks' specs."""
        doc = self.world.to_toml() + "\n".join(
            repr(sorted(s.to_dict().items())) for s in self.grid_subtasks.values())
        return hashlib.sha256(doc.encode()).hexdigest()


class GridEpisodes:
    """Episodes of a :class:`GridDomain`: a view over one :class:`WorldBatch`.

    :param domain: the grid domain.
    :param n: number of episodes.
    :param seed: seed of the batch's worlds.
    """

    def __init__(self, domain: GridDomain, n: int,
                 seed: int | np.random.Generator | None,
                 rooms: Sequence[int] | None = None) -> None:
        self.domain = domain
        self.n = n
        self.core = WorldBatch(domain.world, n, seed, rooms=rooms)
        self._views: dict[str, CropView] = {}
        self._inside: dict[str, NDArray[np.bool_]] = {}
        self._goal: dict[str, int] = {}

    def _view(self, subtask: SubtaskSpec) -> CropView:
        view = self._views.get(subtask.name)
        if view is None:
            sub = self.domain.grid_subtask(subtask)
            view = self._views[subtask.name] = CropView(self.domain.world, self.core, sub)
            self._goal[subtask.name] = view.goal
        return view

    def reset(self, at: SubtaskSpec | None = None,
              indices: NDArray[np.int64] | None = None) -> None:
        """New episodes at the world's start, or at subtask ``at``'s start cell (the
        obstacles spawned off the agent)."""
        start = None if at is None else self.domain.grid_subtask(at).start
        self.reset_cell(start, indices)

    def reset_cell(self, start: Cell | None, indices: NDArray[np.int64] | None = None,
                   ) -> None:
        """New episodes with the agent at ``start`` (``None``: the world's start)."""
        self.core.reset(indices=indices, start=start)

    def step(self, actions: NDArray[Any], active: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """One step of the active worlds; the collisions."""
        collided: NDArray[np.bool_] = self.core.step(actions, active)
        return collided

    def letters(self) -> NDArray[np.uint64]:
        """The letter of the agent's cell as a code: its index in ``world.letters``
        (:meth:`letter_of` decodes it; a world may have more atoms than a 64-bit mask
        holds: 285 for 10 x 10 rooms)."""
        out: NDArray[np.uint64] = self.core.letter_ids().astype(np.uint64)
        return out

    def letter_of(self, code: int) -> Letter:
        """The letter of a code from :meth:`letters`."""
        return self.domain.world.letters[code]

    def observe(self, subtask: SubtaskSpec, idx: NDArray[np.int64]) -> NDArray[np.uint8]:
        """The operation-area crops of episodes ``idx``."""
        return self._view(subtask).observe(self.core, idx)

    def reached(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """The agent stands on the goal cell."""
        self._view(subtask)
        out: NDArray[np.bool_] = self.core.agent == self._goal[subtask.name]
        return out

    def inside(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """The agent is inside the area (the rectangle minus the excluded cells)."""
        mask = self._inside.get(subtask.name)
        if mask is None:
            mask = self._inside[subtask.name] = in_area_mask(
                self.domain.world, self.core, self.domain.grid_subtask(subtask))
        out: NDArray[np.bool_] = mask[self.core.agent]
        return out

    def snapshot(self, i: int) -> tuple[tuple[int, int], list[tuple[int, int]]]:
        """Episode ``i``'s agent cell and obstacle cells."""
        ax, ay = (int(v) for v in self.core.agent_xy[i])
        return (ax, ay), [(int(c[0]), int(c[1])) for c in self.core.obstacles_xy[i]]


def domain_optimum(domain: object, subtask: SubtaskSpec) -> Optimum:
    """The exact optimum of a subtask of a domain: the best success any policy
    reaches within the subtask's cap, and its expected steps
    (:func:`moprl.subtasks.optimal.optimum`).

    :raises DomainError: for a domain without a known finite model (only the grid
        has one: an environment reached through Gymnasium, or a simulator, gives
        samples, not its transition probabilities).
    """
    if not isinstance(domain, GridDomain):
        name = getattr(domain, "name", type(domain).__name__)
        raise DomainError(f"the exact optimum needs a known finite model (the grid worlds "
                          f"have one); domain {name!r} gives samples only")
    return optimum(domain.world, domain.grid_subtask(subtask), subtask.max_steps)
