"""``moprl demo``: the main job end to end on four rooms.

Train the 20 small four-room subtasks at the thesis's budget (reused when the run
directory already holds them), plan the thesis's five four-room tasks, draw each
Pareto front and the cheapest and safest path on the map, and simulate both paths
as controllers with their guarantees (the same seed for every path).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from moprl.control.report import PathReport
from moprl.defaults import EPISODES, FOUR_ROOM_TASKS, THESIS_STEPS
from moprl.io import check_output
from moprl.learning.store import load_grid_run
from moprl.learning.train import train_run
from moprl.pipeline import evaluate_paths, plan_task, run_model
from moprl.planning.plots import draw_path, plot_front
from moprl.progress import OnProgress, counted, no_progress
from moprl.subtasks import load_subtasks
from moprl.world import load_world

#: The stage name of the training in progress reports.
TRAINING = "training subtasks"

#: The demo's world and subtask set.
WORLD = "four-rooms"
SUBTASKS = "four-rooms/small"


@dataclass(frozen=True)
class DemoRow:
    """One row of the demo: a simulated path of a task, or a task without a plan.

    :param task: the task.
    :param report: the simulated path's report (``None`` when unsatisfiable).
    :param unsat: why no subtask sequence satisfies the task.
    """

    task: str
    report: PathReport | None = None
    unsat: str | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (``moprl demo --json``)."""
        if self.report is None:
            return {"task": self.task, "choice": "-", "unsat": self.unsat}
        return self.report.to_json()


def demo(out: str | Path, episodes: int = EPISODES, workers: int | None = None,
         seed: int = 0, *, log: Callable[[str], None] = print,
         conditioned: bool = True, force: bool = False,
         on_progress: OnProgress | None = None) -> list[DemoRow]:
    """Run the demo into ``out`` (the run in ``out/run``, plots beside it).

    :param out: output directory.
    :param episodes: controller episodes per path.
    :param workers: training worker processes (default: cores).
    :param seed: the run's seed and the simulations' seed.
    :param log: progress messages.
    :param conditioned: plan with the conditioned model (see
        :func:`moprl.pipeline.run_model`); ``False``: the thesis's.
    :param force: replace existing plots in ``out`` that moprl did not write (checked
        before training, :func:`moprl.io.check_output`).
    :param on_progress: ``(what, done, total)`` for the subtasks trained, the pairs
        measured and the tasks planned and simulated (:mod:`moprl.progress`).
    """
    world = load_world(WORLD)
    out = Path(out)
    for i in range(1, len(FOUR_ROOM_TASKS) + 1):
        for name in ("front", "cheapest", "safest"):
            check_output(out / f"task{i}-{name}.png", force)
    steps = THESIS_STEPS[world.name]
    log(f"training the 20 small four-room subtasks ({steps:,} steps each) into "
        f"{out / 'run'} (reused if present)...")
    subtasks = load_subtasks(SUBTASKS, world)
    report = on_progress or no_progress
    finished: set[str] = set()

    def trained(name: str, done: int, episodes: int, successes: int) -> None:
        if episodes < 0:  # a subtask trained and estimated
            finished.add(name)
            report(TRAINING, len(finished), len(subtasks))

    report(TRAINING, 0, len(subtasks))
    train_run(world, subtasks, out / "run", steps, EPISODES, workers, seed=seed,
              on_progress=trained)
    report(TRAINING, len(subtasks), len(subtasks))  # reused subtasks count as done
    run = load_grid_run(out / "run")
    if conditioned:
        log("measuring consecutive subtasks with the run's policies (kept in the run)...")
    model = run_model(run, conditioned=conditioned, on_progress=on_progress)
    rows = []
    tasks = counted(FOUR_ROOM_TASKS, "planning and simulating tasks", len(FOUR_ROOM_TASKS),
                    on_progress)
    for i, task in enumerate(tasks, start=1):
        result = plan_task(run, task, model)
        if not result.satisfiable:
            rows.append(DemoRow(task, unsat=result.explain()))
            continue
        picks = [("cheapest", result.cheapest()), ("safest", result.safest())]
        if result.cheapest() is result.safest():
            picks = picks[:1]
        plot_front([("estimated", [(p.cost, p.success) for p in result.paths])],
                   out / f"task{i}-front.png", title=f"Pareto front: {task}", force=force)
        for choice, path in picks:
            draw_path(result, path, out / f"task{i}-{choice}.png", force)
        evals = evaluate_paths(run, result, [p for _, p in picks], episodes, seed,
                               choices=[c for c, _ in picks])
        rows.extend(DemoRow(task, ev.report) for ev in evals)
    return rows
