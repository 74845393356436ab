"""MuJoCo's PointMaze as a domain: its dynamics are PointMaze's own, its places,
corridors, letters and subtasks follow the map, and bad maps are refused."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics", reason="the robotics extra")

from moprl.domains.base import Domain, DomainError
from moprl.domains.pointmaze import MAZES, PHI, REACH, Maze, PointMazeDomain
from moprl.domains.registry import DomainSource, builtin_domains, make_domain, named_tasks


@pytest.fixture(scope="module")
def large() -> PointMazeDomain:
    return PointMazeDomain(MAZES["pointmaze-large"])


def test_the_maps_are_pointmazes_own() -> None:
    from gymnasium_robotics.envs.maze import maps

    assert MAZES["pointmaze-umaze"].binary() == maps.U_MAZE
    assert MAZES["pointmaze-medium"].binary() == maps.MEDIUM_MAZE
    assert MAZES["pointmaze-large"].binary() == maps.LARGE_MAZE


def test_building_a_maze_leaves_no_file_behind(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Gymnasium-Robotics writes each maze's XML into the temporary directory and keeps
    it; the domain removes it once the model is loaded (hundreds had piled up)."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where it writes them
    PointMazeDomain(MAZES["pointmaze-umaze"])
    PointMazeDomain(MAZES["pointmaze-medium"])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("warm_start", [False, True])
def test_the_dynamics_are_pointmazes_step_for_step(large: PointMazeDomain,
                                                   warm_start: bool) -> None:
    """Ball 0 against PointMaze's own environment under random forces (some beyond
    [-1, 1]: clipped) for 1,000 steps, into walls and above 5 m/s; an inactive ball
    stays. Bit for bit with the environment on the domain's model (the contact
    solver's warm start off); within 1e-8 of the environment as it ships (warm start
    on: the solver's start changes its answer in the last digits)."""
    import mujoco
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    eps = large.episodes(3, 7)
    eps.reset()
    eps._set(0, large.maze.centre((3, 1)), np.zeros(2))  # a corridor of six cells east
    env = PointMazeEnv(maze_map=large.maze.binary(), continuing_task=False)
    if not warm_start:
        env.point_env.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    env.reset(seed=0)
    env.point_env.set_state(eps.pos[0].copy(), eps.vel[0].copy())
    rng = np.random.default_rng(1)
    still = eps.pos[1].copy()
    moved, clipped, worst = 0.0, 0, 0.0
    for t in range(1000):
        # full force east down the corridor first (the ball passes 5 m/s: clipped),
        # then random forces, held for a few steps, into the walls
        a = np.tile([1.2, 0.0], (3, 1)) if t < 40 else rng.uniform(-1.5, 1.5, (3, 2))
        clipped += int(np.abs(eps.vel[0]).max() > 5.0)
        eps.step(a, np.array([True, False, True]))
        obs = env.step(a[0])[0]["observation"]
        if warm_start:
            worst = max(worst, float(np.abs(obs - np.r_[eps.pos[0], eps.vel[0]]).max()))
        else:
            np.testing.assert_array_equal(obs, np.r_[eps.pos[0], eps.vel[0]])
        moved = max(moved, float(np.abs(eps.vel[0]).max()))
    env.close()
    assert worst <= 1e-8
    assert clipped > 0  # the clip was exercised
    np.testing.assert_array_equal(eps.pos[1], still)
    assert moved > 3.0  # it really moved (and hit walls: it never left the maze)
    rc = eps.cells()
    assert all(large.maze.free((int(r), int(c))) for r, c in rc)


def test_the_batch_is_each_ball_alone(large: PointMazeDomain) -> None:
    """A ball's states do not depend on the others in the batch or on which are
    active (one rollout steps them all)."""
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1.2, 1.2, (200, 5, 2))
    mask = rng.random((200, 5)) < 0.7
    many = large.episodes(5, 11)
    many.reset()
    start = many.state.copy()
    for k in range(200):
        many.step(acts[k], mask[k])
    for i in (0, 3):
        one = large.episodes(1, 0)
        one.state[:] = start[i]
        for k in range(200):
            one.step(acts[k, i:i + 1], mask[k, i:i + 1])
        np.testing.assert_array_equal(one.state[0, 1:], many.state[i, 1:])


