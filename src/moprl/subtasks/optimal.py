"""The exact optimum of a subtask: backward induction over agent x obstacle cells.

A subtask episode is a finite Markov decision process: the state is the agent's
cell and the cells of the obstacles that can matter (those of every room with a
cell inside the operation area; an obstacle of any other room can only be met
after leaving the area, which fails anyway). The dynamics are exactly the world
core's (:mod:`moprl.world.core`): each step the obstacles of a room move one
after another (obstacle 0 first), each uniformly among its free neighbour cells
not taken by another obstacle or the agent, staying put with none; then the
agent moves (walls block). Moving into an obstacle is a collision, moving onto a
cell outside the area (or onto an avoided cell) is leaving it; both fail, and
reaching the goal succeeds. Obstacles spawn uniformly, in order, on distinct free
cells of their room other than the agent's.

:func:`solve` runs finite-horizon backward induction with sparse transition
matrices (scipy): ``V_t(s) = max_a sum_{s'} P(s' | s, a) R_{t-1}(s')`` with
``t`` steps left, ``V_0 = 0``. The policy observes the state *before* the
obstacles move, as a learned policy does. Among the actions whose success is
within a relative ``1e-9`` of the best (ties), the one with the fewest expected
steps is taken: ``G_t(s) = E[steps * 1{success}]`` is propagated alongside, so
``cost = E[G] / E[V]`` over the spawn distribution is the mean steps of the
successful episodes of that success-optimal policy, the quantity a trained
policy's estimate reports.

The state space (agent cells x ordered obstacle placements) is checked against
``max_states`` (default :data:`MAX_STATES`) before anything is built; larger
subtasks (e.g. whole-grid areas with many obstacles) are refused with a message.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from moprl.defaults import MAX_STATES, SUBTASK_STEPS
from moprl.errors import MoprlError
from moprl.subtasks.env import in_area_mask
from moprl.subtasks.spec import Subtask, obstacle_rooms
from moprl.world.core import WorldBatch
from moprl.world.spec import Cell, World

#: Relative tolerance under which two actions' success probabilities are a tie.
TIE_TOLERANCE = 1e-9

#: Placement rows built at once when the obstacle moves are computed for several
#: blockers (each row grows to up to 4^k candidate moves on the way).
_ROWS = 100_000

#: States per block when transposing the per-action values (a blocked copy stays in
#: cache and is about 2.5x faster than one strided ``ascontiguousarray``).
_BLOCK = 2048


class TooLargeError(MoprlError):
    """The subtask's state space exceeds the bound."""


@dataclass(frozen=True)
class Optimum:
    """The best achievable performance of one subtask.

    :param subtask: the subtask.
    :param max_steps: the step cap the optimum is computed for.
    :param success: the best success probability within ``max_steps`` steps,
        averaged over the obstacles' spawn.
    :param cost: expected steps of the successful episodes of a success-optimal
        policy that breaks ties by fewer steps (``nan`` when success is 0).
    :param states: number of non-terminal states of the MDP.
    :param obstacles: number of obstacles in the model.
    """

    subtask: Subtask
    max_steps: int
    success: float
    cost: float | None
    states: int
    obstacles: int

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: the subtask's spec plus the optimum."""
        out = self.subtask.to_dict()
        out.update({"max_steps": self.max_steps, "success": self.success,
                    "cost": self.cost,
                    "states": self.states, "obstacles": self.obstacles})
        return out


