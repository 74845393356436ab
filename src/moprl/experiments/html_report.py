"""``moprl report``: one self-contained HTML file to choose among the Pareto paths.

For each task the file shows the Pareto front (success against cost, every point
clickable and keyboard-selectable, the safest path picked), the selected path drawn on
the world map with its subtasks' operation areas, the subtask list with estimated and
measured success and failure causes, the guarantees (Hoeffding, Clopper-Pearson, the
cost bound), and an animation of one recorded episode (agent and obstacles) with
play/pause and a step slider; beside them the task's automaton and the run's settings
and versions.

The data is one JSON document (:func:`report_document`, schema ``moprl-report`` version
1, written down in ``docs/report.md`` and ``docs/report-schema.json``) embedded in the
page; the page's script and style are moprl's own (``report_assets/``), inlined, so
the file needs no network and no server. :func:`report_html` renders a document,
:func:`write_report` writes it (atomically, under the output-file rules).
"""

from __future__ import annotations

import json
import platform
import re
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from moprl.defaults import EPISODES
from moprl.domains.grid import GridDomain
from moprl.errors import MoprlError
from moprl.io import finite_json, package_versions, write_output_text
from moprl.learning.runs import TrainedRun
from moprl.pipeline import evaluate_paths, plan_task, run_model
from moprl.planning import ParetoPath, Plan
from moprl.progress import OnProgress, counted
from moprl.subtasks.spec import Subtask
from moprl.world.paths import distances_to
from moprl.world.spec import Cell, World

__all__ = ["FORMAT", "VERSION", "report_document", "report_html", "simulated_ranks",
           "write_report"]

#: The document's ``format`` and ``version``.
FORMAT = "moprl-report"
VERSION = 1

#: Paths of a front simulated by default (all of them up to this many).
SIMULATE = 12


def simulated_ranks(front: Sequence[ParetoPath], limit: int) -> list[int]:
    """Which ranks (1-based, front order: by cost) of a front are simulated: all of
    them up to ``limit``, otherwise the safest, the cheapest, the most expensive and
    evenly spread others, ``limit`` in all (the safest alone for ``limit = 1``)."""
    n = len(front)
    if n <= limit:
        return list(range(1, n + 1))
    safest = max(range(n), key=lambda i: (front[i].success, -front[i].cost)) + 1
    wanted = [safest, 1, n, *(int(r) for r in np.linspace(1, n, limit).round())]
    picks: list[int] = []
    for r in [*wanted, *range(1, n + 1)]:
        if r not in picks:
            picks.append(r)
        if len(picks) == limit:
            break
    return sorted(picks)


def _route(world: World, sub: Subtask) -> list[list[int]]:
    """An obstacle-free shortest route of a subtask inside its area, start to goal
    (cells ``[x, y]``), for drawing; the straight start and goal if none exists."""
    x0, y0, w, h = sub.area
    inside = np.zeros((world.height, world.width), dtype=bool)
    inside[y0:y0 + h, x0:x0 + w] = True
    for cx, cy in sub.exclude:
        inside[cy, cx] = False
    target = np.zeros_like(inside)
    target[sub.goal[1], sub.goal[0]] = True
    dist = distances_to(world, target, passable=inside)
    cell = sub.start
    route = [list(cell)]
    if dist[cell[1], cell[0]] < 0:
        return [list(sub.start), list(sub.goal)]
    while cell != sub.goal:
        x, y = cell
        options: list[Cell] = [(x, y - 1), (x + 1, y), (x, y + 1), (x - 1, y)]
        here = dist[y, x]
        cell = next(c for c in options if 0 <= c[0] < world.width and 0 <= c[1] < world.height
                    and dist[c[1], c[0]] == here - 1)
        route.append(list(cell))
    return route


def _world_json(world: World) -> dict[str, Any]:
    rooms = world.room
    labelled = [{"cell": [x, y], "labels": list(labels),
                 "color": next((world.label_color(lb) for lb in labels
                                if world.label_color(lb)), None)}
                for (x, y), labels in sorted(world.labelled_cells.items())]
    return {"name": world.name, "description": world.description, "width": world.width,
            "height": world.height,
            "walls": ["".join("#" if world.wall[y, x] else "." for x in range(world.width))
                      for y in range(world.height)],
            "doors": [list(c) for c in world.doors],
            "rooms": [[int(v) for v in row] for row in rooms.tolist()],
            "room_names": list(world.room_labels), "labelled": labelled,
            "start": list(world.start), "obstacles": int(world.num_obstacles)}


