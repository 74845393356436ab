"""The application layer: a trained run, a task and a pick in, a typed report out.

The chain every front end needs (``moprl run``, ``moprl demo``, ``moprl
reproduce``, a script) lives here once::

    run = load_run("runs/four-rooms-small-seed0")
    ev = evaluate(run, "F g & G !r3", pick="safest", episodes=600)
    ev.report.measured.success, ev.report.clopper_pearson.low

:func:`run_model` builds a run's high-level model from its world, subtasks and
estimated statistics; :func:`plan_task` plans a task over it; :func:`pick_path`
picks a Pareto path (``"safest"``, ``"cheapest"`` or a 1-based rank);
:func:`evaluate_paths` simulates paths as controllers (the task's DFA compiled
once) and reports them with their guarantees (:class:`~moprl.control.report.PathReport`).
Torch is imported only when policies are loaded.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from moprl.control.controller import Simulation
from moprl.control.pairs import PAIR_EPISODES, fresh_cost, fresh_success, pair_cost, pair_success
from moprl.control.report import PathReport, path_report
from moprl.control.runs import base_model, measure_pairs, simulate_run_path
from moprl.defaults import CONTROLLER_STEPS, EPISODES
from moprl.errors import MoprlError, Unsatisfiable
from moprl.learning.runs import TrainedRun
from moprl.learning.store import RunError, lock_holder
from moprl.planning import Hlm, ParetoPath, Plan, plan
from moprl.planning import conditioned as hlm_conditioned
from moprl.progress import OnProgress
from moprl.tasks.automaton import Dfa

__all__ = ["Evaluation", "episode_cap", "evaluate", "evaluate_paths", "pick_path", "plan_task",
           "run_model"]

def run_model(run: TrainedRun, conditioned: bool = True,
              pair_episodes: int = PAIR_EPISODES, *, fresh: bool = True,
              on_pair_steps: Callable[[int], None] | None = None,
              on_progress: OnProgress | None = None, workers: int | None = None) -> Hlm:
    """The high-level model of a trained run: its subtasks with their estimated
    success and cost (subtasks never completed are left out by the planner).

    :param run: any trained run (:func:`moprl.learning.load_run`): a grid's measures
        its pairs in the batched world, any other domain's through the domain.
    :param conditioned: let a subtask's success depend on the one before it where
        both work in a room with obstacles (any domain: chained subtasks), and take
        each subtask's success from a fresh start with as many episodes
        (:mod:`moprl.control.pairs`: measured once per run with its policies and kept
        in the run directory; the first call loads torch and takes a fraction of a
        second per pair); a run whose ``conditioned_costs`` is true also takes the
        costs so. ``False``: the thesis's model, a product of the training's
        independent estimates.
    :param pair_episodes: controller episodes per dependent pair.
    :param fresh: (a domain run) also measure each subtask from a fresh start (those
        that start at the domain's start vertex always are, from its initial state).
    :param on_pair_steps: (a domain run) called with the environment steps of each
        pair measurement made.
    :param on_progress: ``(what, done, total)`` for each pair measured
        (:mod:`moprl.progress`; nothing when the counts are read back).
    :param workers: processes measuring the pairs (``None``: one per core; the counts
        do not depend on it).
    """
    stats = run.stats_pairs()
    if not run.statistics:  # nothing to plan with: not "unsatisfiable"
        holder = lock_holder(run.path)
        raise RunError(f"{run.path}: 0 of {len(run.subtasks)} subtasks are trained"
                       + (f"; {holder} is training it: plan when it has finished" if holder
                          else "; train them first (moprl train)"))
    counts = (measure_pairs(run, pair_episodes, fresh=fresh, on_steps=on_pair_steps,
                            on_progress=on_progress, workers=workers)
              if conditioned else [])
    if not counts:  # the thesis's model (asked for, or no policies to measure with)
        return base_model(run, stats)
    alone = fresh_success(counts)
    if run.conditioned_costs:
        alone_cost = fresh_cost(counts)
        base = base_model(run, {n: (alone.get(n, p), alone_cost.get(n, c))
                                for n, (p, c) in stats.items()})
        return hlm_conditioned(base, pair_success(counts), pair_cost(counts))
    base = base_model(run, {n: (alone.get(n, p), c) for n, (p, c) in stats.items()})
    return hlm_conditioned(base, pair_success(counts))


def plan_task(run: TrainedRun, task: str, model: Hlm | None = None) -> Plan:
    """Every Pareto-optimal subtask sequence of ``run`` for ``task``.

    :param model: ``run_model(run)`` when the caller plans several tasks (built
        here otherwise).
    """
    return plan(model if model is not None else run_model(run), task)


def pick_path(result: Plan, pick: str | int) -> ParetoPath:
    """A Pareto path of ``result``: ``"safest"``, ``"cheapest"`` or a 1-based rank
    (by cost, as the front is sorted).

    :raises Unsatisfiable: when the front is empty.
    :raises MoprlError: for an unknown pick or a rank beyond the front.
    """
    if not result.satisfiable:
        raise Unsatisfiable(result.explain())
    if pick == "safest":
        return result.safest()
    if pick == "cheapest":
        return result.cheapest()
    try:
        k = int(pick)
    except ValueError:
        raise MoprlError(f"pick must be safest, cheapest or a rank, not {pick!r}",
                         hint="pick") from None
    if not 1 <= k <= len(result.paths):
        raise MoprlError(f"pick {k}: the front has {len(result.paths)} path(s)", hint="pick")
    return result.paths[k - 1]


@dataclass(frozen=True)
class Evaluation:
    """One simulated Pareto path.

    :param path: the path (its subtasks and estimated success and cost).
    :param simulation: the controller's episodes.
    :param report: the measured performance with its guarantees.
    """

    path: ParetoPath
    simulation: Simulation
    report: PathReport


def episode_cap(run: TrainedRun, path: ParetoPath) -> int:
    """The step cap of a controller episode of ``path`` when none is given: the
    thesis's :data:`~moprl.defaults.CONTROLLER_STEPS` on a grid world (its tables are
    measured with it), and on any other domain the sum of the path's subtask step caps
    (each subtask stops at its own cap anyway, so this cap never cuts a path short: a
    path across PointMaze's large maze needs hundreds to thousands of steps)."""
    if run.world is not None:
        return CONTROLLER_STEPS
    caps = {s.name: s.max_steps for s in run.domain.subtasks}
    return sum(caps[n] for n in path.subtasks)


def evaluate_paths(run: TrainedRun, result: Plan, paths: Sequence[ParetoPath],
                   episodes: int = EPISODES, seed: int = 0, *, deterministic: bool = False,
                   max_steps: int | None = None, record: bool = False,
                   choices: Sequence[str | None] | None = None) -> list[Evaluation]:
    """Simulate each path of ``result`` as a controller over ``run``'s policies and
    report it (the task's DFA is compiled once for all of them).

    :param run: the trained run.
    :param result: the plan the paths belong to.
    :param paths: paths of ``result.paths``.
    :param episodes: controller episodes per path.
    :param seed: simulation seed (the same for every path).
    :param deterministic: greedy actions for every subtask (otherwise each subtask
        acts in the mode it was estimated with).
    :param max_steps: step cap of an episode (``None``: each path's
        :func:`episode_cap`).
    :param record: keep episode 0's trajectory (for animations).
    :param choices: per path, how it was picked (kept in its report).
    """
    labels = list(choices) if choices is not None else [None] * len(paths)
    if len(labels) != len(paths):
        raise ValueError(f"{len(labels)} choices for {len(paths)} paths")
    out = []
    dfa: Dfa | None = None
    for path, choice in zip(paths, labels, strict=True):
        cap = episode_cap(run, path) if max_steps is None else max_steps
        sim, dfa = simulate_run_path(run, result, path, episodes, seed,
                                     deterministic=deterministic, max_steps=cap,
                                     record=record, dfa=dfa)
        estimates = (list(path.edge_success) if path.edge_success
                     else [run.statistics[n].success for n in path.subtasks])
        greedy = [deterministic or bool(getattr(run.statistics.get(n), "deterministic",
                                                False)) for n in path.subtasks]
        rep = path_report(result.task, path.subtasks, (path.success, path.cost), run.world,
                          dfa, sim, choice=choice, subtask_success=estimates, greedy=greedy)
        out.append(Evaluation(path, sim, rep))
    return out


def evaluate(run: TrainedRun, task: str | Plan, pick: str | int = "safest",
             episodes: int = EPISODES, seed: int = 0, *, deterministic: bool = False,
             max_steps: int | None = None, record: bool = False) -> Evaluation:
    """Plan ``task`` over ``run`` (unless a plan is given), pick a path and simulate
    it (see :func:`evaluate_paths`).

    :raises Unsatisfiable: when no subtask sequence satisfies the task.
    """
    result = task if isinstance(task, Plan) else plan_task(run, task)
    path = pick_path(result, pick)
    return evaluate_paths(run, result, [path], episodes, seed, deterministic=deterministic,
                          max_steps=max_steps, record=record, choices=[str(pick)])[0]