@dataclass
class OptimalPolicy:
    """A success-optimal policy as a table: ``actions[t - 1, state]`` is the action
    with ``t`` steps left. :meth:`act` maps core states to actions, batched.

    :param actions: ``(max_steps, states)`` int8 action table.
    :param agent_index: flat padded cell -> agent index (-1 outside the model).
    :param obstacle_slots: which obstacles of the core are modelled, in order.
    :param local: per modelled obstacle, flat padded cell -> index in its room.
    :param radix: per modelled obstacle, its place value in the placement code.
    :param placement_index: placement code -> placement index (-1 impossible).
    :param placements: number of obstacle placements.
    """

    actions: NDArray[np.int8]
    agent_index: NDArray[np.int64]
    obstacle_slots: NDArray[np.int64]
    local: list[NDArray[np.int64]] = field(default_factory=list)
    radix: list[int] = field(default_factory=list)
    placement_index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(1, np.int64))
    placements: int = 1

    def state(self, agent: NDArray[np.int64], obstacles: NDArray[np.int64],
              obstacle_ids: NDArray[np.int64] | None = None) -> NDArray[np.int64]:
        """State indices of core states (``agent`` (N,), ``obstacles`` (N, K) flat
        cells; ``obstacle_ids``: each column's index among the world's obstacles, as
        :attr:`~moprl.world.core.WorldBatch.obstacle_ids`; default: all, in order)."""
        code = np.zeros(agent.shape[0], dtype=np.int64)
        slots = self.obstacle_slots.tolist()
        if obstacle_ids is not None:
            column = {int(g): c for c, g in enumerate(np.asarray(obstacle_ids).tolist())}
            slots = [column[s] for s in slots]
        for j, slot in enumerate(slots):
            code += self.local[j][obstacles[:, slot]] * self.radix[j]
        placement = self.placement_index[code]
        a = self.agent_index[agent]
        if np.any(a < 0) or np.any(placement < 0):
            raise ValueError("a state outside the model")
        return a * self.placements + placement

    def act(self, steps_left: int | NDArray[np.int64], agent: NDArray[np.int64],
            obstacles: NDArray[np.int64], obstacle_ids: NDArray[np.int64] | None = None,
            ) -> NDArray[np.int64]:
        """Actions with ``steps_left`` (1..max_steps, one or one per state) steps to go
        (``obstacle_ids`` as in :meth:`state`)."""
        left = np.asarray(steps_left, dtype=np.int64)
        if np.any(left < 1) or np.any(left > self.actions.shape[0]):
            raise ValueError(f"steps left must be in 1..{self.actions.shape[0]}")
        return self.actions[left - 1, self.state(agent, obstacles, obstacle_ids)].astype(np.int64)


def _room_placements(cells: int, k: int) -> NDArray[np.int64]:
    """Every ordered placement of ``k`` obstacles on distinct cells 0..cells-1."""
    if k == 0:
        return np.zeros((1, 0), dtype=np.int64)
    return np.array(list(itertools.permutations(range(cells), k)), dtype=np.int64)


@dataclass(frozen=True)
class _Room:
    """The obstacles of one room: ``k`` of them on its free cells ``flat``."""

    flat: NDArray[np.int64]  # flat padded free cells
    k: int
    local: NDArray[np.int64]  # flat padded cell -> index in flat (-1 elsewhere)
    nbr: NDArray[np.int64]  # (cells, 4) local neighbour per move (-1: not free)
    place: NDArray[np.int64]  # (P, k) ordered placements
    code: NDArray[np.int64]  # placement code (radix = number of cells) -> index

    @staticmethod
    def build(core: WorldBatch, flat: NDArray[np.int64], k: int) -> _Room:
        local = np.full(core.open_cells.size, -1, dtype=np.int64)
        local[flat] = np.arange(flat.size)
        place = _room_placements(flat.size, k)
        radix = flat.size ** np.arange(k - 1, -1, -1, dtype=np.int64)
        code = np.full(flat.size ** k, -1, dtype=np.int64)
        code[place @ radix] = np.arange(place.shape[0])
        return _Room(flat, k, local, local[core.neighbours[flat]], place, code)

    def transitions(self, blocked: NDArray[np.int64]) -> list[_Coo]:
        """The room's obstacle move over placements for each agent cell in
        ``blocked`` (local cells; -1: the agent is not in the room), as duplicate-free
        ``(rows, cols, probabilities)`` of a ``(P, P)`` matrix each."""
        per = max(1, _ROWS // self.place.shape[0])  # bounded memory: blockers in chunks
        return [m for i in range(0, blocked.size, per)
                for m in _room_transitions(self.place, self.nbr, self.flat.size,
                                           blocked[i:i + per], self.code)]


#: A sparse matrix as ``(rows, cols, values)`` arrays.
_Coo = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]


