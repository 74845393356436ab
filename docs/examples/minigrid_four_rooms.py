"""moprl over a third-party environment: Minigrid's FourRooms (fixed layout).

Minigrid (Farama Foundation) is not part of moprl; this file wraps its FourRooms
environment as a domain with :class:`moprl.domains.gym.GymDomain` and runs the whole
method: train one PPO policy per subtask, plan the Pareto front of a task, run the
chosen subtask sequence as a controller and report its guarantees.

The layout is the one of ``reset(seed=3)``: the agent starts in the bottom-left room
facing up, the green goal square is in the top-left room. Atoms: the four rooms
(``bl``, ``tl``, ``tr``, ``br``), the four doorways (``d_bl_tl``, ``d_tl_tr``,
``d_tr_br``, ``d_br_bl``) and ``goal``. A policy sees its position and heading
(one-hot) and uses Minigrid's three moves (turn left, turn right, forward); an
episode may put itself in a doorway facing any way (``place``).

Run it: ``pip install minigrid`` then ``python docs/examples/minigrid_four_rooms.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from minigrid.envs import FourRoomsEnv

from moprl.domains.base import SubtaskSpec
from moprl.domains.gym import GymDomain, GymState, GymSubtask

SIZE = 19
LAYOUT_SEED = 3
DOORS = {"d_bl_tl": (1, 9), "d_tl_tr": (9, 7), "d_tr_br": (11, 9), "d_br_bl": (9, 11)}
GOAL = (1, 6)
ROOMS = {"tl": (1, 8, 1, 8), "tr": (10, 17, 1, 8), "bl": (1, 8, 10, 17), "br": (10, 17, 10, 17)}


def make_env() -> FourRoomsEnv:
    """The environment (its own step limit out of the way: moprl caps the steps)."""
    return FourRoomsEnv(max_steps=100_000)


def position(state: GymState) -> tuple[int, int]:
    x, y = state.env.unwrapped.agent_pos
    return int(x), int(y)


def room_of(cell: tuple[int, int]) -> str | None:
    for name, (x0, x1, y0, y1) in ROOMS.items():
        if x0 <= cell[0] <= x1 and y0 <= cell[1] <= y1:
            return name
    return None


def label(state: GymState) -> set[str]:
    """Atoms of a state: its room, its doorway, the goal square."""
    cell = position(state)
    out = {name for name, door in DOORS.items() if door == cell}
    room = room_of(cell)
    if room is not None:
        out.add(room)
    if cell == GOAL:
        out.add("goal")
    return out


def at(cell: tuple[int, int]) -> Any:
    return lambda state: position(state) == cell


def area(room: str) -> Any:
    """A room and the doorways in its walls."""
    doors = {c for c in DOORS.values()
             if any(room_of((c[0] + dx, c[1] + dy)) == room
                    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)))}
    return lambda state: room_of(position(state)) == room or position(state) in doors


REGIONS = {**{name: at(cell) for name, cell in DOORS.items()}, "goal": at(GOAL),
           **{f"in_{room}": area(room) for room in ROOMS}}
CELLS = {**DOORS, "goal": GOAL}


def observe(state: GymState) -> np.ndarray:
    """One-hot x, y and heading."""
    x, y = position(state)
    out = np.zeros(2 * SIZE + 4, dtype=np.float32)
    out[x] = out[SIZE + y] = out[2 * SIZE + int(state.env.unwrapped.agent_dir)] = 1.0
    return out


def place(env: Any, region: str, rng: np.random.Generator) -> tuple[Any, dict[str, Any]]:
    """Put a reset environment's agent in a doorway, facing a random way."""
    u = env.unwrapped
    u.agent_pos = np.array(CELLS[region])
    u.agent_dir = int(rng.integers(4))
    return u.gen_obs(), {}


def distance(state: GymState, subtask: SubtaskSpec) -> float:
    """Manhattan distance to the subtask's goal cell (for reward shaping)."""
    (x, y), (gx, gy) = position(state), CELLS[subtask.goal]
    return float(abs(x - gx) + abs(y - gy))


def subtask(start: str, goal: str, room: str) -> GymSubtask:
    """From a doorway (or the start) to a doorway (or the goal) through one room."""
    possible = {room, *(d for d in DOORS if d in (start,))}
    return GymSubtask(start, goal, area=f"in_{room}", possible=possible, max_steps=60)


SUBTASKS = [subtask("start", "d_bl_tl", "bl"), subtask("start", "d_br_bl", "bl"),
            subtask("d_br_bl", "d_tr_br", "br"), subtask("d_tr_br", "d_tl_tr", "tr"),
            subtask("d_bl_tl", "goal", "tl"), subtask("d_tl_tr", "goal", "tl")]

ATOMS = [*ROOMS, *DOORS, "goal"]


def domain() -> GymDomain:
    """FourRooms as a moprl domain."""
    return GymDomain(make_env, label=label, atoms=ATOMS, regions=REGIONS, subtasks=SUBTASKS,
                     observe=observe, actions=[0, 1, 2], place=place, distance=distance,
                     reset_seed=LAYOUT_SEED, name="minigrid-four-rooms",
                     snapshot=lambda s: list(position(s)))


#: Reach the goal without entering the top-left room before passing the doorway
#: between the bottom-right and the top-right rooms: the long way round (four
#: subtasks), where plain ``F goal`` takes two.
TASK = "F goal & (!tl U d_tr_br)"


def main(out: str = "runs/minigrid-four-rooms", steps: int = 12_000, seed: int = 0,
         episodes: int = 300) -> dict[str, Any]:
    """Train, plan, run and report; returns the report as JSON."""
    from moprl.learning.config import PpoConfig
    from moprl.learning.domain import train_domain
    from moprl.pipeline import evaluate_paths, plan_task, run_model

    config = PpoConfig(n_envs=16, n_steps=32, batch_size=128, n_epochs=4,
                       learning_rate=1e-3, net_arch=(64, 64))
    run = train_domain(domain(), out, steps, seed, episodes=episodes, config=config,
                       on_subtask=lambda n, st, t: print(f"{n}: success {st.success:.3f}, "
                                                         f"cost {st.cost}, {t:.1f} s"))
    # four times the episodes per chained pair, as moprl's default (2,400 against 600):
    # the plan multiplies four measured factors, and with 300 each their own noise
    # (0.953 planned once for 0.933 true) is as large as the measurement's
    plan = plan_task(run, TASK, run_model(run, pair_episodes=4 * episodes))
    if not plan.satisfiable:
        raise SystemExit(plan.explain())
    for p in plan.paths:
        print(f"planned {p.success:.3f} / {p.cost:.1f}: {' '.join(p.subtasks)}")
    (ev,) = evaluate_paths(run, plan, [plan.safest()], episodes, seed)
    rep = ev.report
    print(f"measured {rep.measured.success:.3f} (95% CP [{rep.clopper_pearson.low:.3f}, "
          f"{rep.clopper_pearson.high:.3f}]), cost {rep.measured.cost}")
    return rep.to_json()


if __name__ == "__main__":
    main(*(sys.argv[1:2] or [str(Path("runs") / "minigrid-four-rooms")]))
