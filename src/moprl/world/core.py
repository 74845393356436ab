"""The batched world core: N copies of one world stepped together in numpy.

Rules (THESIS_FACTS.md, "Dynamics"), applied to every world of the batch at once:

1. **Obstacles move first**, one after another in a fixed order (obstacle 0 of
   room 1 first). Each makes a forced one-cell move up, right, down or left, chosen
   uniformly among the moves that land on a *free* cell of its room (a room cell
   without labels) that is not taken by another obstacle or the agent. With no
   such move it stays. Obstacles therefore never leave their room and never stand
   on walls, doors, labelled cells, each other or the agent.
2. **Then the agent moves** (actions 0 up, 1 right, 2 down, 3 left). Moving into a
   wall (or off the grid) leaves it in place. Moving into a cell an obstacle
   occupies is a **collision**: the agent does not move and the step is reported
   as collided.

Randomness: every world ``i`` owns a 64-bit key drawn from a seeded numpy
:class:`~numpy.random.Generator` at reset. Each random number is a counter-based
hash (SplitMix64) of that key and a per-world draw counter, so a world's
trajectory depends only on its key and its actions, never on the batch size or on
the other worlds. ``reset(seed=[s])`` in a batch of one and the Gymnasium env's
``reset(seed=s)`` give the same world.

Positions are stored as flat indices into the grid padded by one wall cell on
each side, so a move is one addition and a wall test one lookup.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from moprl.errors import MoprlError

if TYPE_CHECKING:
    from moprl.world.spec import Cell, World

#: Action names by index; the moves are (dx, dy) in :data:`MOVES`.
ACTIONS: tuple[str, ...] = ("up", "right", "down", "left")
MOVES: tuple[tuple[int, int], ...] = ((0, -1), (1, 0), (0, 1), (-1, 0))

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_SPAWN_SALT = np.uint64(0xD1B54A32D192ED03)
_RESEED_SALT = np.uint64(0x8CB92BA72F3D8DD7)


class CellCode(IntEnum):
    """Integer codes of grid observations."""

    FLOOR = 0
    WALL = 1
    DOOR = 2
    LABEL = 3
    OBSTACLE = 4
    AGENT = 5
    GOAL = 6


def _mix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """SplitMix64 finaliser (bijective 64-bit mixing), elementwise."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def uniform(keys: NDArray[np.uint64], counters: NDArray[np.uint64]) -> NDArray[np.float64]:
    """Uniform numbers in [0, 1) from (key, counter) pairs, elementwise and reproducible."""
    with np.errstate(over="ignore"):
        z = _mix(keys + (counters + np.uint64(1)) * _GOLDEN)
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def key_from_generator(rng: np.random.Generator, size: int | None = None,
                       ) -> NDArray[np.uint64]:
    """Draw world keys from a seeded Generator."""
    return rng.integers(0, np.iinfo(np.uint64).max, size=1 if size is None else size,
                        dtype=np.uint64, endpoint=True)