def _versions() -> dict[str, str]:
    return {"python": platform.python_version(),
            **package_versions(("moprl", "numpy", "gymnasium", "stable-baselines3", "torch"))}


def _stage_failures(sim: Any, n: int) -> list[dict[str, int]]:
    """Per subtask of the path: the failed episodes that ended in it, by cause."""
    out: list[dict[str, int]] = [{} for _ in range(n)]
    for i, (stage, cause) in enumerate(zip(sim.stage.tolist(), sim.cause, strict=True)):
        if not sim.success[i] and cause and 0 <= stage < n:
            out[stage][cause] = out[stage].get(cause, 0) + 1
    return out


def _episode(sim: Any, grid: bool = True, scene: dict[str, Any] | None = None,
             ) -> dict[str, Any]:
    """Episode 0 of a recorded simulation: per step the grid's agent and obstacles, or
    over a domain the letter (and, where the domain draws, the point in its scene)."""
    letters = list(sim.letters)
    # the simulation snapshots episode 0 until every episode has ended: keep its own
    # steps (the start and one frame per step it took)
    shots = list(sim.trajectories)[:int(sim.steps[0]) + 1]
    if grid:
        frames = [{"agent": list(agent), "obstacles": [list(o) for o in obstacles],
                   "letters": letters[i] if i < len(letters) else []}
                  for i, (agent, obstacles) in enumerate(shots)]
    else:
        to_point = _scene_point(scene)
        frames = []
        for i, snap in enumerate(shots):
            frame: dict[str, Any] = {"letters": letters[i] if i < len(letters) else []}
            point = None if to_point is None else to_point(snap)
            if point is not None:
                frame["point"] = point
            frames.append(frame)
    return {"success": bool(sim.success[0]), "cause": sim.cause[0] or None,
            "steps": int(sim.steps[0]), "frames": frames}


# ----------------------------------------------------------- domains that are not a grid
def _rooms_scene(domain: Any) -> dict[str, Any]:
    """The rooms drawn in their own units (x along columns, y along rows): each room,
    each door's passage, each centre with its atom."""
    from moprl.domains.rooms import CELL, CENTRE, DOOR, ROOM, atom

    layout = domain.layout
    shapes: list[dict[str, Any]] = []
    for r, c in layout.rooms:
        shapes.append({"kind": "room", "x": CELL * c, "y": CELL * r, "w": ROOM, "h": ROOM})
    for r, c in layout.rooms:
        if layout.door((r, c), (r + 1, c)):
            shapes.append({"kind": "door", "x": CELL * c + DOOR[0], "y": CELL * r + ROOM,
                           "w": DOOR[1] - DOOR[0], "h": CELL - ROOM})
        if layout.door((r, c), (r, c + 1)):
            shapes.append({"kind": "door", "x": CELL * c + ROOM, "y": CELL * r + DOOR[0],
                           "w": CELL - ROOM, "h": DOOR[1] - DOOR[0]})
    for r, c in layout.rooms:
        shapes.append({"kind": "region", "x": CELL * c + CENTRE[0], "y": CELL * r + CENTRE[0],
                       "w": CENTRE[1] - CENTRE[0], "h": CENTRE[1] - CENTRE[0],
                       "label": atom((r, c))})
    return {"kind": "rooms", "width": CELL * layout.cols - (CELL - ROOM),
            "height": CELL * layout.rows - (CELL - ROOM), "shapes": shapes}


def _maze_scene(domain: Any) -> dict[str, Any]:
    """A PointMaze drawn in cells (x along columns, y along rows): every free cell, and
    each labelled cell with its atom."""
    maze = domain.maze
    shapes: list[dict[str, Any]] = [
        {"kind": "room", "x": c, "y": r, "w": 1, "h": 1}
        for r in range(maze.height) for c in range(maze.width) if maze.free((r, c))]
    shapes += [{"kind": "region", "x": c + 0.1, "y": r + 0.1, "w": 0.8, "h": 0.8,
                "label": name} for name, (r, c) in maze.labels.items()]
    return {"kind": "maze", "width": maze.width, "height": maze.height, "shapes": shapes}


def _scene(domain: Any) -> dict[str, Any] | None:
    """What the report can draw of a domain: the rooms, a PointMaze; ``None`` for any
    other (the report then shows the episode's trace of letters)."""
    from moprl.domains.pointmaze import PointMazeDomain
    from moprl.domains.rooms import RoomsDomain

    if isinstance(domain, RoomsDomain):
        return _rooms_scene(domain)
    if isinstance(domain, PointMazeDomain):
        return _maze_scene(domain)
    return None