def test_places_and_corridors_follow_the_map(large: PointMazeDomain) -> None:
    maze = large.maze
    places = maze.places
    assert places["start"] == (7, 1) and places["a"] == (1, 1) and places["h"] == (5, 7)
    junctions = {n for n in places if n.startswith("r")}
    assert all(len(maze.neighbours(places[n])) >= 3 for n in junctions)
    inner = set(places.values())
    names = {s.name for s in large.subtasks}
    assert len(names) == len(large.subtasks) == 32
    for s in large.subtasks:
        path = large.corridor(s)
        assert path[0] == places[s.start] and path[-1] == places[s.goal]
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 and maze.free(b)
                   for a, b in itertools.pairwise(path))
        assert not set(path[1:-1]) & inner  # a corridor passes no other place
        assert f"{s.goal}->{s.start}" in names  # both directions
        assert s.max_steps == 40 * len(path)
    # the hazard h lies on the short way from the middle to the bottom right
    assert "r5c6->h" in names and "h->r5c8" in names


def test_letters_reached_and_inside(large: PointMazeDomain) -> None:
    eps = large.episodes(4, 0)
    eps.reset()
    maze = large.maze
    sub = next(s for s in large.subtasks if s.name == "r5c8->e")
    e = maze.centre(maze.labels["e"])
    step = np.array([1.0, 0.0])
    pos = [e + (REACH - 0.01) * step, e + (REACH + 0.01) * step, e, maze.centre((5, 9))]
    vel = [(0.0, 0.0), (0.0, 0.0), (3.0, 0.0), (0.0, 0.0)]
    for i, (p, v) in enumerate(zip(pos, vel, strict=True)):
        eps._set(i, np.asarray(p), np.asarray(v))
    bit = np.uint64(1) << np.uint64(large.atoms.index("e"))
    assert eps.letters().tolist() == [bit, 0, 0, 0]  # 3 m/s through e: not at e
    # reached: close enough and slow enough (3 m/s is above arrive_speed)
    assert eps.reached(sub).tolist() == [True, False, False, False]
    assert eps.inside(sub).tolist() == [True, True, True, True]
    eps._set(3, maze.centre((3, 10)), np.zeros(2))  # beyond e: not this corridor
    assert not eps.inside(sub)[3]
    assert sub.labels == {"e"} and sub.before == (frozenset(),)
    back = next(s for s in large.subtasks if s.name == "e->r5c8")
    assert back.labels == frozenset() and back.before == (frozenset(), frozenset({"e"}))


def test_the_shaping_falls_along_the_corridor(large: PointMazeDomain) -> None:
    sub = next(s for s in large.subtasks if s.name == "r3c1->r3c4")
    eps = large.episodes(4, 0)
    eps.reset(sub)
    for i, cell in enumerate(large.corridor(sub)):
        eps._set(i, large.maze.centre(cell), np.zeros(2))
    d = eps.distance(sub)
    assert np.all(np.diff(d) < 0) and d[-1] == pytest.approx(0.0, abs=1e-9)
    assert d[0] == pytest.approx(3.0 / 0.05)  # 3 m at 0.05 m a step
    obs = eps.observe(sub, np.arange(4))
    assert obs.shape == (4, 9) and np.isfinite(obs).all()
    free = PointMazeDomain(MAZES["pointmaze-large"], map_free=True)
    assert free.observation_space(sub).shape == (6,) and free.name.endswith("map-free")
    assert free.fingerprint() != large.fingerprint()


def test_placement_starts_in_the_start_place_with_a_speed(large: PointMazeDomain) -> None:
    sub = next(s for s in large.subtasks if s.name == "r3c6->r5c6")
    eps = large.episodes(500, 3)
    eps.reset(sub)
    start = large.maze.centre(large.maze.places["r3c6"])
    assert np.linalg.norm(eps.pos - start, axis=1).max() <= 0.3
    speed = np.linalg.norm(eps.vel, axis=1)
    assert speed.max() <= large.arrive_speed and speed.mean() > 0.5 * large.arrive_speed
    eps.reset()
    assert np.abs(eps.pos - large.maze.centre((7, 1))).max() <= 0.25
    assert not eps.vel.any()
    first, again = large.episodes(50, 3), large.episodes(50, 3)
    first.reset(sub)
    again.reset(sub)
    np.testing.assert_array_equal(first.pos, again.pos)  # the seed fixes the placements
    np.testing.assert_array_equal(first.vel, again.vel)


