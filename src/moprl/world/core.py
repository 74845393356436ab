"""The batched world core: N copies of one world stepped together in numpy.

Rules (docs/design.md, "Worlds"), applied to every world of the batch at once:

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

from collections.abc import Iterable, Sequence
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from moprl.errors import MoprlError

if TYPE_CHECKING:
    from moprl.world.spec import Cell, World

#: Action names by index; the moves are (dx, dy) in :data:`MOVES`.
ACTIONS: tuple[str, ...] = ("up", "right", "down", "left")
#: The (dx, dy) of each action in :data:`ACTIONS`; y grows downwards.
MOVES: tuple[tuple[int, int], ...] = ((0, -1), (1, 0), (0, 1), (-1, 0))

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_SPAWN_SALT = np.uint64(0xD1B54A32D192ED03)
_RESEED_SALT = np.uint64(0x8CB92BA72F3D8DD7)
_MASK64 = (1 << 64) - 1
_GOLDEN_INT, _M1_INT, _M2_INT = int(_GOLDEN), int(_M1), int(_M2)


class CellCode(IntEnum):
    """Integer codes of grid observations."""

    FLOOR = 0
    WALL = 1
    DOOR = 2
    LABEL = 3
    OBSTACLE = 4
    AGENT = 5
    GOAL = 6
    #: a cell of a subtask's rectangle excluded from its area (entering it fails)
    OUTSIDE = 7


def _mix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """SplitMix64 finaliser (bijective 64-bit mixing), elementwise."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def random_bits(keys: NDArray[np.uint64], counters: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """Uniform 53-bit integers from (key, counter) pairs, elementwise and reproducible."""
    # uint64 array arithmetic wraps modulo 2**64 (numpy warns only for scalars)
    return _mix(keys + (counters + np.uint64(1)) * _GOLDEN) >> np.uint64(11)


def uniform(keys: NDArray[np.uint64], counters: NDArray[np.uint64]) -> NDArray[np.float64]:
    """Uniform numbers in [0, 1) from (key, counter) pairs, elementwise and reproducible."""
    return random_bits(keys, counters).astype(np.float64) * (1.0 / 9007199254740992.0)


def key_from_generator(rng: np.random.Generator, size: int | None = None,
                       ) -> NDArray[np.uint64]:
    """Draw world keys from a seeded Generator."""
    return rng.integers(0, np.iinfo(np.uint64).max, size=1 if size is None else size,
                        dtype=np.uint64, endpoint=True)


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    """A read-only view of ``a``."""
    view = a.view()
    view.setflags(write=False)
    return view


def rooms_near(world: World, areas: Iterable[tuple[int, int, int, int]]) -> list[int]:
    """The rooms (indices into ``world.room_labels``) with a cell inside, or one step
    outside, one of the ``(x, y, w, h)`` rectangles: the obstacles an agent that
    stays in those rectangles (and fails as soon as it leaves them) can ever meet."""
    rooms: set[int] = set()
    for x, y, w, h in areas:  # the rectangle grown by one cell up, down, left, right
        for block in (world.room[max(0, y - 1):y + h + 1, x:x + w],
                      world.room[y:y + h, max(0, x - 1):x + w + 1]):
            rooms.update(int(r) for r in np.unique(block) if r >= 0)
    return sorted(rooms)


class WorldBatch:
    """N independent copies of a world, stepped together.

    :param world: the world to simulate.
    :param n: number of copies.
    :param seed: seed of the Generator that draws the worlds' keys at the first
        :meth:`reset` (an ``int``, a Generator, or ``None`` for fresh entropy).
    :param rooms: simulate only the obstacles of these rooms (indices into
        ``world.room_labels``; default: every room). Those obstacles move exactly as
        in the full batch (their random numbers do not depend on the others, and
        obstacles of different rooms never meet), so an agent that cannot get within
        one step of another room sees the same world at a fraction of the cost
        (:func:`rooms_near`).

    Attributes (all numpy arrays over the batch): ``agent`` (N,) and ``obstacles``
    (N, K) flat padded cell indices (K: the simulated obstacles), ``steps`` (N,)
    steps since reset.
    """

    def __init__(self, world: World, n: int, seed: int | np.random.Generator | None = None,
                 *, rooms: Iterable[int] | None = None) -> None:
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
        every = np.asarray(world.obstacle_rooms)
        kept = np.ones(every.size, dtype=bool) if rooms is None else np.isin(
            every, np.fromiter(rooms, dtype=np.int64))
        #: room index of every simulated obstacle (all of the world's by default)
        self.obstacle_rooms = every[kept]
        self.k = int(self.obstacle_rooms.size)
        # Each obstacle's random numbers are keyed by its index among all of the
        # world's obstacles, and each step advances the counters by their total, so a
        # batch restricted to some rooms moves those rooms' obstacles exactly as the
        # full batch does (obstacles of different rooms never interact).
        self._k_all = int(every.size)
        # spawn tables: the free cells of every room with obstacles, grouped by room
        # (counters and sort bands as in the full table, for the same reason)
        cells_all, group, take, counter = [], [], [], []
        offset = full = 0
        for g, r in enumerate(np.unique(every)):
            ys, xs = np.nonzero((world.room == r) & world.free_cells)
            if np.any(self.obstacle_rooms == r):
                cells_all.append((ys + 1) * self.pw + xs + 1)
                group.append(np.full(ys.size, 2.0 * g))
                take.append(offset + np.arange(int(np.count_nonzero(self.obstacle_rooms == r))))
                counter.append(full + np.arange(ys.size, dtype=np.uint64))
                offset += ys.size
            full += ys.size
        self._spawn_cells = np.concatenate(cells_all) if cells_all else np.zeros(0, np.int64)
        self._spawn_group = np.concatenate(group) if group else np.zeros(0)
        self._spawn_take = np.concatenate(take) if take else np.zeros(0, np.int64)
        self._spawn_counter = (np.concatenate(counter) if counter
                               else np.zeros(0, dtype=np.uint64))
        base = np.full((h, w), int(CellCode.FLOOR), dtype=np.uint8)
        base[world.labelled] = int(CellCode.LABEL)
        base[world.door] = int(CellCode.DOOR)
        base[world.wall] = int(CellCode.WALL)
        self._base = base
        # Lookup tables over flat padded cells: the cell each move leads to (index 4
        # = stay), for obstacles (any neighbour) and for the agent (walls block).
        p = (h + 2) * (w + 2)
        cells = np.arange(p, dtype=np.int64)
        inner = np.zeros((h + 2, w + 2), dtype=bool)
        inner[1:-1, 1:-1] = True
        inner_flat = inner.ravel()
        nbr = np.empty((p, 5), dtype=np.int64)
        for a, off in enumerate(self.offsets):
            nbr[:, a] = np.where(inner_flat, cells + off, cells)
        nbr[:, 4] = cells
        self._nbr = nbr
        self._agent_to = np.where(self._open[nbr[:, :4]], nbr[:, :4], cells[:, None])
        # passes: obstacles of different rooms never interact, so the j-th obstacle
        # of every room moves in pass j (same result as moving them one by one).
        rank = np.zeros(self.k, dtype=np.int64)
        for j in range(1, self.k):
            if self.obstacle_rooms[j] == self.obstacle_rooms[j - 1]:
                rank[j] = rank[j - 1] + 1
        self._passes = [np.flatnonzero(rank == r) for r in range(int(rank.max(initial=-1)) + 1)]
        # choice tables over the 16 masks of allowed moves (bit a = move a allowed)
        masks = np.arange(16)
        bits = (masks[:, None] >> np.arange(4)[None, :]) & 1
        self._popcount = bits.sum(axis=1).astype(np.uint64)
        sel = np.full((16, 5), 4, dtype=np.int64)
        for m in range(16):
            allowed = np.flatnonzero(bits[m])
            sel[m, : allowed.size] = allowed
        self._select = sel
        self._nbr4 = np.ascontiguousarray(nbr[:, :4])
        self._obstacle_counter = np.flatnonzero(kept).astype(np.uint64)
        self._free_tiled = np.tile(self._free, n)
        self._row_off = np.arange(0, n * p, p, dtype=np.int64)
        # plain-Python copies for the single-world fast path (built on its first use:
        # a Python loop over every cell, 30 ms for a 61 x 61 map)
        self._py_free_nbrs: list[tuple[int, ...]] | None = None
        self._py_agent_to: list[tuple[int, ...]] = []
        self._counters_py = self._obstacle_counter.tolist()
        self.agent = np.full(n, self.flat(world.start), dtype=np.int64)
        self.obstacles = np.zeros((n, self.k), dtype=np.int64)
        self.keys = np.zeros(n, dtype=np.uint64)
        self.draws = np.zeros(n, dtype=np.uint64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.uint64)
        self._seeded = False

    # ------------------------------------------------------------- conversion
    # ------------------------------------------------ read-only tables (public API)
    @property
    def obstacle_ids(self) -> NDArray[np.int64]:
        """Each column of :attr:`obstacles`: its index among the world's obstacles."""
        return self._obstacle_counter.astype(np.int64)

    @property
    def open_cells(self) -> NDArray[np.bool_]:
        """Per flat padded cell (``(y + 1) * pw + x + 1``): not a wall (read only)."""
        return _readonly(self._open)

    @property
    def neighbours(self) -> NDArray[np.int64]:
        """``(cells, 4)``: the flat padded cell each move (up, right, down, left)
        leads to, walls included (the padding ring maps to itself; read only)."""
        return _readonly(self._nbr4)

    @property
    def agent_moves(self) -> NDArray[np.int64]:
        """``(cells, 4)``: where the agent ends for each move (it stays where a wall
        blocks it; read only)."""
        return _readonly(self._agent_to)

    @property
    def static_codes(self) -> NDArray[np.uint8]:
        """``(H, W)`` cell codes without agent and obstacles: walls, floor, doors,
        labelled cells (:class:`CellCode`; read only)."""
        return _readonly(self._base)

    def reseed(self, seed: int) -> None:
        """Draw the next reset's episode keys from a new Generator seeded ``seed``
        (as ``reset(seed=seed)`` would, without resetting now)."""
        self.rng = np.random.default_rng(seed)
        self._seeded = False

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
            self.keys[idx] = _mix(self.keys[idx] ^ _RESEED_SALT ^ (self.episodes[idx] * _GOLDEN))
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
        """Spawn obstacles uniformly on the free cells of their rooms: distinct cells,
        never the agent's (uniform sampling without replacement: the cells of each
        room sorted by a random key, the agent's cell last, the first ones taken)."""
        if self.k == 0:
            return
        keys = self.keys[idx] ^ _SPAWN_SALT
        u = uniform(keys[:, None], self._spawn_counter[None, :])
        u += self._spawn_group[None, :]
        # the agent's cell last within its room's band [2g, 2g + 2) (keys are in [0, 1))
        u[self._spawn_cells[None, :] == self.agent[idx][:, None]] += 1.0
        order = np.argsort(u, axis=1, kind="stable")
        picked = self._spawn_cells[order[:, self._spawn_take]]
        agent_taken = (picked == self.agent[idx][:, None]).any(axis=1)
        if agent_taken.any():
            j = int(np.argmax((picked == self.agent[idx][:, None]).any(axis=0)))
            room = self.world.room_labels[int(self.obstacle_rooms[j])]
            raise MoprlError(f"room {room} has no free cell left for obstacle {j} "
                             "besides the agent's")
        self.obstacles[idx] = picked

    # ------------------------------------------------------------------- step
    def move_obstacles(self, active: NDArray[np.bool_] | None = None) -> None:
        """Move every obstacle of the active worlds once (rule 1 of the module doc)."""
        if self.k == 0:
            return
        if active is None:
            idx = None
            obs, agent, keys, draws = self.obstacles, self.agent, self.keys, self.draws
        else:
            idx = np.flatnonzero(active)
            if idx.size == 0:
                return
            obs, agent = self.obstacles[idx], self.agent[idx]
            keys, draws = self.keys[idx], self.draws[idx]
        m, p = obs.shape[0], self._free.size
        bits = random_bits(keys[:, None], draws[:, None] + self._obstacle_counter)
        # free[w * p + c]: cell c of world w may be entered (free and not occupied)
        row_off = self._row_off[:m]
        free = self._free_tiled[: m * p].copy()
        free[obs + row_off[:, None]] = False
        free[agent + row_off] = False
        for sel in self._passes:
            pos = obs[:, sel]
            cand = self._nbr4[pos] + row_off[:, None, None]
            ok = free[cand]
            # the four allowed-move flags (bytes 0/1) as a 4-bit mask, in one multiply
            mask = (ok.view(np.uint32)[..., 0] * np.uint32(0x01020408)) >> np.uint32(24)
            # uniform choice among the allowed moves: floor(bits * count / 2**53), exact
            r = (bits[:, sel] * self._popcount[mask]) >> np.uint64(53)
            new = self._nbr[pos, self._select[mask, r]]
            free[pos + row_off[:, None]] = True
            free[new + row_off[:, None]] = False
            obs[:, sel] = new
        if idx is None:
            self.draws = draws + np.uint64(self._k_all)
        else:
            self.obstacles[idx] = obs
            self.draws[idx] = draws + np.uint64(self._k_all)

    def move_agents(self, actions: NDArray[np.int64],
                    active: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """Move the agents (rule 2); returns which active worlds collided."""
        target = self._agent_to[self.agent, actions]
        collided: NDArray[np.bool_] = (
            (target[:, None] == self.obstacles).any(axis=1) if self.k
            else np.zeros(self.n, dtype=bool))
        if active is not None:
            collided &= active
            target = np.where(active, target, self.agent)
            self.steps += active
        else:
            self.steps += 1
        self.agent = np.where(collided, self.agent, target)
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
        if acts.min() < 0 or acts.max() > 3:
            raise ValueError("actions must be 0 (up), 1 (right), 2 (down) or 3 (left)")
        self.move_obstacles(active)
        return self.move_agents(acts, active)

    def _python_tables(self) -> None:
        """The plain-Python tables of :meth:`step_one`: each cell's free neighbours
        and the agent's move targets."""
        self._py_free_nbrs = [tuple(int(c) for c in row[:4] if self._free[c])
                              for row in self._nbr]
        self._py_agent_to = [tuple(int(v) for v in row) for row in self._agent_to]

    def step_one(self, i: int, action: int) -> bool:
        """Step world ``i`` alone with plain Python scalars (same rules and random
        numbers as :meth:`step`; much faster than numpy for a single world).

        :return: whether the agent collided.
        """
        if not 0 <= action <= 3:
            raise ValueError("actions must be 0 (up), 1 (right), 2 (down) or 3 (left)")
        obs = self.obstacles[i].tolist()
        agent = int(self.agent[i])
        key = int(self.keys[i])
        draw = int(self.draws[i])
        if self._py_free_nbrs is None:
            self._python_tables()
        free_nbrs = self._py_free_nbrs
        assert free_nbrs is not None
        for i_obs, (j, pos) in enumerate(zip(self._counters_py, obs, strict=True)):
            options = [c for c in free_nbrs[pos] if c != agent and c not in obs]
            if options:
                z = (key + (draw + j + 1) * _GOLDEN_INT) & _MASK64
                z = ((z ^ (z >> 30)) * _M1_INT) & _MASK64
                z = ((z ^ (z >> 27)) * _M2_INT) & _MASK64
                obs[i_obs] = options[(((z ^ (z >> 31)) >> 11) * len(options)) >> 53]
        target = self._py_agent_to[agent][action]
        collided = target in obs
        self.obstacles[i] = obs
        self.draws[i] = draw + self._k_all
        self.steps[i] += 1
        if not collided:
            self.agent[i] = target
        return collided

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