def _scene_point(scene: dict[str, Any] | None) -> Any:
    """A snapshot -> scene point function (the rooms' ``[s0, s1]`` -> ``[s1, s0]``; a
    maze's metres ``[x, y]`` -> cells ``[x + width / 2, height / 2 - y]``)."""
    if scene is None or scene.get("kind") not in ("rooms", "maze"):
        return None
    maze = scene["kind"] == "maze"
    half_w, half_h = scene["width"] / 2, scene["height"] / 2

    def point(snap: Any) -> list[float] | None:
        if not isinstance(snap, list | tuple) or len(snap) != 2:
            return None
        if maze:
            return [round(float(snap[0]) + half_w, 3), round(half_h - float(snap[1]), 3)]
        return [round(float(snap[1]), 3), round(float(snap[0]), 3)]

    return point


def _domain_route(domain: Any, sub: Any) -> list[list[float]]:
    """A subtask drawn in the scene: the rooms' chain, centre to centre; a maze's
    corridor, cell centre to cell centre."""
    from moprl.domains.pointmaze import PointMazeDomain
    from moprl.domains.rooms import CELL, CENTRE, RoomsDomain

    if isinstance(domain, PointMazeDomain):
        return [[c + 0.5, r + 0.5] for r, c in domain.corridor(sub)]
    if not isinstance(domain, RoomsDomain):
        return []
    half = (CENTRE[0] + CENTRE[1]) / 2
    return [[CELL * c + half, CELL * r + half] for r, c in domain.geometry(sub).chain]


def _task_json(run: TrainedRun, result: Plan, episodes: int, seed: int, limit: int,
               scene: dict[str, Any] | None = None) -> dict[str, Any]:
    dfa = result.dfa
    doc: dict[str, Any] = {
        "task": result.task, "satisfiable": result.satisfiable,
        "explanation": None if result.satisfiable else result.explain(),
        "automaton": {"states": int(dfa.num_states), "letters": len(dfa.alphabet),
                      "class": dfa.kind},
        "front": [], "picked": None, "simulated": {}}
    if not result.satisfiable:
        return doc
    paths = list(result.paths)
    cheapest, safest = result.cheapest(), result.safest()
    for rank, p in enumerate(paths, start=1):
        choice = "safest" if p is safest else "cheapest" if p is cheapest else None
        doc["front"].append({"rank": rank, "success": p.success, "cost": p.cost,
                             "subtasks": list(p.subtasks), "choice": choice})
    doc["picked"] = paths.index(safest) + 1
    ranks = simulated_ranks(paths, limit)
    evals = evaluate_paths(run, result, [paths[r - 1] for r in ranks], episodes, seed,
                           record=True, choices=[f"rank {r}" for r in ranks])
    for r, ev in zip(ranks, evals, strict=True):
        doc["simulated"][str(r)] = {
            "report": ev.report.to_json(),
            "stage_failures": _stage_failures(ev.simulation, len(ev.path.subtasks)),
            "episode": _episode(ev.simulation, run.world is not None, scene)}
    return doc


def report_document(run: TrainedRun, tasks: Sequence[str], *, episodes: int = EPISODES,
                    seed: int = 0, conditioned: bool = True, simulate: int = SIMULATE,
                    command: str = "", on_progress: OnProgress | None = None,
                    ) -> dict[str, Any]:
    """The report's data: the world, the run's subtasks, and per task its front, the
    simulated paths' reports and one recorded episode each.

    :param run: a trained run: a grid's (:func:`moprl.learning.load_run`) or any
        domain's (:func:`moprl.learning.load_run` opens both; ``world`` is then
        ``None``, ``domain`` names it and ``scene`` draws it where the report can: the
        rooms; any other domain's episode is shown as its trace of letters).
    :param tasks: the tasks (LTLf text).
    :param episodes: controller episodes per simulated path.
    :param seed: the simulations' seed (the same for every path).
    :param conditioned: plan with the conditioned model (:func:`moprl.pipeline.run_model`).
    :param simulate: how many paths of each front to simulate (:func:`simulated_ranks`;
        the others show their estimates only).
    :param command: the command line that made it (shown in the page).
    :param on_progress: ``(what, done, total)`` per task (:mod:`moprl.progress`).
    :raises MoprlError: for no task.
    """
    if not tasks:
        raise MoprlError("give at least one task")
    if simulate < 1:
        raise MoprlError("simulate must be >= 1")
    model = run_model(run, conditioned=conditioned, on_progress=on_progress)
    world = run.world
    if world is None:  # no map: the domain's scene where the report draws it, else letters
        return _domain_document(run, model, tasks, episodes, seed, conditioned, simulate,
                                command, on_progress)
    grid = run.domain
    if not isinstance(grid, GridDomain):
        raise TypeError(f"a run with a map has a grid domain, not {type(grid).__name__}")
    subtasks = []
    for sub in grid.grid_subtasks.values():
        st = run.statistics.get(sub.name)
        subtasks.append({"name": sub.name, "start": list(sub.start), "goal": list(sub.goal),
                         "area": list(sub.area), "exclude": sorted(list(c) for c in sub.exclude),
                         "success": None if st is None else st.success,
                         "cost": None if st is None else st.cost,
                         "mode": None if st is None else
                         ("greedy" if st.deterministic else "sampled"),
                         "route": _route(world, sub)})
    docs = [_task_json(run, plan_task(run, task, model), episodes, seed, simulate)
            for task in counted(tasks, "report: tasks", len(tasks), on_progress)]
    return {"format": FORMAT, "version": VERSION, "command": command,
            "versions": _versions(),
            "run": {"path": str(run.path), "settings": run.training_settings(),
                    "learner": run.learner_settings(), "subtasks": len(run.subtasks)},
            "settings": {"episodes": episodes, "seed": seed, "conditioned": conditioned,
                         "simulated_per_task": simulate},
            "world": _world_json(world), "subtasks": subtasks, "tasks": docs}