def test_the_report_draws_the_maze(large: PointMazeDomain) -> None:
    from moprl.experiments.html_report import _domain_route, _scene, _scene_point

    scene = _scene(large)
    assert scene is not None and scene["kind"] == "maze"
    assert (scene["width"], scene["height"]) == (12, 9)
    rooms = [s for s in scene["shapes"] if s["kind"] == "room"]
    assert len(rooms) == sum(large.maze.free((r, c)) for r in range(9) for c in range(12))
    assert sorted(s["label"] for s in scene["shapes"] if s["kind"] == "region") == list(
        large.atoms)
    to_point = _scene_point(scene)
    x, y = large.maze.centre((7, 1))  # the start cell's centre, in metres
    assert to_point([x, y]) == [1.5, 7.5]  # column 1, row 7, in cells
    sub = next(s for s in large.subtasks if s.name == "r3c1->r3c4")
    assert _domain_route(large, sub) == [[1.5, 3.5], [2.5, 3.5], [3.5, 3.5], [4.5, 3.5]]


def test_built_in_by_name_with_tasks() -> None:
    assert {"pointmaze-umaze", "pointmaze-medium", "pointmaze-large"} <= set(builtin_domains())
    dom = make_domain(DomainSource("pointmaze-umaze", {"only": ["start->b"]}))
    assert isinstance(dom, Domain) and [s.name for s in dom.subtasks] == ["start->b"]
    assert named_tasks("pointmaze-large") == PHI and named_tasks("pointmaze-umaze") == {}
    with pytest.raises(DomainError, match="it takes steps_per_cell, arrive_speed"):
        make_domain(DomainSource("pointmaze-large", {"speed": 1}))


@pytest.mark.parametrize(("rows", "message"), [
    ("11111", "list of strings"),
    (["111", "1S1"], "at least 3 rows"),
    (["111", "1S0", "111"], "border"),
    (["11111", "1S0a1", "1a001", "11111"], "label more than one cell"),
    (["11111", "100a1", "11111"], "exactly one start"),
    (["11111", "1S0?1", "11111"], "'?' is not"),
])
def test_bad_maps_are_refused(rows: object, message: str) -> None:
    with pytest.raises(DomainError, match=message):
        Maze("m", rows)  # type: ignore[arg-type]


def test_bad_settings_are_refused() -> None:
    with pytest.raises(DomainError, match="arrive_speed"):
        PointMazeDomain(MAZES["pointmaze-umaze"], arrive_speed=0.0)
    with pytest.raises(DomainError, match="not the string"):
        PointMazeDomain(MAZES["pointmaze-umaze"], only="start->b")
    with pytest.raises(DomainError, match="no subtask named 'x->y'"):
        PointMazeDomain(MAZES["pointmaze-umaze"], only=["x->y"])


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_small_task_end_to_end_estimate_inside_the_measurement(tmp_path: Path) -> None:
    """Train the U-maze's subtasks for ``F (b & F a)`` from the command line to a
    target, run the safest path: the estimate inside the measured 95% interval; then
    the report. On seed 0 both subtasks reach 0.99 from their placements but ``b->a``
    leaves the area after about half of ``start->b``'s hand-overs (estimated 0.46,
    measured 0.48 of 300; seeds 1-3: 1.0 and 1.0): the estimate must see that, as the
    placements' product (0.99) would not. In child processes: the pair measurement's
    2,400 MuJoCo data structures would stay in this process's memory and make later
    tests' forks fail."""
    import json
    import subprocess
    import sys

    def moprl(*argv: str) -> str:
        done = subprocess.run([sys.executable, "-m", "moprl", *argv], capture_output=True,
                              text=True, timeout=800)
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout

    out = tmp_path / "run"
    trained = json.loads(moprl("train", "pointmaze-umaze", "--for", "F (b & F a)",
                               "--target", "0.98", "--seed", "0", "--out", str(out),
                               "--workers", "1", "--json"))
    assert {name: t["stopped"] for name, t in trained["training"].items()} == {
        "start->b": "target", "b->a": "target"}
    report = json.loads(moprl("run", str(out), "F (b & F a)", "--episodes", "300",
                              "--max-steps", "1000", "--json"))
    rep = report[0] if isinstance(report, list) else report
    assert rep["path"] == ["start->b", "b->a"]
    low, high = rep["clopper_pearson"]["low"], rep["clopper_pearson"]["high"]
    assert low <= rep["estimated"]["success"] <= high
    assert rep["measured"]["episodes"] == 300 and 0.0 < high - low < 0.15
    page = tmp_path / "report.html"
    moprl("report", str(out), "F (b & F a)", "--episodes", "50", "-o", str(page))
    text = page.read_text()
    assert '"kind":"maze"' in text and '"point":[' in text  # the maze and the ball drawn
