"""MuJoCo's PointMaze (Gymnasium-Robotics) as a batched domain: :class:`PointMazeDomain`.

The ball of Gymnasium-Robotics' ``PointMaze_*-v3`` environments, simulated by MuJoCo
with the environment's own model (its XML, built by ``gymnasium_robotics`` for the
map) and its own step rule, for ``n`` episodes at once (their states rows of one
array, stepped by one call of MuJoCo's ``rollout``; the contact solver's warm start
off). Needs the ``robotics`` extra (``pip install "moprl[robotics]"``, which brings
``gymnasium-robotics`` and ``mujoco``); see ``docs/pointmaze.md``.

- **Map**: rows of characters, one per maze cell: ``1`` (or ``#``) a wall, ``0`` (or
  ``.``) a free cell, a lower-case letter a free cell labelled with that atom, ``S``
  the free cell the controller's episodes start in. Cell ``(row, col)`` has its
  centre at ``x = col + 0.5 - width / 2``, ``y = height / 2 - row - 0.5`` (metres;
  cells are 1 m, as in PointMaze).
- **State and dynamics** (PointMaze's): position and velocity of a ball of radius
  0.1 m under a force ``100 * a`` newtons, ``a`` in ``[-1, 1]^2`` (clipped); before
  each MuJoCo step of 0.01 s the velocity is clipped to ``[-5, 5]`` m/s per axis; the
  walls are MuJoCo geoms the ball bounces off. One domain step is one environment step.
- **Places** (the high-level model's vertices): the labelled cells (named by their
  atom), the start cell (``start``) and every junction (a free cell with three or
  four free neighbours; named ``r<row>c<col>``). The ball is *at* a place while it is
  within 0.3 m of the place's centre (PointMaze's own goal test says 0.45 m) and at
  most ``arrive_speed`` m/s fast: a subtask hands the ball over under control, not
  flying through (at 5 m/s the ball needs about 0.5 m to stop, and the next corridor
  may turn), and inside the disk the next subtask's placements cover (see
  ``docs/pointmaze.md`` for what the 0.45 m disk did).
- **Letters**: atom ``x`` holds while the ball is at the cell labelled ``x``; at most
  one at a time. (A ball flying through a labelled cell faster than
  ``arrive_speed`` is not at it; no subtask's corridor enters the cell of a place it
  does not start or end at, so a path that avoids a hazard never comes near it.)
- **Subtasks**: one per ordered pair of places joined by a corridor, a path of free
  cells that passes no other place (found by search from every place); its
  operation area is the corridor's cells (the ball fails on entering any other
  cell); its step cap ``steps_per_cell`` per cell of the corridor beyond the first,
  plus ``steps_per_cell``.
- **Placement**: a subtask's episode starts with the ball uniform within 0.3 m of its
  start place's centre and a velocity uniform in a disk of ``arrive_speed`` m/s (what
  a ball handed over by the previous subtask may carry; the pair measurement
  measures the real hand-over). The controller's episodes start at the start cell's centre
  plus PointMaze's reset noise (uniform in ±0.25 m per axis), at rest.
- **Observation** (metres and seconds, scaled to units of about one): the position
  from the start place's centre, the velocity / 5, the vector to the goal place's
  centre and, unless ``map_free``, the unit vector to the next cell centre of the
  corridor and the corridor's length left (what the map gives; the map-free variant
  sees the first three only). **Shaping**: the corridor's length left in steps at
  top speed (0.05 m a step); map-free: the straight distance to the goal's centre.
- **Failure**: none (a wall stops the ball; leaving the area ends a subtask).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.domains.base import Capabilities, DomainError, Letter, SubtaskSpec

Cell = tuple[int, int]

#: A subtask's placement: within this distance (m) of the start place's centre.
PLACE_RADIUS = 0.3
#: Reaching a place: within this distance (m) of its centre (PointMaze's goal test
#: says 0.45): the placements' disk, so every hand-over state is one the next subtask
#: trains from, and a ball there at ``arrive_speed`` can stop inside the cell.
REACH = PLACE_RADIUS
#: PointMaze's reset noise (m per axis) and its velocity clip (m/s per axis).
RESET_NOISE, VMAX = 0.25, 5.0
#: Metres per step at top speed (one MuJoCo step of 0.01 s at 5 m/s).
TOP_SPEED = VMAX * 0.01

_WALL, _FREE = frozenset("1#"), frozenset("0.")


def require_robotics() -> None:
    """Refuse (a :class:`~moprl.domains.base.DomainError` naming the extra) when
    Gymnasium-Robotics or MuJoCo is missing."""
    _robotics()


def _robotics() -> Any:
    try:
        import mujoco
        import mujoco.rollout
        with contextlib.redirect_stderr(io.StringIO()):  # a notice about Adroit's rewards
            import gymnasium_robotics
    except ImportError:
        raise DomainError("the PointMaze domain needs the robotics extra: pip install "
                          "\"moprl[robotics]\" (gymnasium-robotics and mujoco)") from None
    return gymnasium_robotics, mujoco


@dataclass(frozen=True)
class Maze:
    """A maze map (see the module's docstring for the characters).

    :param name: its name (runs carry it).
    :param rows: one string per row of cells, all of one length, the border walls.
    """

    name: str
    rows: tuple[str, ...]

    def __post_init__(self) -> None:
        if isinstance(self.rows, str):
            raise DomainError(f"maze {self.name}: rows must be a list of strings, not one "
                              "string")
        rows = tuple(self.rows)
        object.__setattr__(self, "rows", rows)
        if len(rows) < 3 or len({len(r) for r in rows}) != 1 or len(rows[0]) < 3:
            raise DomainError(f"maze {self.name}: give at least 3 rows of one length "
                              "(at least 3 cells each)")
        for r, row in enumerate(rows):
            for c, ch in enumerate(row):
                if not (ch in _WALL or ch in _FREE or ch == "S" or ch.islower()):
                    raise DomainError(f"maze {self.name}: row {r}, column {c}: {ch!r} is "
                                      "not 1/#, 0/., S or a lower-case atom letter")
                border = r in (0, len(rows) - 1) or c in (0, len(row) - 1)
                if border and ch not in _WALL:
                    raise DomainError(f"maze {self.name}: row {r}, column {c} is on the "
                                      "border and must be a wall")
        letters = [ch for row in rows for ch in row if ch.islower()]
        twice = sorted({ch for ch in letters if letters.count(ch) > 1})
        if twice:
            raise DomainError(f"maze {self.name}: atoms {twice} label more than one cell")
        if sum(row.count("S") for row in rows) != 1:
            raise DomainError(f"maze {self.name}: mark exactly one start cell S")

    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    def free(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.height and 0 <= c < self.width and self.rows[r][c] not in _WALL

    def neighbours(self, cell: Cell) -> list[Cell]:
        r, c = cell
        return [n for n in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)) if self.free(n)]

    @cached_property
    def labels(self) -> dict[str, Cell]:
        """Atom -> its cell."""
        return {ch: (r, c) for r, row in enumerate(self.rows)
                for c, ch in enumerate(row) if ch.islower()}

    @cached_property
    def start(self) -> Cell:
        return next((r, c) for r, row in enumerate(self.rows)
                    for c, ch in enumerate(row) if ch == "S")

    def centre(self, cell: Cell) -> NDArray[np.float64]:
        """The centre of a cell (x, y) in metres (PointMaze's coordinates)."""
        r, c = cell
        return np.array([c + 0.5 - self.width / 2, self.height / 2 - r - 0.5])

    def binary(self) -> list[list[int]]:
        """The map as PointMaze's rows of 0 (free) and 1 (wall)."""
        return [[1 if ch in _WALL else 0 for ch in row] for row in self.rows]

    @cached_property
    def places(self) -> dict[str, Cell]:
        """Every place: the labelled cells (by atom), the start, the junctions."""
        out: dict[str, Cell] = {"start": self.start}
        out.update(self.labels)
        taken = set(out.values())
        for r in range(self.height):
            for c in range(self.width):
                cell = (r, c)
                if self.free(cell) and cell not in taken and len(self.neighbours(cell)) >= 3:
                    out[f"r{r}c{c}"] = cell
        return out

    def corridors(self) -> list[tuple[str, str, tuple[Cell, ...]]]:
        """Per ordered pair of places joined by a path of free cells through no other
        place, the shortest such path (ties: the first found searching up, right,
        down, left)."""
        at = {cell: name for name, cell in self.places.items()}
        out = []
        for name, cell in self.places.items():
            back: dict[Cell, Cell | None] = {cell: None}
            queue = deque([cell])
            while queue:
                cur = queue.popleft()
                for nxt in self.neighbours(cur):
                    if nxt in back:
                        continue
                    back[nxt] = cur
                    if nxt in at:  # another place: a corridor ends here
                        path = [nxt]
                        while back[path[-1]] is not None:
                            path.append(back[path[-1]])  # type: ignore[arg-type]
                        out.append((name, at[nxt], tuple(reversed(path))))
                    else:
                        queue.append(nxt)
        return out


#: PointMaze's maps (gymnasium_robotics.envs.maze.maps) with moprl's labels and start.
MAZES: dict[str, Maze] = {
    "pointmaze-umaze": Maze("pointmaze-umaze", (
        "11111",
        "1a001",
        "11101",
        "1S0b1",
        "11111")),
    "pointmaze-medium": Maze("pointmaze-medium", (
        "11111111",
        "1a0110b1",
        "10010001",
        "11000111",
        "10010001",
        "10100101",
        "1S0010c1",
        "11111111")),
    "pointmaze-large": Maze("pointmaze-large", (
        "111111111111",
        "1a00010000b1",
        "101101010101",
        "100000010001",
        "101111011101",
        "1001010h00e1",
        "110101010111",
        "1S01d00100c1",
        "111111111111")),
}

#: The large maze's tasks, of growing length (docs/pointmaze.md): reach, sequence,
#: choice, reach while avoiding the hazard h, and five stages.
PHI: dict[str, str] = {
    "phi1": "F b",
    "phi2": "F (a & F b)",
    "phi3": "F ((a | d) & F c)",
    "phi4": "F c & G !h",
    "phi5": "F (a & F (b & F (e & F (c & F d))))",
}

#: One line per built-in PointMaze map (for ``moprl worlds``).
DESCRIPTIONS = {
    "pointmaze-umaze": "PointMaze's U-maze (MuJoCo ball; robotics extra): goals a, b",
    "pointmaze-medium": "PointMaze's medium maze (MuJoCo ball; robotics extra): goals a, b, c",
    "pointmaze-large": "PointMaze's large maze (MuJoCo ball; robotics extra): goals a-e, "
                       "hazard h; tasks phi1-phi5",
}


class PointMazeDomain:
    """A maze of Gymnasium-Robotics' PointMaze as a :class:`~moprl.domains.base.Domain`.

    :param maze: the map (:data:`MAZES` holds PointMaze's own with labels), or rows of
        characters for one of yours.
    :param steps_per_cell: a subtask's step cap per corridor cell (see the module).
    :param arrive_speed: the largest speed (m/s) at which the ball reaches a place
        (and the largest a subtask's placement gives it).
    :param only: keep only these subtask names (``None``: all).
    :param map_free: a policy sees only its position, velocity and the vector to the
        goal, and the shaping is the straight distance to the goal (no corridor).
    """

    capabilities = Capabilities()

    def __init__(self, maze: Maze | Sequence[str] = MAZES["pointmaze-large"],
                 steps_per_cell: int = 40, arrive_speed: float = 2.5,
                 only: Iterable[str] | None = None, map_free: bool = False) -> None:
        self.maze = maze if isinstance(maze, Maze) else Maze("pointmaze", tuple(maze))
        if steps_per_cell < 1:
            raise DomainError("steps_per_cell must be at least 1")
        if not 0.0 < arrive_speed <= VMAX:
            raise DomainError(f"arrive_speed must be in (0, {VMAX}] m/s")
        if isinstance(only, str):
            raise DomainError(f"only must be a collection of subtask names, not the string "
                              f"{only!r} (for one subtask: [{only!r}])")
        self.steps_per_cell = int(steps_per_cell)
        self.arrive_speed = float(arrive_speed)
        self.map_free = bool(map_free)
        self.atoms: tuple[str, ...] = tuple(sorted(self.maze.labels))
        self._atom_index = {a: i for i, a in enumerate(self.atoms)}
        made = self.maze.corridors()
        names = [f"{a}->{b}" for a, b, _ in made]
        keep = None if only is None else frozenset(only)
        if keep is not None:
            unknown = sorted(keep - set(names))
            if unknown:
                raise DomainError(f"only: no subtask named {', '.join(map(repr, unknown))} "
                                  f"in maze {self.maze.name!r}")
        self._paths: dict[str, tuple[Cell, ...]] = {}
        specs = []
        for (a, b, path), name in zip(made, names, strict=True):
            if keep is not None and name not in keep:
                continue
            self._paths[name] = path
            before = self._letter_of(a)  # at the start place, then at no place
            specs.append(SubtaskSpec(
                name, a, b, self._letter_of(b), before,
                (frozenset(), before) if before else (frozenset(),),
                self.steps_per_cell * len(path), "corridor " + "-".join(
                    f"r{r}c{c}" for r, c in path)))
        if not specs:
            raise DomainError(f"maze {self.maze.name!r}: no subtask (only selects none, or "
                              "no two places are joined)")
        self.subtasks: tuple[SubtaskSpec, ...] = tuple(specs)
        gr, mujoco = _robotics()
        from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

        env = PointMazeEnv(maze_map=self.maze.binary(), continuing_task=False)
        self.model = env.point_env.model
        # Gymnasium-Robotics writes the maze's XML to the temporary directory itself
        # (beside the TemporaryDirectory it means) and never removes it: one file per
        # domain built. The model is loaded; the file is not needed again.
        with contextlib.suppress(OSError, AttributeError, TypeError):
            os.unlink(env.tmp_xml_file_path)
        # the contact solver starts from zero, not from the last step's solution: the
        # batch's rollout then is PointMaze's step (bit for bit with the environment on
        # this model; within 1e-9 m of the environment's own over 1,000 steps, tests)
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
        full = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        if (self.model.nq, self.model.nv, full) != (2, 2, 5):
            raise DomainError("PointMaze's ball is not the two-joint ball moprl knows: this "
                              f"gymnasium-robotics ({getattr(gr, '__version__', '?')}) is "
                              "not supported")
        self._mujoco = mujoco
        self.versions = (str(mujoco.__version__), str(getattr(gr, "__version__", "?")))
        for cell in self.maze.places.values():  # our coordinates are the maze's
            if not np.allclose(env.maze.cell_rowcol_to_xy(np.array(cell)),
                               self.maze.centre(cell)):
                raise DomainError("PointMaze's cell coordinates differ from moprl's: this "
                                  f"gymnasium-robotics ({self.versions[1]}) is not supported")
        env.close()

    def _letter_of(self, place: str) -> Letter:
        return frozenset({place}) if place in self.maze.labels else frozenset()

    @property
    def name(self) -> str:
        return self.maze.name + ("-map-free" if self.map_free else "")

    @property
    def start(self) -> str:
        return "start"

    @property
    def start_letter(self) -> Letter:
        return frozenset()

    @property
    def letters(self) -> tuple[Letter, ...]:
        return (frozenset(), *tuple(frozenset({a}) for a in self.atoms))

    def corridor(self, subtask: SubtaskSpec | str) -> tuple[Cell, ...]:
        """The cells of a subtask's corridor, from its start place to its goal place."""
        return self._paths[subtask if isinstance(subtask, str) else subtask.name]

    def episodes(self, n: int, seed: int | np.random.Generator | None) -> PointMazeEpisodes:
        return PointMazeEpisodes(self, n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """See :class:`PointMazeEpisodes.observe` (9 numbers; 6 map-free)."""
        return spaces.Box(-np.inf, np.inf, (6 if self.map_free else 9,), dtype=np.float32)

    def action_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """PointMaze's: the force along x and y, each in ``[-1, 1]``."""
        return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def fingerprint(self) -> str:
        """SHA-256 over the map, the settings, the subtasks and the versions of MuJoCo
        and Gymnasium-Robotics (their dynamics and model)."""
        parts = (self.maze.name, self.maze.rows, self.steps_per_cell, self.arrive_speed,
                 self.map_free, REACH, PLACE_RADIUS, self.versions, "no warm start",
                 [s.to_json() for s in self.subtasks])
        return hashlib.sha256(repr(parts).encode()).hexdigest()


class PointMazeEpisodes:
    """``n`` balls in a :class:`PointMazeDomain`'s maze: MuJoCo's state of each (time,
    position, velocity) a row of :attr:`state`, stepped together by one rollout.

    :param domain: the domain.
    :param n: number of episodes.
    :param seed: seed of the placements.
    """

    def __init__(self, domain: PointMazeDomain, n: int,
                 seed: int | np.random.Generator | None) -> None:
        if n < 1:
            raise ValueError("a batch needs at least one episode")
        self.domain = domain
        self.n = n
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        model = domain.model
        self._model = model
        self._rollout = domain._mujoco.rollout.Rollout(nthread=0)
        self._scratch = domain._mujoco.MjData(model)
        # one row per ball: time, position, velocity (MuJoCo's full physics state)
        self.state = np.zeros((n, 1 + model.nq + model.nv))
        self.pos = self.state[:, 1:3]  # views: a step writes the rows of the state
        self.vel = self.state[:, 3:5]
        maze = domain.maze
        self._centres = {name: maze.centre(cell) for name, cell in maze.places.items()}
        self._label_centres = np.array([maze.centre(maze.labels[a]) for a in domain.atoms]
                                       ).reshape(-1, 2)
        self._cache: dict[str, tuple[NDArray[Any], ...]] = {}

    def _set(self, i: int | NDArray[np.int64], pos: NDArray[np.float64],
             vel: NDArray[np.float64]) -> None:
        """Put ball(s) ``i`` at ``pos`` with ``vel``, the clock and the rest zeroed."""
        self.state[i] = 0.0
        self.pos[i], self.vel[i] = pos, vel

    def reset(self, at: SubtaskSpec | None = None,
              indices: NDArray[np.int64] | None = None) -> None:
        """At rest at the start cell with PointMaze's reset noise (``at=None``), or
        placed in ``at``'s start place with a velocity (see the module)."""
        idx = np.arange(self.n) if indices is None else np.asarray(indices)
        k = idx.size
        if at is None:
            pos = self._centres["start"] + self.rng.uniform(-RESET_NOISE, RESET_NOISE, (k, 2))
            vel = np.zeros((k, 2))
        else:
            pos = self._centres[at.start] + _disk(self.rng, k, PLACE_RADIUS)
            vel = _disk(self.rng, k, self.domain.arrive_speed)
        self._set(idx, pos, vel)

    def step(self, actions: NDArray[np.float64], active: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """PointMaze's step for each active ball: clip the action to ``[-1, 1]`` and the
        velocity to ``[-5, 5]``, then one MuJoCo step; nothing fails."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.n, 2), -1.0, 1.0)
        live = np.flatnonzero(active)
        if live.size:
            # PointMaze clips the velocity and runs mj_forward before each step; with
            # the solver's warm start off (the domain's model) that forward pass
            # leaves nothing mj_step uses, so the clip alone and one rollout of
            # every live ball give the environment's states (tests)
            rows = self.state[live]  # a copy
            np.clip(rows[:, 3:5], -VMAX, VMAX, out=rows[:, 3:5])
            out, _ = self._rollout.rollout(self._model, self._scratch, rows,
                                           a[live][:, None, :], nstep=1)
            self.state[live] = out[:, 0, :]
        return np.zeros(self.n, dtype=bool)

    def _slow(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = np.linalg.norm(self.vel, axis=1) <= self.domain.arrive_speed
        return out

    def letters(self) -> NDArray[np.uint64]:
        """The atom of the labelled cell the ball is at (within :data:`REACH` of its centre,
        at most ``arrive_speed`` fast), if any."""
        out = np.zeros(self.n, dtype=np.uint64)
        if len(self._label_centres):
            dist = np.linalg.norm(self.pos[:, None, :] - self._label_centres[None], axis=2)
            near = (dist <= REACH) & self._slow()[:, None]
            which = near.argmax(axis=1)
            hit = near.any(axis=1)
            out[hit] = np.uint64(1) << which[hit].astype(np.uint64)
        return out

    def cells(self) -> NDArray[np.int64]:
        """Each ball's cell (row, col)."""
        maze = self.domain.maze
        col = np.floor(self.pos[:, 0] + maze.width / 2).astype(np.int64)
        row = np.floor(maze.height / 2 - self.pos[:, 1]).astype(np.int64)
        return np.stack([row, col], axis=1)

    def _geo(self, subtask: SubtaskSpec) -> tuple[NDArray[Any], ...]:
        """A subtask's corridor: a table cell -> index on the corridor (-1 off it), the
        cell centres, the length left from each centre, its start and goal centres."""
        got = self._cache.get(subtask.name)
        if got is None:
            maze = self.domain.maze
            path = self.domain.corridor(subtask)
            table = np.full((maze.height, maze.width), -1, dtype=np.int64)
            for k, (r, c) in enumerate(path):
                table[r, c] = k
            centres = np.array([maze.centre(cell) for cell in path])
            rest = np.arange(len(path) - 1, -1, -1, dtype=np.float64)  # 1 m per cell
            got = (table, centres, rest, centres[0], centres[-1])
            self._cache[subtask.name] = got
        return got

    def _index(self, subtask: SubtaskSpec) -> NDArray[np.int64]:
        table = self._geo(subtask)[0]
        rc = self.cells()
        maze = self.domain.maze
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < maze.height) & (rc[:, 1] >= 0) & (
            rc[:, 1] < maze.width)
        out = np.full(self.n, -1, dtype=np.int64)
        out[ok] = table[rc[ok, 0], rc[ok, 1]]
        return out

    def _ahead(self, subtask: SubtaskSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per ball, the next cell centre of the corridor and the length left after it
        (off the corridor: from the start)."""
        _, centres, rest = self._geo(subtask)[:3]
        k = np.minimum(np.maximum(self._index(subtask), 0) + 1, len(centres) - 1)
        return centres[k], rest[k]

    def observe(self, subtask: SubtaskSpec, idx: NDArray[np.int64]) -> NDArray[np.float32]:
        """Per ball: position from the start place's centre (m), velocity / 5, vector to
        the goal's centre (m); unless map-free, the unit vector to the corridor's next
        cell centre and the corridor's length left / 10 (m)."""
        i = np.asarray(idx)
        start, goal = self._geo(subtask)[3:5]
        p = self.pos[i]
        parts = [p - start, self.vel[i] / VMAX, goal - p]
        if not self.domain.map_free:
            way, rest = self._ahead(subtask)
            to = way[i] - p
            norm = np.linalg.norm(to, axis=1, keepdims=True)
            parts += [to / np.maximum(norm, 1e-9), (norm + rest[i][:, None]) / 10.0]
        return np.concatenate(parts, axis=1).astype(np.float32)

    def reached(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """Within :data:`REACH` of the goal place's centre, at most ``arrive_speed`` fast."""
        out: NDArray[np.bool_] = (np.linalg.norm(self.pos - self._geo(subtask)[4], axis=1)
                                  <= REACH) & self._slow()
        return out

    def inside(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """In a cell of the corridor."""
        out: NDArray[np.bool_] = self._index(subtask) >= 0
        return out

    def distance(self, subtask: SubtaskSpec) -> NDArray[np.float64]:
        """Steps at top speed to the goal's centre along the corridor; map-free: the
        straight distance, in the same unit."""
        if self.domain.map_free:
            straight: NDArray[np.float64] = np.linalg.norm(
                self._geo(subtask)[4] - self.pos, axis=1) / TOP_SPEED
            return straight
        way, rest = self._ahead(subtask)
        out: NDArray[np.float64] = (np.linalg.norm(way - self.pos, axis=1) + rest) / TOP_SPEED
        return out

    def snapshot(self, i: int) -> list[float]:
        """The ball's position (x, y) in metres."""
        return [float(v) for v in self.pos[i]]


def _disk(rng: np.random.Generator, k: int, radius: float) -> NDArray[np.float64]:
    """``k`` points uniform in a disk of ``radius`` around the origin."""
    r = radius * np.sqrt(rng.random(k))
    t = rng.random(k) * 2 * np.pi
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def describe(mazes: Mapping[str, Maze] = MAZES) -> dict[str, str]:
    """The built-in maps with one line each."""
    return {name: DESCRIPTIONS.get(name, name) for name in mazes}


def plot_maze(maze: Maze, out: str | Path, *, trajectory: Sequence[Sequence[float]] = (),
              force: bool = False) -> None:
    """Draw a maze as a PNG: walls, the corridors between places (grey), the junctions
    (dots), the labelled cells (their atoms), the start, and optionally a ball's
    trajectory of ``(x, y)`` points (blue).

    :param maze: the map.
    :param out: the PNG file.
    :param trajectory: positions in metres (a run's ``snapshot`` sequence).
    :param force: overwrite a file moprl did not write (:func:`moprl.io.save_figure`).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from moprl.io import save_figure

    fig, ax = plt.subplots(figsize=(maze.width * 0.55, maze.height * 0.55))
    half_w, half_h = maze.width / 2, maze.height / 2
    for r in range(maze.height):
        for c in range(maze.width):
            if not maze.free((r, c)):
                ax.add_patch(Rectangle((c - half_w, half_h - r - 1), 1, 1,
                                           color="#404040"))
    for _, _, path in maze.corridors():
        xy = np.array([maze.centre(cell) for cell in path])
        ax.plot(xy[:, 0], xy[:, 1], color="#bbbbbb", lw=1.5, zorder=1)
    for name, cell in maze.places.items():
        x, y = maze.centre(cell)
        if name in maze.labels:
            colour = "#d62728" if name == "h" else "#2ca02c"
            ax.add_patch(Circle((x, y), REACH, color=colour, alpha=0.35, zorder=2))
            ax.text(x, y, name, ha="center", va="center", fontsize=12, weight="bold",
                    zorder=4)
        elif name == "start":
            ax.add_patch(Circle((x, y), REACH, color="#1f77b4", alpha=0.25, zorder=2))
            ax.text(x, y, "S", ha="center", va="center", fontsize=12, zorder=4)
        else:
            ax.plot([x], [y], "o", color="#777777", ms=4, zorder=3)
    if len(trajectory):
        t = np.asarray(trajectory, dtype=np.float64)
        ax.plot(t[:, 0], t[:, 1], color="#1f77b4", lw=1.2, zorder=5)
    ax.set_xlim(-half_w, half_w)
    ax.set_ylim(-half_h, half_h)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(maze.name)
    save_figure(fig, out, force)
    plt.close(fig)