def _room_transitions(place: NDArray[np.int64], nbr: NDArray[np.int64], cells: int,
                      blocked: NDArray[np.int64], code: NDArray[np.int64]) -> list[_Coo]:
    """Obstacle move of one room for several blockers at once (see
    :meth:`_Room.transitions`): the obstacles move one after another, each uniformly
    to a free neighbour cell not taken by the agent or another obstacle (where that
    one is at the moment), staying put when there is none."""
    n, k = place.shape
    nb = blocked.size
    rows = np.arange(nb * n, dtype=np.int64)  # blocker i's placement p: row i * n + p
    cur = np.tile(place, (nb, 1))
    block = np.repeat(blocked, n)
    prob = np.ones(nb * n)
    for j in range(k):
        cand = nbr[cur[:, j]]  # (m, 4)
        ok = (cand >= 0) & (cand != block[:, None])
        for other in range(k):
            if other != j:
                ok &= cand != cur[:, other:other + 1]
        count = ok.sum(axis=1)
        stay = np.flatnonzero(count == 0)
        r, c = np.nonzero(ok)
        moved = cur[r].copy()
        moved[:, j] = cand[r, c]
        cur = np.concatenate([cur[stay], moved])
        prob = np.concatenate([prob[stay], prob[r] / count[r]])
        rows = np.concatenate([rows[stay], rows[r]])
        block = np.concatenate([block[stay], block[r]])
    radix = cells ** np.arange(k - 1, -1, -1, dtype=np.int64)
    cols = rows - rows % n + (code[cur @ radix] if k else 0)
    m = sp.csr_matrix((prob, (rows, cols)), shape=(nb * n, nb * n))  # sums duplicates
    out = []
    for i in range(nb):
        lo, hi = m.indptr[i * n], m.indptr[(i + 1) * n]
        counts = np.diff(m.indptr[i * n:(i + 1) * n + 1])
        out.append((np.repeat(np.arange(n, dtype=np.int64), counts),
                    m.indices[lo:hi].astype(np.int64) - i * n, m.data[lo:hi]))
    return out


