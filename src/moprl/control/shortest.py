"""The obstacle-free shortest cost of a task: BFS over world cells x DFA states."""

from __future__ import annotations

from collections import deque

from moprl.tasks.automaton import Dfa
from moprl.world.core import MOVES
from moprl.world.spec import World


def shortest_task_cost(world: World, dfa: Dfa) -> int | None:
    """Fewest steps from the start cell until the task is accepted, ignoring obstacles.

    States are ``(cell, DFA state)``; a step moves to a neighbouring non-wall cell
    (or, next to a wall, bumps and stays, reading the same letter again) and feeds
    that cell's letter to the DFA; rejecting states are never entered. This is the
    lower bound ``a`` of the thesis's cost guarantee.

    :return: the number of steps, ``0`` if the start letter already accepts, or
        ``None`` if no trace of the world satisfies the task.
    """
    letters, ids = world.letter_table
    cols = [dfa.column(dfa.mask(lt)) for lt in letters]
    table = dfa.table.tolist()
    accepting = dfa.accepting.tolist()
    rejecting = dfa.rejecting.tolist()
    sx, sy = world.start
    q0 = table[dfa.initial][cols[int(ids[sy, sx])]]
    if rejecting[q0]:
        return None
    if accepting[q0]:
        return 0
    nbrs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for y in range(world.height):
        for x in range(world.width):
            if world.wall[y, x]:
                continue
            out = []
            for dx, dy in MOVES:
                c = (x + dx, y + dy)
                out.append((x, y) if world.is_wall(c) else c)
            nbrs[(x, y)] = sorted(set(out))
    start = ((sx, sy), q0)
    dist = {start: 0}
    queue = deque([start])
    while queue:
        cell, q = queue.popleft()
        d = dist[(cell, q)]
        for nxt in nbrs[cell]:
            q2 = table[q][cols[int(ids[nxt[1], nxt[0]])]]
            if rejecting[q2]:
                continue
            if accepting[q2]:
                return d + 1
            key = (nxt, q2)
            if key not in dist:
                dist[key] = d + 1
                queue.append(key)
    return None