def _domain_document(run: TrainedRun, model: Any, tasks: Sequence[str], episodes: int,
                     seed: int, conditioned: bool, simulate: int, command: str,
                     on_progress: OnProgress | None) -> dict[str, Any]:
    """:func:`report_document` for a domain's run."""
    domain = run.domain
    scene = _scene(domain)
    subtasks = []
    for sub in domain.subtasks:
        st = run.statistics.get(sub.name)
        subtasks.append({"name": sub.name, "start": sub.start, "goal": sub.goal,
                         "area": sub.area, "exclude": [],
                         "success": None if st is None else st.success,
                         "cost": None if st is None else st.cost,
                         "mode": None if st is None else
                         ("greedy" if st.deterministic else "sampled"),
                         "route": _domain_route(domain, sub)})
    docs = [_task_json(run, plan_task(run, task, model), episodes, seed, simulate, scene)
            for task in counted(tasks, "report: tasks", len(tasks), on_progress)]
    source = run.source.to_json() if run.source is not None else None
    return {"format": FORMAT, "version": VERSION, "command": command,
            "versions": _versions(),
            "run": {"path": str(run.path), "settings": run.training_settings(),
                    "learner": run.learner_settings(), "subtasks": len(domain.subtasks)},
            "settings": {"episodes": episodes, "seed": seed, "conditioned": conditioned,
                         "simulated_per_task": simulate},
            "world": None,
            "domain": {"name": domain.name, "atoms": list(domain.atoms), "source": source},
            "scene": scene, "subtasks": subtasks, "tasks": docs}


def _asset(name: str) -> str:
    return resources.files("moprl.experiments").joinpath("report_assets", name).read_text(
        encoding="utf-8")


#: The template's placeholders, each replaced once, in one pass.
_PLACEHOLDER = re.compile(r"\{\{(TITLE|STYLE|SCRIPT|DATA)\}\}")


def report_html(doc: dict[str, Any]) -> str:
    """The page of a report document: the template with the style, the script and
    the document (as ``application/json``) inlined.

    Inside the data ``<`` and ``>`` are written as JSON's ``\\u003c`` and
    ``\\u003e``, so no string a user chose (a task's quoted atom, a world or subtask
    name, a path) can end the script element or switch the HTML parser into a mode
    that swallows the page (``<!--<script``: every such sequence starts with ``<``;
    ``&`` is plain text in a script element and stays); the placeholders are replaced
    in one pass, so a string that looks like one stays text."""
    data = json.dumps(finite_json(doc), separators=(",", ":"), allow_nan=False)
    data = data.replace("<", "\\u003c").replace(">", "\\u003e")
    title = "moprl report: " + ", ".join(t["task"] for t in doc["tasks"])
    parts = {"TITLE": _escape(title), "STYLE": _asset("report.css"),
             "SCRIPT": _asset("report.js"), "DATA": data}
    return _PLACEHOLDER.sub(lambda m: parts[m.group(1)], _asset("template.html"))


def _escape(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))


def write_report(doc: dict[str, Any], path: str | Path, force: bool = False) -> int:
    """Write the page of ``doc`` to ``path`` (atomically; another user's file only
    with ``force``); returns its size in bytes."""
    page = report_html(doc)
    write_output_text(path, page, force)
    return len(page.encode("utf-8"))
