"""The controller: the monitor is authoritative; determinism; batched == single."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from numpy.typing import NDArray

from moprl.control import simulate
from moprl.subtasks import generate
from moprl.tasks import compile
from moprl.world import CellCode, load_world, loads_world

WORLD = load_world("four-rooms")
SUBS = {s.name: s for s in generate(WORLD)}


def scripted(moves: list[int]) -> object:
    """A policy that replays a fixed action list, indexed by the agent's step count."""
    state = {"t": 0}

    def act(obs: NDArray[np.uint8], deterministic: bool) -> NDArray[np.int64]:
        t = state["t"]
        state["t"] += 1
        return np.full(obs.shape[0], moves[min(t, len(moves) - 1)], dtype=np.int64)

    return act


def greedy_to_goal(obs: NDArray[np.uint8], deterministic: bool) -> NDArray[np.int64]:
    """Move toward the goal marker in the crop (no obstacle avoidance)."""
    out = np.zeros(obs.shape[0], dtype=np.int64)
    for i, crop in enumerate(obs):
        ay, ax = np.argwhere(crop == CellCode.AGENT)[0]
        gy, gx = np.argwhere(crop == CellCode.GOAL)[0]
        if ay != gy and crop[ay + np.sign(gy - ay), ax] != CellCode.WALL:
            out[i] = 2 if gy > ay else 0
        else:
            out[i] = 1 if gx > ax else 3
    return out


NO_OBSTACLES = loads_world(WORLD.to_toml().split("[obstacles]")[0] + "[obstacles]\n")


def test_leaving_the_area_is_counted_before_violation() -> None:
    """Walking from the start down through d2 into r3 with the r1 subtask start->d1:
    the agent leaves r1's area as it steps onto d2 (another waypoint of r1, excluded
    from the area), a 'left area' failure; a box without exclusions lets it pass d2
    and fail as it enters r3."""
    from dataclasses import replace

    dfa = compile("F g & G !r3", letters=WORLD.letters)
    moves = [1, 1] + [2] * 7  # (3, 1), then down through d2 (3, 7) to (3, 8) in r3
    sim = simulate(NO_OBSTACLES, [SUBS["start->d1"]], [scripted(moves)], dfa, episodes=1)
    assert sim.cause == ["left area"] and sim.steps[0] == 8
    plain = replace(SUBS["start->d1"], exclude=frozenset())
    sim = simulate(NO_OBSTACLES, [plain], [scripted(moves)], dfa, episodes=1)
    assert sim.cause == ["left area"] and sim.steps[0] == 9


def test_violation_inside_area_is_task_violated() -> None:
    """With an area that holds r3 cells, the monitor catches the violation."""
    from moprl.subtasks.spec import Subtask

    dfa = compile("F g & G !r3", letters=WORLD.letters)
    sub = Subtask("wide", (1, 1), (13, 13), (0, 0, 15, 15))
    moves = [1, 1] + [2] * 7
    sim = simulate(NO_OBSTACLES, [sub], [scripted(moves)], dfa, episodes=1)
    assert sim.cause == ["task violated"] and sim.steps[0] == 9
    assert sim.failures()["task violated"] == 1


def test_early_acceptance_stops_at_once() -> None:
    dfa = compile("F d1", letters=WORLD.letters)
    path = [SUBS["start->d1"], SUBS["d1->p"]]
    sim = simulate(WORLD, path, [greedy_to_goal, greedy_to_goal], dfa, episodes=50, seed=0)
    ok = sim.success
    assert ok.any()
    assert (sim.steps[ok] == 8).all()  # stops on d1, never runs d1->p