class WorldBatch:
    """N independent copies of a world, stepped together.

    :param world: the world to simulate.
    :param n: number of copies.
    :param seed: seed of the Generator that draws the worlds' keys at the first
        :meth:`reset` (an ``int``, a Generator, or ``None`` for fresh entropy).

    Attributes (all numpy arrays over the batch): ``agent`` (N,) and ``obstacles``
    (N, K) flat padded cell indices, ``steps`` (N,) steps since reset.
    """

    def __init__(self, world: World, n: int, seed: int | np.random.Generator | None = None,
                 ) -> None:
        if n < 1:
            raise ValueError("a batch needs at least one world")
        self.world = world
        self.n = n
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        h, w = world.height, world.width
        self.pw = w + 2
        pad = np.zeros((h + 2, w + 2), dtype=bool)
        open_ = pad.copy()
        open_[1:-1, 1:-1] = ~world.wall
        self._open = open_.ravel()
        free = pad.copy()
        free[1:-1, 1:-1] = world.free_cells
        self._free = free.ravel()
        letters = np.full((h + 2, w + 2), -1, dtype=np.int64)
        letters[1:-1, 1:-1] = world.letter_table[1]
        self._letter = letters.ravel()
        self.offsets = np.array([dy * self.pw + dx for dx, dy in MOVES], dtype=np.int64)
        self.obstacle_rooms = np.asarray(world.obstacle_rooms)
        self.k = int(self.obstacle_rooms.size)
        self._room_cells = []
        for r in range(world.num_rooms):
            ys, xs = np.nonzero((world.room == r) & world.free_cells)
            self._room_cells.append((ys + 1) * self.pw + xs + 1)
        base = np.full((h, w), int(CellCode.FLOOR), dtype=np.uint8)
        base[world.labelled] = int(CellCode.LABEL)
        base[world.door] = int(CellCode.DOOR)
        base[world.wall] = int(CellCode.WALL)
        self._base = base
        self.agent = np.full(n, self.flat(world.start), dtype=np.int64)
        self.obstacles = np.zeros((n, self.k), dtype=np.int64)
        self.keys = np.zeros(n, dtype=np.uint64)
        self.draws = np.zeros(n, dtype=np.uint64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.uint64)
        self._seeded = False

    # ------------------------------------------------------------- conversion
    def flat(self, cell: Cell) -> int:
        """Flat padded index of an ``(x, y)`` cell."""
        return (cell[1] + 1) * self.pw + cell[0] + 1

    def flat_many(self, cells: NDArray[np.int64]) -> NDArray[np.int64]:
        """Flat padded indices of an ``(..., 2)`` array of ``(x, y)`` cells."""
        cells = np.asarray(cells, dtype=np.int64)
        return (cells[..., 1] + 1) * self.pw + cells[..., 0] + 1

    def xy(self, flat: NDArray[np.int64]) -> NDArray[np.int64]:
        """``(x, y)`` cells (shape ``(..., 2)``) of flat padded indices."""
        flat = np.asarray(flat, dtype=np.int64)
        return np.stack([flat % self.pw - 1, flat // self.pw - 1], axis=-1)

    @property
    def agent_xy(self) -> NDArray[np.int64]:
        """Agent cells, shape (N, 2)."""
        return self.xy(self.agent)

    @property
    def obstacles_xy(self) -> NDArray[np.int64]:
        """Obstacle cells, shape (N, K, 2)."""
        return self.xy(self.obstacles)

    def letter_ids(self) -> NDArray[np.int64]:
        """Index into ``world.letters`` of the letter under each agent, shape (N,)."""
        return self._letter[self.agent]

    def letter_ids_at(self, flat: NDArray[np.int64]) -> NDArray[np.int64]:
        """Letter indices of flat padded cells."""
        return self._letter[flat]

    def is_open(self, flat: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Whether flat padded cells are not walls."""
        return self._open[flat]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | Sequence[int] | None = None,
              indices: NDArray[np.bool_] | NDArray[np.int64] | None = None,
              start: Cell | NDArray[np.int64] | None = None,
              keys: NDArray[np.uint64] | None = None) -> None:
        """Start new episodes: place the agents and spawn the obstacles.

        :param seed: ``None`` (new keys from the batch's Generator, or fresh
            episode keys derived from the old ones on later resets), an ``int``
            (reseeds the batch's Generator) or one ``int`` per reset world (world
            ``i`` then matches a single env reset with ``seed[i]``).
        :param indices: which worlds to reset (bool mask or index array); all if None.
        :param start: the agent's start cell for every reset world, an ``(M, 2)``
            array of cells, or ``None`` for the world's start cell.
        :param keys: explicit 64-bit keys for the reset worlds (overrides ``seed``).
        """
        if indices is None:
            idx = np.arange(self.n, dtype=np.int64)
        else:
            raw = np.asarray(indices)
            idx = (np.flatnonzero(raw) if raw.dtype == np.bool_ else raw).astype(np.int64)
        m = idx.size
        if m == 0:
            return
        if keys is not None:
            self.keys[idx] = np.asarray(keys, dtype=np.uint64)
        elif seed is not None and not isinstance(seed, int | np.integer):
            seeds = list(seed)
            if len(seeds) != m:
                raise ValueError(f"{len(seeds)} seeds for {m} worlds")
            self.keys[idx] = np.concatenate(
                [key_from_generator(np.random.default_rng(int(s))) for s in seeds])
        elif seed is not None or not self._seeded:
            if seed is not None:
                self.rng = np.random.default_rng(int(seed))
            self.keys[idx] = key_from_generator(self.rng, m)
        else:
            with np.errstate(over="ignore"):
                self.keys[idx] = _mix(self.keys[idx] ^ _RESEED_SALT
                                      ^ (self.episodes[idx] * _GOLDEN))
        self._seeded = True
        self.draws[idx] = 0
        self.steps[idx] = 0
        self.episodes[idx] += np.uint64(1)
        if start is None:
            self.agent[idx] = self.flat(self.world.start)
        else:
            s = np.asarray(start, dtype=np.int64)
            flat = self.flat_many(s)
            if not np.all(self._open[flat]):
                raise MoprlError("an agent start cell is a wall")
            self.agent[idx] = flat
        self._spawn(idx)

    def _spawn(self, idx: NDArray[np.int64]) -> None:
        """Spawn obstacles uniformly on the free cells of their rooms (distinct cells,
        never on the agent)."""
        keys = self.keys[idx] ^ _SPAWN_SALT
        agent = self.agent[idx]
        placed = np.zeros((idx.size, self.k), dtype=np.int64)
        for j in range(self.k):
            cells = self._room_cells[int(self.obstacle_rooms[j])]
            avail = cells[None, :] != agent[:, None]
            if j:
                avail &= ~(cells[None, :, None] == placed[:, None, :j]).any(axis=2)
            count = avail.sum(axis=1)
            if np.any(count == 0):
                room = self.world.room_labels[int(self.obstacle_rooms[j])]
                raise MoprlError(f"room {room} has no free cell left for obstacle {j}")
            u = uniform(keys, np.full(idx.size, j, dtype=np.uint64))
            pick = np.minimum((u * count).astype(np.int64), count - 1)
            choice = np.argmax(np.cumsum(avail, axis=1) > pick[:, None], axis=1)
            placed[:, j] = cells[choice]
        self.obstacles[idx] = placed

    # ------------------------------------------------------------------- step
    def move_obstacles(self, active: NDArray[np.bool_] | None = None) -> None:
        """Move every obstacle of the active worlds once (rule 1 of the module doc)."""
        if self.k == 0:
            return
        idx = np.arange(self.n) if active is None else np.flatnonzero(active)
        if idx.size == 0:
            return
        obs = self.obstacles[idx]
        agent = self.agent[idx]
        keys = self.keys[idx]
        draws = self.draws[idx]
        rows = np.arange(idx.size)
        for j in range(self.k):
            cand = obs[:, j, None] + self.offsets[None, :]
            ok = self._free[cand] & (cand != agent[:, None])
            ok &= ~(cand[:, :, None] == obs[:, None, :]).any(axis=2)
            count = ok.sum(axis=1)
            u = uniform(keys, draws + np.uint64(j))
            pick = np.minimum((u * count).astype(np.int64), np.maximum(count - 1, 0))
            choice = np.argmax(np.cumsum(ok, axis=1) > pick[:, None], axis=1)
            obs[:, j] = np.where(count > 0, cand[rows, choice], obs[:, j])
        self.obstacles[idx] = obs
        self.draws[idx] = draws + np.uint64(self.k)

    def move_agents(self, actions: NDArray[np.int64],
                    active: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """Move the agents (rule 2); returns which active worlds collided."""
        actions = np.asarray(actions, dtype=np.int64)
        target = self.agent + self.offsets[actions]
        target = np.where(self._open[target], target, self.agent)
        collided = (target[:, None] == self.obstacles).any(axis=1) if self.k else \
            np.zeros(self.n, dtype=bool)
        if active is not None:
            collided &= active
            target = np.where(active, target, self.agent)
        self.agent = np.where(collided, self.agent, target)
        self.steps += 1 if active is None else active.astype(np.int64)
        return collided

    def step(self, actions: NDArray[np.int64] | Sequence[int],
             active: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """One step of every (active) world: obstacles, then agents.

        :param actions: one action (0 up, 1 right, 2 down, 3 left) per world.
        :param active: optional mask; inactive worlds do not change.
        :return: bool array (N,): whether the agent collided with an obstacle.
        """
        acts = np.asarray(actions, dtype=np.int64)
        if acts.shape != (self.n,):
            raise ValueError(f"expected {self.n} actions, got shape {acts.shape}")
        if np.any((acts < 0) | (acts > 3)):
            raise ValueError("actions must be 0 (up), 1 (right), 2 (down) or 3 (left)")
        self.move_obstacles(active)
        return self.move_agents(acts, active)

    # ---------------------------------------------------------- observations
    def grid_observation(self) -> NDArray[np.uint8]:
        """Full-grid encodings (N, H, W) with :class:`CellCode` values."""
        h, w = self._base.shape
        out = np.broadcast_to(self._base.ravel(), (self.n, h * w)).copy()
        rows = np.arange(self.n)
        if self.k:
            oxy = self.xy(self.obstacles)
            out[rows[:, None], oxy[..., 1] * w + oxy[..., 0]] = int(CellCode.OBSTACLE)
        axy = self.xy(self.agent)
        out[rows, axy[:, 1] * w + axy[:, 0]] = int(CellCode.AGENT)
        return out.reshape(self.n, h, w)