def solve(world: World, subtask: Subtask, max_steps: int = SUBTASK_STEPS,
          avoid: frozenset[Cell] = frozenset(), max_states: int = MAX_STATES,
          keep_policy: bool = False) -> tuple[Optimum, OptimalPolicy | None]:
    """The exact optimum of ``subtask`` within ``max_steps`` steps.

    :param world: the world.
    :param subtask: the subtask.
    :param max_steps: the step cap (the thesis: 100).
    :param avoid: cells that end an episode as a failure, as in training.
    :param max_states: refuse when the MDP has more states than this.
    :param keep_policy: also return the optimal policy's action table.
    :raises TooLargeError: when the state space exceeds ``max_states``.
    """
    if max_steps < 1:
        raise MoprlError("max_steps must be at least 1")
    core = WorldBatch(world, 1, 0)
    inside = in_area_mask(world, core, subtask, avoid)
    goal = core.flat(subtask.goal)
    start = core.flat(subtask.start)
    agent_cells = np.flatnonzero(inside & core.open_cells)
    agent_cells = agent_cells[agent_cells != goal]
    if start not in agent_cells:
        raise MoprlError(f"subtask {subtask.name!r}: its start is not inside its area")
    rooms = obstacle_rooms(world, subtask)  # the obstacles that matter
    slots = [j for j, r in enumerate(world.obstacle_rooms.tolist()) if r in rooms]
    room_models = []  # (room, flat free cells, k, placements)
    total = 1
    for r in rooms:
        k = int(np.count_nonzero(world.obstacle_rooms == r))
        ys, xs = np.nonzero((world.room == r) & world.free_cells)
        flat = (ys + 1) * core.pw + xs + 1
        total *= math.perm(flat.size, k)
        room_models.append((r, flat, k))
    n_states = agent_cells.size * total
    if n_states > max_states:
        raise TooLargeError(
            f"subtask {subtask.name!r}: {n_states:,} states ({agent_cells.size} agent cells x "
            f"{total:,} obstacle placements) exceed the limit of {max_states:,}; the exact "
            "optimum is only computed for smaller areas or fewer obstacles")
    a_index = np.full(core.open_cells.size, -1, dtype=np.int64)
    a_index[agent_cells] = np.arange(agent_cells.size)
    n_agent = agent_cells.size

    per_room = [_Room.build(core, flat, k) for _r, flat, k in room_models]
    # joint placements: mixed radix over rooms (room 0 most significant); the
    # room-local cell of every modelled obstacle in every joint placement
    n_place = int(np.prod([r.place.shape[0] for r in per_room])) if per_room else 1
    digits: list[tuple[_Room, NDArray[np.int64]]] = []
    stride = n_place
    for room in per_room:
        stride //= room.place.shape[0]
        pid = (np.arange(n_place) // stride) % room.place.shape[0]
        digits.extend((room, room.place[pid, j]) for j in range(room.k))
    occupied = np.zeros((n_agent, n_place), dtype=bool)
    for room, d in digits:
        ai = a_index[room.flat[d]]
        ok = ai >= 0
        occupied[ai[ok], np.flatnonzero(ok)] = True

    # obstacle transition given the agent's cell: the rooms' moves (computed for all
    # the room's blockers at once) combined as a Kronecker product per blocker key,
    # placed block-diagonally (one (P, P) block per agent cell), built in one go
    keys = np.array([[int(r.local[c]) for r in per_room] for c in agent_cells.tolist()],
                    dtype=np.int64).reshape(n_agent, len(per_room))
    moves: list[dict[int, _Coo]] = []
    for ri, room in enumerate(per_room):
        found = np.unique(keys[:, ri])
        moves.append(dict(zip(found.tolist(), room.transitions(found), strict=True)))
    joint: dict[tuple[int, ...], _Coo] = {}
    parts_r, parts_c, parts_p = [], [], []
    for cell, key in enumerate(map(tuple, keys.tolist())):
        if key not in joint:
            jr, jc = np.zeros(1, np.int64), np.zeros(1, np.int64)
            jp = np.ones(1)
            for ri, b in enumerate(key):  # room 0 most significant
                r2, c2, p2 = moves[ri][b]
                size = per_room[ri].place.shape[0]
                jr = (jr[:, None] * size + r2[None, :]).ravel()
                jc = (jc[:, None] * size + c2[None, :]).ravel()
                jp = (jp[:, None] * p2[None, :]).ravel()
            joint[key] = (jr, jc, jp)
        jr, jc, jp = joint[key]
        parts_r.append(jr + cell * n_place)
        parts_c.append(jc + cell * n_place)
        parts_p.append(jp)
    n_s = n_agent * n_place
    trans = sp.csr_matrix((np.concatenate(parts_p),
                           (np.concatenate(parts_r), np.concatenate(parts_c))),
                          shape=(n_s, n_s))  # (S, S): obstacles move, agent stays

    # the agent's move: target cell per (agent cell, action) and its outcome
    target = core.agent_moves[agent_cells]  # (A, 4) flat cells
    t_index = a_index[target]  # -1: goal or outside the model
    reach = target == goal
    cont = t_index >= 0
    # what each action leads to, fixed over time, as a row of ext = [v, g] extended
    # by a failure row (0, 0) and a success row (1, 0): the state (target cell, same
    # placement) where the move continues the episode (inside the area, no collision
    # with the obstacles after they moved), the success row where it reaches the goal
    fail, win = n_s, n_s + 1
    nxt = np.full((n_agent, n_place, 4), fail, dtype=np.int64)
    place = np.arange(n_place)
    for a in range(4):
        nxt[:, :, a] = np.where(reach[:, a:a + 1], win, fail)
        ok = cont[:, a:a + 1] & ~occupied[np.where(cont[:, a], t_index[:, a], 0)]  # (A, P)
        i, p = np.nonzero(ok)
        nxt[i, p, a] = t_index[i, a] * n_place + place[p]
    nxt = nxt.reshape(-1)  # np.take over rows is several times faster than ext[nxt]
    ext = np.zeros((n_s + 2, 2))
    ext[win, 0] = 1.0
    policy = np.zeros((max_steps, n_s), dtype=np.int8) if keep_policy else None
    v = np.zeros(n_s)
    g = np.zeros(n_s)
    cols = np.empty((8, n_s))
    for t in range(1, max_steps + 1):
        ext[:n_s, 0], ext[:n_s, 1] = v, g
        e = trans @ np.take(ext, nxt, axis=0).reshape(n_s, 8)  # obstacles, then agent
        for lo in range(0, n_s, _BLOCK):  # (8, S): success and steps per action; a
            cols[:, lo:lo + _BLOCK] = e[lo:lo + _BLOCK].T  # blocked copy, cache-friendly
        ev = [cols[2 * a] for a in range(4)]
        eg = [cols[2 * a + 1] + ev[a] for a in range(4)]  # E[(1 + T') 1{success}]
        # column by column (a reduction over 4 columns is slow in numpy): among the
        # actions within TIE_TOLERANCE of the best success, the first of least cost
        floor = np.maximum(np.maximum(ev[0], ev[1]), np.maximum(ev[2], ev[3]))
        floor = floor * (1.0 - TIE_TOLERANCE) - 1e-300
        choice = np.zeros(n_s, dtype=np.int8)
        g_new = np.where(ev[0] >= floor, eg[0], np.inf)
        v_new = ev[0].copy()
        for a in range(1, 4):
            better = (ev[a] >= floor) & (eg[a] < g_new)
            np.putmask(choice, better, a)
            np.putmask(g_new, better, eg[a])
            np.putmask(v_new, better, ev[a])
        if policy is not None:
            policy[t - 1] = choice
        if np.array_equal(v_new, v) and np.array_equal(g_new, g):
            # a fixed point, bit for bit: every later step repeats this one exactly
            if policy is not None:
                policy[t:] = choice
            break
        v, g = v_new, g_new
    # the spawn: uniform over placements with no obstacle on the start cell
    s_idx = a_index[start]
    init = ~occupied[s_idx]
    v0 = v.reshape(n_agent, n_place)[s_idx][init]
    g0 = g.reshape(n_agent, n_place)[s_idx][init]
    success = float(v0.mean())
    cost = float(g0.mean() / v0.mean()) if success > 0 else None
    opt = Optimum(subtask, max_steps, success, cost, n_s, len(slots))
    if policy is None:
        return opt, None
    # placement code over all modelled obstacles -> joint placement index
    radix: list[int] = []
    code_full = np.zeros(n_place, dtype=np.int64)
    mult = 1
    for room, d in reversed(digits):
        code_full += d * mult
        radix.insert(0, mult)
        mult *= room.flat.size
    place_index = np.full(mult, -1, dtype=np.int64)
    place_index[code_full] = np.arange(n_place)
    return opt, OptimalPolicy(policy, a_index, np.asarray(slots, dtype=np.int64),
                              [room.local for room, _ in digits], radix, place_index, n_place)


def optimum(world: World, subtask: Subtask, max_steps: int = SUBTASK_STEPS,
            avoid: frozenset[Cell] = frozenset(), max_states: int = MAX_STATES) -> Optimum:
    """The exact optimum of one subtask (see :func:`solve`)."""
    return solve(world, subtask, max_steps, avoid, max_states)[0]