def test_same_seed_same_results_and_batch_matches_single() -> None:
    dfa = compile("F g", letters=WORLD.letters)
    path = [SUBS["start->d2"], SUBS["d2->d4"], SUBS["d4->g"]]
    pol = [greedy_to_goal] * 3
    a = simulate(WORLD, path, pol, dfa, episodes=64, seed=7)
    b = simulate(WORLD, path, pol, dfa, episodes=64, seed=7)
    assert (a.success == b.success).all() and (a.steps == b.steps).all() and a.cause == b.cause
    assert a.successes > 0
    # episode i of a batch depends only on its key: a batch seeded with explicit
    # per-episode seeds equals single-episode runs with those seeds
    from moprl.domains import grid as ctl
    from moprl.world import WorldBatch

    class Seeded(WorldBatch):
        seeds: ClassVar[list[int]] = []

        def reset(self, *args: object, **kwargs: object) -> None:  # type: ignore[override]
            super().reset(seed=list(self.seeds))

    Seeded.seeds = [11, 12, 13, 14]
    orig = ctl.WorldBatch
    ctl.WorldBatch = Seeded  # type: ignore[misc]
    try:
        batch = simulate(WORLD, path, pol, dfa, episodes=4, seed=0)
        singles = []
        for s in [11, 12, 13, 14]:
            Seeded.seeds = [s]
            singles.append(simulate(WORLD, path, pol, dfa, episodes=1, seed=0))
    finally:
        ctl.WorldBatch = orig  # type: ignore[misc]
    assert list(batch.success) == [bool(x.success[0]) for x in singles]
    assert list(batch.steps) == [int(x.steps[0]) for x in singles]


def test_each_subtask_stops_at_its_estimation_cap() -> None:
    """A subtask gets the cap it was estimated with, not just the overall one: a
    policy that keeps bumping into the wall ends at the subtask's cap as "step cap"."""
    dfa = compile("F g", letters=WORLD.letters)
    sim = simulate(WORLD, [SUBS["start->d1"]], [scripted([0])], dfa, episodes=20, seed=0,
                   max_steps=300, subtask_caps=[7])
    assert sim.successes == 0
    assert set(sim.cause) == {"step cap"}
    assert np.all(sim.steps == 7)
    # without a subtask cap only the overall one applies
    sim = simulate(WORLD, [SUBS["start->d1"]], [scripted([0])], dfa, episodes=5, seed=0,
                   max_steps=30)
    assert np.all(sim.steps == 30)


def test_subtask_cap_restarts_at_each_switch() -> None:
    """The cap counts the steps of the current subtask: a path of two subtasks that
    each take 8 steps succeeds under per-subtask caps of 8 although it takes 16."""
    world = loads_world('name = "corridor"\ngrid = """\n###########\n#S...1...g#\n'
                        '###########\n"""\n[symbols]\nS = { labels = ["start"] }\n'
                        'g = { labels = ["g"] }\n1 = { labels = ["d1"], door = true }\n')
    subs = {s.name: s for s in generate(world)}
    dfa = compile("F g", letters=world.letters)
    path = [subs["start->d1"], subs["d1->g"]]
    moves = scripted([1])
    sim = simulate(world, path, [moves, moves], dfa, episodes=3, seed=0, subtask_caps=[4, 4])
    assert sim.successes == 3 and np.all(sim.steps == 8)
    sim = simulate(world, path, [moves, moves], dfa, episodes=3, seed=0, subtask_caps=[4, 3])
    assert sim.successes == 0 and set(sim.cause) == {"step cap"} and np.all(sim.steps == 7)


def test_large_runs_are_simulated_in_chunks(monkeypatch: object) -> None:
    """Past SIM_CHUNK episodes the controller runs chunks: the first chunk is the
    plain run of that many episodes, every episode is counted once, and the result
    is deterministic."""
    import moprl.control.controller as ctl

    monkeypatch.setattr(ctl, "SIM_CHUNK", 10)  # type: ignore[attr-defined]
    dfa = compile("F d1", letters=WORLD.letters)
    path = [SUBS["start->d1"]]
    whole = simulate(WORLD, path, [greedy_to_goal], dfa, episodes=25, seed=3)
    again = simulate(WORLD, path, [greedy_to_goal], dfa, episodes=25, seed=3)
    first = simulate(WORLD, path, [greedy_to_goal], dfa, episodes=10, seed=3)
    assert whole.episodes == 25 and whole.success.shape == (25,) and len(whole.cause) == 25
    assert np.array_equal(whole.success, again.success)
    assert np.array_equal(whole.steps, again.steps)
    assert np.array_equal(whole.steps[:10], first.steps)
    assert 0 < whole.successes < 25  # obstacles make the obstacle-blind policy fail sometimes
    assert sum(whole.failures().values()) == 25 - whole.successes
    assert ctl.chunk_seed(3, 1) != ctl.chunk_seed(3, 2) != 3


def test_stage_rates_by_hand() -> None:
    """Episodes that ended in subtask 0, 1 (one of them accepted there) and after the
    last: started/completed per subtask."""
    from moprl.control.controller import Simulation

    stage = np.array([0, 1, 1, 2, 2, 2])
    success = np.array([False, False, True, True, True, True])
    sim = Simulation(6, success, np.full(6, 9), [""] * 6, False, 300, [], stage)
    assert sim.stage_rates(2) == [(6, 5), (5, 4)]
    with pytest.raises(ValueError, match="did not record stages"):
        Simulation(6, success, np.full(6, 9), [""] * 6, False, 300).stage_rates(2)


def test_simulation_json() -> None:
    from moprl.control.controller import CAUSES, Simulation

    sim = Simulation(4, np.array([True, True, False, False]), np.array([10, 20, 300, 5]),
                     ["", "", "step cap", "collision"], True, 300)
    doc = sim.to_json()
    assert doc == {"episodes": 4, "successes": 2, "success": 0.5, "cost": 15.0,
                   "failures": {c: int(c in ("step cap", "collision")) for c in CAUSES},
                   "deterministic": True, "max_steps": 300}
    none = Simulation(1, np.array([False]), np.array([3]), ["collision"], False, 300)
    assert none.to_json()["cost"] is None


@pytest.mark.parametrize("world_name", ["nine-rooms", "generated"])
def test_far_obstacles_left_out_change_no_episode(world_name: str) -> None:
    """The controller simulates only the obstacles of rooms its path's areas touch
    (and a recording every obstacle): with random sampled actions, which follow the
    episodes exactly, both give the same successes, steps and causes."""
    from moprl.domains.grid import GridDomain
    from moprl.world.generate import generated_world

    world = (generated_world(3, 3, obstacles=2, seed=1) if world_name == "generated"
             else load_world(world_name))
    subs = {s.name: s for s in generate(world)}
    first = next(s for s in subs.values() if s.start == world.start)
    second = next(s for s in subs.values() if s.start == first.goal and s.goal != first.start
                  and "g" not in world.letter(s.goal))
    path = [first, second]
    assert GridDomain(world, path).near_rooms != list(range(world.num_rooms))

    def runs(record: bool) -> object:
        rng = np.random.default_rng(3)

        def act(obs: NDArray[np.uint8], deterministic: bool) -> NDArray[np.int64]:
            return rng.integers(0, 4, obs.shape[0])

        task = compile("F g", letters=world.letters)
        return simulate(world, path, [act, act], task, episodes=300, seed=9, record=record,
                        start=first.start)

    a, b = runs(False), runs(True)
    assert (a.success == b.success).all() and (a.steps == b.steps).all()  # type: ignore[attr-defined]
    assert a.cause == b.cause  # type: ignore[attr-defined]


def test_a_world_with_more_atoms_than_a_mask_holds() -> None:
    """10 x 10 rooms: 285 atoms (rooms, doors, goals, start). The controller reads the
    grid's letter codes, so the task monitor sees every atom."""
    from moprl.world.generate import generated_world

    world = generated_world(10, 10)
    assert len(world.atoms) > 64
    subs = {s.name: s for s in generate(world)}
    path = [subs["start->d1"], subs["d1->d4"]]  # R1 -> R2, then R2's south door
    dfa = compile("F d4 & G !R11", letters=world.letters)
    sim = simulate(world, path, [greedy_to_goal] * 2, dfa, episodes=50, seed=1)
    assert sim.successes > 25  # reaches d4 through R2 (R11 is never entered)
    assert set(sim.cause) <= {"", "collision"}
    late = compile("F R100", letters=world.letters)  # an atom past bit 64 (room 100)
    assert simulate(world, path, [greedy_to_goal] * 2, late, episodes=20, seed=1
                    ).successes == 0


def test_the_report_says_how_the_subtasks_acted() -> None:
    """``actions`` follows each subtask's own mode: a path whose subtasks all ran
    greedily is ``deterministic`` even when the controller did not force it."""
    from moprl.control.controller import Simulation
    from moprl.control.report import path_report

    dfa = compile("F a")
    sim = Simulation(4, np.array([True, True, False, True]), np.array([5, 6, 30, 7]),
                     ["", "", "step cap", ""], False, 30)

    def actions(greedy: list[bool] | None) -> str:
        rep = path_report("F a", ["x", "y"], (0.9, 6.0), None, dfa, sim, greedy=greedy)
        return rep.measured.actions

    assert actions([True, True]) == "deterministic"
    assert actions([False, False]) == "stochastic"
    assert actions([True, False]) == "mixed"
    assert actions(None) == "stochastic"  # no modes given: the simulation's flag
