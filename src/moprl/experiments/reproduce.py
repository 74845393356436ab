"""``moprl reproduce``: the thesis's experiments, our numbers next to the thesis's.

Sections (``--only`` picks a subset):

- ``comparison`` — thesis Figures 5.3/5.4, Table A.1: the five four-room tasks x
  {MOPRL small, MOPRL big, DiRL-style, SPECTRL-style, flat PPO}, success and cost of
  600 controller episodes, averaged over seeds, with the same per-task budget for
  every method (thesis: 100,000 steps);
- ``pareto`` — thesis Tables 5.3-5.5, Figure 5.7: nine rooms, every Pareto path of
  three tasks, estimated vs measured;
- ``scalability`` — thesis Table 5.6, Figures 5.8/5.9: product sizes and planning
  times of the ten tests;
- ``pac`` — thesis Tables 5.9-5.12: Hoeffding and Clopper-Pearson intervals and
  the cost bound for the eight tasks (safest paths);
- ``curves`` — learning curves: every method's success on every four-room task
  after training with each of :attr:`Budget.curve_steps` steps per task (thesis
  budget 100,000: 25k / 50k / 100k / 200k). Each point is a separate training with
  that budget (the step-size schedule anneals over the whole budget), so the
  point at the comparison's budget is the comparison's own result and is reused.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moprl.defaults import (
    EPISODES,
    FOUR_ROOM_TASKS,
    NINE_ROOM_TASKS,
    TASK_STEPS,
    THESIS_SEEDS,
    THESIS_STEPS,
)
from moprl.io import check_output, dumps_json, save_figure, write_output_text
from moprl.learning.config import PpoConfig
from moprl.learning.store import load_grid_run
from moprl.learning.train import train_run
from moprl.methods import METHODS, get, record
from moprl.methods.moprl import MoprlRun
from moprl.pipeline import evaluate_paths, plan_task, run_model
from moprl.planning import hlm_from_world, plan
from moprl.planning.plots import plot_front
from moprl.progress import OnProgress, counted, no_progress
from moprl.subtasks import generate, load_subtasks
from moprl.world import load_world

# Lazy imports: matplotlib is imported where a figure is drawn.

SECTIONS = ("comparison", "pareto", "scalability", "pac", "curves")
#: Sections run only when asked for (``--only rooms``, ``--only pointmaze``): DiRL's
#: 16-rooms benchmark; MuJoCo's PointMaze against flat RL (the robotics extra).
EXTRA_SECTIONS = ("rooms", "pointmaze")
ALL_SECTIONS = SECTIONS + EXTRA_SECTIONS

#: Thesis Table A.1 (success, cost); None where the method never succeeded.
THESIS_A1: dict[str, tuple[tuple[float, float | None], ...]] = {
    "spectrl": ((0.70, 23.3), (0.0, None), (0.56, 36.9), (0.0, None), (0.0, None)),
    "dirl": ((0.65, 17.3), (0.37, 43.6), (0.57, 24.2), (0.54, 24.8), (0.0, None)),
    "moprl-small": ((0.87, 26.1), (0.65, 46.5), (0.87, 25.9), (0.82, 29.1), (0.41, 96.3)),
    "moprl-big": ((0.72, 19.3), (0.31, 58.3), (0.62, 29.3), (0.56, 37.6), (0.13, 119.5)),
    "flat": ((math.nan, None),) * 5,
}
THESIS_SIZES = ("7x18", "13x36", "25x72", "143x422", "449x1282", "46x128", "227x796",
                "276x1033", "452x1596", "885x3118")


@dataclass(frozen=True)
class Budget:
    """Budgets of one reproduction.

    :param task_steps: training steps per task and method (thesis: 100,000).
    :param nine_steps: steps per nine-room subtask (thesis: 40,000).
    :param episodes: controller episodes (thesis: 600).
    :param seeds: seeds averaged over (thesis: 3).
    :param label: how the report names this budget.
    :param curve_steps: training steps per task and method of the learning curves.
    :param curve_seeds: seeds (0, 1, ...) the learning curves average over.
    :param maze_seeds: seeds (0, 1, ...) of the PointMaze comparison (issue: 0-4).
    """

    task_steps: int
    nine_steps: int
    episodes: int
    seeds: int
    label: str
    curve_steps: tuple[int, ...] = ()
    curve_seeds: int = 1
    maze_seeds: int = 5

    def to_json(self) -> dict[str, Any]:
        """The budget as stored in ``results.json`` (lists for tuples)."""
        out: dict[str, Any] = json.loads(json.dumps(self.__dict__))
        return out


FULL = Budget(TASK_STEPS, THESIS_STEPS["nine-rooms"], EPISODES, THESIS_SEEDS,
              "the thesis's budgets", (25_000, 50_000, TASK_STEPS, 200_000), 1)
QUICK = Budget(40_000, 4_000, EPISODES, 1, "QUICK: reduced budgets (40,000 steps per task and "
                                      "method, 4,000 per nine-room subtask, 1 seed)",
               (10_000, 20_000, 40_000), 1, 1)
TINY = Budget(512, 256, 40, 1, "TINY: smoke-test budgets, numbers are meaningless",
              (256, 512), 1, 1)


def _baseline_job(method: str, task: str, seed: int, steps: int, episodes: int,
                  config: dict[str, Any] | None = None) -> dict[str, Any]:
    """One (method, task, seed) cell of the comparison for a per-task method (the
    baselines), run in a worker process: train, run the controller, one record."""
    m = get(method)
    cfg = PpoConfig.from_json(config) if config is not None else PpoConfig()
    t0 = time.perf_counter()
    trained = m.train(load_world("four-rooms"), [task], steps, seed, episodes=episodes,
                      out=Path("."), workers=1, config=cfg)
    report = trained.report(task, episodes, seed)
    rec = record(m, task, seed, steps, report)
    if report is not None:
        rec["seconds"] = round(time.perf_counter() - t0, 1)
    return rec


def _moprl_records(out: Path, steps: int, seeds: range, episodes: int, workers: int,
                   log: Callable[[str], None], config: PpoConfig | None,
                   tag: str = "", on_progress: OnProgress | None = None,
                   what: str = "MOPRL runs") -> list[dict[str, Any]]:
    """The methods that train once for every task (MOPRL with small and big
    subtasks): ``steps`` per task, trained in ``out/runs``, every task simulated."""
    world = load_world("four-rooms")
    shared = [get(name, tag) for name in METHODS if name not in BASELINES]
    records: list[dict[str, Any]] = []
    cells = [(seed, method) for seed in seeds for method in shared]
    for seed, method in counted(cells, what, len(cells), on_progress):
        log(f"{method.name}, {steps} steps, seed {seed}: training")
        trained = method.train(world, FOUR_ROOM_TASKS, steps, seed, episodes=episodes,
                               out=out, workers=workers, config=config)
        for task in FOUR_ROOM_TASKS:
            records.append(record(method, task, seed, steps,
                                  trained.report(task, episodes, seed)))
    return records


def _baseline_records(jobs: list[tuple[str, str, int, int]], episodes: int, workers: int,
                      log: Callable[[str], None], config: PpoConfig | None,
                      on_progress: OnProgress | None = None, what: str = "baseline jobs",
                      ) -> list[dict[str, Any]]:
    """``(method, task, seed, steps)`` baseline cells, on ``workers`` processes (longest
    first, returned in the order given)."""
    log(f"{len(jobs)} baseline trainings on {workers} workers")
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i][3])
    cfg = None if config is None else config.to_json()
    with ProcessPoolExecutor(max_workers=max(1, workers),
                             mp_context=mp.get_context("spawn")) as ex:
        futures = {i: ex.submit(_baseline_job, jobs[i][0], jobs[i][1], jobs[i][2],
                                jobs[i][3], episodes, cfg) for i in order}
        results: dict[int, dict[str, Any]] = {}
        for k, i in enumerate(counted(order, what, len(order), on_progress)):
            results[i] = futures[i].result()
            log(f"baseline {k + 1}/{len(jobs)} done")
    return [results[i] for i in range(len(jobs))]


#: The methods trained once per task (in worker processes); the others train once
#: for every task.
BASELINES = tuple(m for m in METHODS if get(m).per_task)


def comparison(out: Path, budget: Budget, workers: int, log: Callable[[str], None],
               config: PpoConfig | None = None,
               on_progress: OnProgress | None = None) -> list[dict[str, Any]]:
    """Thesis Table A.1 with our numbers (every method with the learner ``config``)."""
    seeds = range(budget.seeds)
    records = _moprl_records(out, budget.task_steps, seeds, budget.episodes, workers,
                             lambda m: log(f"comparison: {m}"), config,
                             on_progress=on_progress, what="comparison: MOPRL runs")
    jobs = [(m, t, s, budget.task_steps) for s in seeds for m in BASELINES
            for t in FOUR_ROOM_TASKS]
    return records + _baseline_records(jobs, budget.episodes, workers,
                                       lambda m: log(f"comparison: {m}"), config,
                                       on_progress, "comparison: baseline jobs")


def curves(out: Path, budget: Budget, workers: int, log: Callable[[str], None],
           config: PpoConfig | None = None,
           reuse: list[dict[str, Any]] | None = None,
           on_progress: OnProgress | None = None) -> list[dict[str, Any]]:
    """Success of every method and task after each budget of :attr:`Budget.curve_steps`.

    :param reuse: comparison records (same learner settings); the points at the
        comparison's budget are taken from them instead of being trained again.
    """
    seeds = range(budget.curve_seeds)
    records: list[dict[str, Any]] = []
    jobs: list[tuple[str, str, int, int]] = []
    have = {(r["method"], r["task"], r["seed"]) for r in reuse or []
            if r.get("train_steps") == budget.task_steps}
    for steps in budget.curve_steps:
        kept = [dict(r) for r in reuse or [] if steps == budget.task_steps
                and r.get("train_steps") == steps and r["seed"] in seeds]
        records += [r for r in kept if r["method"] in BASELINES]
        mine = [r for r in kept if r["method"] not in BASELINES]
        if {(r["method"], r["task"], r["seed"]) for r in mine} == {
                (m, t, s) for m in METHODS if m not in BASELINES for t in FOUR_ROOM_TASKS
                for s in seeds}:
            records += mine
        else:
            records += _moprl_records(out, steps, seeds, budget.episodes, workers,
                                      lambda m: log(f"curves: {m}"), config, f"-{steps}",
                                      on_progress, f"curves: MOPRL runs at {steps:,} steps")
        jobs += [(m, t, s, steps) for s in seeds for m in BASELINES for t in FOUR_ROOM_TASKS
                 if not (steps == budget.task_steps and (m, t, s) in have)]
    records += _baseline_records(jobs, budget.episodes, workers,
                                 lambda m: log(f"curves: {m}"), config, on_progress,
                                 "curves: baseline jobs")
    for r in records:
        r.pop("report", None)
    return sorted(records, key=lambda r: (METHODS.index(r["method"]),
                                          FOUR_ROOM_TASKS.index(r["task"]),
                                          r["train_steps"], r["seed"]))


def pareto(out: Path, budget: Budget, workers: int, log: Callable[[str], None],
           config: PpoConfig | None = None,
           on_progress: OnProgress | None = None) -> list[dict[str, Any]]:
    """Thesis Tables 5.3-5.5: every nine-room Pareto path, estimated vs measured."""
    world = load_world("nine-rooms")
    run_dir = out / "runs" / "nine-rooms-seed0"
    log("pareto: training the 68 nine-room subtasks")
    train_run(world, load_subtasks("nine-rooms/all", world), run_dir, budget.nine_steps,
              min(EPISODES, budget.episodes), workers, seed=0, config=config)
    run = load_grid_run(run_dir)
    model = run_model(run, on_progress=on_progress)
    records = []
    for task in counted(NINE_ROOM_TASKS, "pareto: tasks", len(NINE_ROOM_TASKS), on_progress):
        result = plan_task(run, task, model)
        for rank, path in enumerate(result.paths, start=1):
            log(f"pareto: {task}: path {rank}/{len(result.paths)}")
            (ev,) = evaluate_paths(run, result, [path], budget.episodes, 0)
            records.append({"task": task, "rank": rank,
                            "estimated": ev.report.estimated.to_json(),
                            "measured": ev.report.measured.to_json(),
                            "clopper_pearson": ev.report.clopper_pearson.to_json(),
                            "path": list(path.subtasks)})
        if not result.paths:
            records.append({"task": task, "rank": 0, "unsat": result.explain()})
    return records


def scalability(log: Callable[[str], None], runs: int = 20,
                on_progress: OnProgress | None = None) -> list[dict[str, Any]]:
    """Thesis Table 5.6 with moprl's product and timings (synthetic statistics)."""
    tests = [("four-rooms", t) for t in (
        "F g", "F (p & F g)", "F (g & F (p & F (g & F start)))",
        "F g & F start & F p & F d1 & F d2",
        "F g & F start & F p & F d1 & F d2 & F d3 & F d4")] + [("nine-rooms", t) for t in (
            "F g & F p & G !R5", "F y & F c & F p & F g",
            "F (g & F (p & F (g & F start))) | (F y & (F (g & F y & (F p & (F c & (F g & "
            "(F p & F start)))))))",
            "F y & F c & F p & F g & F d3", "F y & F c & F p & F g & F d3 & F d7")]
    hlms = {}
    for name in ("four-rooms", "nine-rooms"):
        world = load_world(name)
        subs = generate(world)
        rng = np.random.default_rng(0)
        hlms[name] = hlm_from_world(world, subs, {
            s.name: (float(rng.uniform(0.75, 1.0)), float(rng.uniform(4, 14))) for s in subs})
    records = []
    for i, (name, task) in enumerate(counted(tests, "scalability: tests", len(tests),
                                             on_progress)):
        log(f"scalability: test {i + 1}")
        builds, searches = [], []
        for _ in range(runs):
            r = plan(hlms[name], task)
            builds.append(r.build_seconds)
            searches.append(r.search_seconds)
        records.append({"test": i + 1, "world": name, "task": task,
                        "dfa_states": r.dfa.num_states, "product": r.product.size,
                        "thesis_product": THESIS_SIZES[i],
                        "build_ms": statistics.median(builds) * 1e3,
                        "search_ms": statistics.median(searches) * 1e3,
                        "paths": len(r.paths)})
    return records


def pac(out: Path, budget: Budget, log: Callable[[str], None],
        on_progress: OnProgress | None = None) -> list[dict[str, Any]]:
    """Thesis Tables 5.9-5.12: guarantees for the safest path of the eight tasks."""
    records = []
    worlds = (("four-rooms", FOUR_ROOM_TASKS, "moprl-small-seed0"),
              ("nine-rooms", NINE_ROOM_TASKS, "nine-rooms-seed0"))
    for world_name, tasks, run_name in counted(worlds, "pac: worlds", len(worlds),
                                               on_progress):
        run_dir = out / "runs" / run_name
        if not (run_dir / "manifest.json").is_file():
            log(f"pac: no run {run_dir} (run the comparison/pareto sections first)")
            continue
        run = load_grid_run(run_dir)
        for task in tasks:
            log(f"pac: {task}")
            report = MoprlRun(run).report(task, budget.episodes, 1)
            if report is None:  # no subtask sequence satisfies the task at this budget
                records.append({"world": world_name, "task": task, "measured": None,
                                "unsat": True})
                continue
            rep = report.to_json()
            records.append({"world": world_name, "task": task, "measured": rep["measured"],
                            "hoeffding": rep["hoeffding"],
                            "clopper_pearson": rep["clopper_pearson"],
                            "cost_bound": rep["cost_bound"]})
    return records


def _md(text: str) -> str:
    """Code-formatted table cell text (``|`` escaped for Markdown tables)."""
    return "`" + text.replace("|", "\\|") + "`"


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def agreement(records: list[dict[str, Any]]) -> tuple[int, int, int] | None:
    """How well plans predicted the controller over the records that keep the plan's
    estimate and the measured interval: (estimates inside the measured 95%
    Clopper-Pearson interval, estimated costs within 3% or 1 step of the measured
    mean cost, paths); ``None`` when no record does."""
    rs = [r for r in records if r.get("estimated") and r.get("clopper_pearson")]
    if not rs:
        return None
    inside = sum(r["clopper_pearson"]["low"] <= r["estimated"]["success"]
                 <= r["clopper_pearson"]["high"] for r in rs)
    costs = 0
    for r in rs:
        measured = r["measured"]["cost"] if "measured" in r else r.get("cost")
        est = r["estimated"]["cost"]
        if measured is not None and est is not None:
            costs += abs(est - measured) <= max(1.0, 0.03 * measured)
    return inside, costs, len(rs)


def _agreement_line(records: list[dict[str, Any]]) -> list[str]:
    found = agreement(records)
    if found is None:
        return []
    inside, costs, n = found
    return [f"The plan's estimate lies inside the measured 95% Clopper-Pearson interval "
            f"on {inside} of {n} simulated paths; the estimated cost is within 3% (or 1 "
            f"step) of the measured mean cost on {costs} of {n}.", ""]


def report_markdown(results: dict[str, Any], budget: Budget, command: str) -> str:
    """The report: every table, our numbers next to the thesis's."""
    lines = ["# moprl reproduction of the MOPRL thesis", "",
             f"Budgets: {budget.label}. Command: `{command}`.", ""]
    if results.get("html"):
        lines += [f"Explore the four-room Pareto paths in [{results['html']}]({results['html']}) "
                  "(open it in a browser: the fronts, the paths on the map, the guarantees, "
                  "an episode of each path).", ""]
    if "comparison" in results:
        recs = results["comparison"]
        lines += ["## Comparison (thesis Table A.1, Figures 5.3/5.4)", "",
                  f"Success / cost of {budget.episodes} controller episodes, mean over "
                  f"{budget.seeds} seed(s); the thesis's Table A.1 in parentheses (flat PPO: "
                  "not in the thesis).", "",
                  "| method | " + " | ".join(_md(t) for t in FOUR_ROOM_TASKS) + " |",
                  "|---|" + "---|" * len(FOUR_ROOM_TASKS)]
        for method in METHODS:
            cells = []
            for i, task in enumerate(FOUR_ROOM_TASKS):
                rs = [r for r in recs if r["method"] == method and r["task"] == task]
                if not rs:
                    cells.append("–")
                    continue
                p = statistics.mean(r["success"] for r in rs)
                costs = [r["cost"] for r in rs if r["cost"] is not None]
                c = statistics.mean(costs) if costs else None
                tp, tc = THESIS_A1[method][i]
                thesis = "" if isinstance(tp, float) and math.isnan(tp) else \
                    f" ({tp:.2f} / {_fmt(tc, 1)})"
                cells.append(f"{p:.2f} / {_fmt(c, 1)}{thesis}")
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
        lines += _agreement_line([r for r in recs if r["method"] not in BASELINES])
    if "pareto" in results:
        lines += ["## Nine rooms: every Pareto path (thesis Tables 5.3-5.5)", "",
                  "| task | rank | est. p | meas. p | diff | est. cost | meas. cost | diff |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        gaps_p, gaps_c = [], []
        for r in results["pareto"]:
            if r.get("unsat"):
                lines.append(f"| {_md(r['task'])} | – | no plan | – | – | – | – | – |")
                continue
            e, m = r["estimated"], r["measured"]
            dp = m["success"] - e["success"]
            dc = None if m["cost"] is None else m["cost"] - e["cost"]
            gaps_p.append(abs(dp))
            if dc is not None:
                gaps_c.append(abs(dc))
            lines.append(f"| {_md(r['task'])} | {r['rank']} | {e['success']:.3f} | "
                         f"{m['success']:.3f} | {dp:+.3f} | {e['cost']:.1f} | "
                         f"{_fmt(m['cost'], 1)} | {_fmt(dc, 1)} |")
        lines += ["", f"Largest gaps: {max(gaps_p, default=0):.3f} in probability, "
                      f"{max(gaps_c, default=0):.1f} in cost (thesis: 0.05 and 5.5).", ""]
        lines += _agreement_line(results["pareto"])
    if "scalability" in results:
        lines += ["## Planning scalability (thesis Table 5.6, Figures 5.8/5.9)", "",
                  "| test | DFA states | product | thesis product | build ms | search ms | "
                  "paths |", "|---:|---:|---:|---:|---:|---:|---:|"]
        for r in results["scalability"]:
            lines.append(f"| {r['test']} | {r['dfa_states']} | {r['product']} | "
                         f"{r['thesis_product']} | {r['build_ms']:.2f} | {r['search_ms']:.2f} "
                         f"| {r['paths']} |")
        lines += ["", "Thesis: every product built in < 1 s, every search < 0.15 s.", ""]
    if "pac" in results:
        lines += ["## PAC guarantees (thesis Tables 5.9-5.12)", "",
                  "| task | episodes | p̂ | Hoeffding ±eps @ conf | Clopper-Pearson 95% | "
                  "a | b | cost eps | cost conf | n |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in results["pac"]:
            if r.get("measured") is None:
                lines.append(f"| {_md(r['task'])} | no satisfying subtask sequence at this "
                             "budget (a subtask it needs never succeeded) |" + " |" * 8)
                continue
            m, h, cp, cb = r["measured"], r["hoeffding"], r["clopper_pearson"], r["cost_bound"]
            conf = None if cb.get("delta") is None else 1 - cb["delta"]
            lines.append(f"| {_md(r['task'])} | {m['episodes']} | {m['success']:.3f} | "
                         f"±{h['epsilon']} @ {h['confidence']:.3f} | "
                         f"[{cp['low']:.3f}, {cp['high']:.3f}] | {_fmt(cb['lower'])} | "
                         f"{_fmt(cb.get('upper'), 0)} | {_fmt(cb.get('epsilon'), 1)} | "
                         f"{_fmt(conf, 3)} | {cb.get('n')} |")
        lines += ["", "Thesis: n = 600, eps = 0.05 -> confidence 0.90 for success; cost "
                      "bounds with a = obstacle-free shortest cost, b = 3a, eps = 0.05 b.", ""]
    if "curves" in results:
        table = curve_table(results["curves"])
        steps = sorted({n for by in table.values() for n in by})
        seeds = len({r["seed"] for r in results["curves"]})
        lines += ["## Learning curves", "",
                  f"Success of {budget.episodes} controller episodes after training with "
                  "each budget "
                  f"(steps per task and method; a separate training per budget), mean over "
                  f"{seeds} seed(s). Figure: `curves.png`.", "",
                  "| method | task | " + " | ".join(f"{n:,}" for n in steps) + " |",
                  "|---|---|" + "---:|" * len(steps)]
        for method in METHODS:
            for task in FOUR_ROOM_TASKS:
                by = table.get((method, task), {})
                lines.append(f"| {method} | {_md(task)} | "
                             + " | ".join(_fmt(by.get(n)) for n in steps) + " |")
        lines.append("")
    if "rooms" in results:
        from moprl.experiments import rooms

        seeds = len({r["seed"] for r in results["rooms"]})
        lines += ["## DiRL's 16 rooms (phi1-phi5, continuous actions)", "",
                  f"MOPRL over {seeds} seed(s): each task trains only the subtasks its "
                  "product can use; samples counted as DiRL counts them (every training and "
                  "estimation step of those subtasks); CPU s = the subtasks' training and "
                  "estimation on one core; wall s = this run's (2 workers), plan and "
                  "controller runs included. DiRL: its own code on one core, seed 0, 100 ARS "
                  "iterations per edge. Avoid parts as written (the avoided centre is a "
                  "violation; DiRL's code never enforces them). Figure: `rooms.png`.", "",
                  *rooms.markdown(results["rooms"]), ""]
    if "pointmaze" in results:
        from moprl.experiments import pointmaze

        seeds = len({r["seed"] for r in results["pointmaze"]})
        lines += ["## MuJoCo's PointMaze (large maze, phi1-phi5)", "",
                  f"{seeds} seed(s). MOPRL trains the subtasks each task can use to a target "
                  "(docs/pointmaze.md); samples count every training, estimation and pair "
                  "step; the flat baselines (one PPO policy on the maze x the task's "
                  "automaton, sparse or shaped) get as many environment steps as MOPRL's "
                  "samples for the same task and seed, at most "
                  f"{pointmaze.FLAT_CAP:,} ('(cap)': stopped there).", "",
                  *pointmaze.markdown(results["pointmaze"]), ""]
    return "\n".join(lines) + "\n"


def plot_comparison(records: list[dict[str, Any]], out: Path, force: bool = False) -> None:
    """Bar chart of success per task and method (thesis Figure 5.3 style)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.8))
    width = 0.16
    for k, method in enumerate(METHODS):
        vals = []
        for task in FOUR_ROOM_TASKS:
            rs = [r["success"] for r in records if r["method"] == method and r["task"] == task]
            vals.append(statistics.mean(rs) if rs else 0.0)
        ax.bar(np.arange(len(FOUR_ROOM_TASKS)) + (k - 2) * width, vals, width, label=method)
    n_tasks = len(FOUR_ROOM_TASKS)
    ax.set_xticks(range(n_tasks), [f"task {i + 1}" for i in range(n_tasks)])
    ax.set_ylabel("success probability")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, ncol=5)
    try:
        save_figure(fig, out, force)
    finally:
        plt.close(fig)


def curve_table(records: list[dict[str, Any]]) -> dict[tuple[str, str], dict[int, float]]:
    """Mean success over seeds by (method, task) and training steps."""
    cells: dict[tuple[str, str], dict[int, list[float]]] = {}
    for r in records:
        cells.setdefault((r["method"], r["task"]), {}).setdefault(
            int(r["train_steps"]), []).append(float(r["success"]))
    return {k: {n: statistics.mean(v) for n, v in sorted(by.items())}
            for k, by in cells.items()}


def plot_curves(records: list[dict[str, Any]], out: Path, force: bool = False) -> None:
    """One panel per task: success against training steps per method (log x axis)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    table = curve_table(records)
    fig, axes = plt.subplots(1, len(FOUR_ROOM_TASKS), figsize=(15, 3.4), sharey=True)
    for i, (ax, task) in enumerate(zip(axes, FOUR_ROOM_TASKS, strict=True)):
        for method in METHODS:
            pts = table.get((method, task))
            if pts:
                ax.plot(list(pts), list(pts.values()), marker="o", label=method)
        ax.set_xscale("log")
        ticks = sorted({n for by in table.values() for n in by})
        ax.set_xticks(ticks, [f"{n / 1000:g}k" for n in ticks])
        ax.minorticks_off()
        ax.set_title(f"task {i + 1}: {task}", fontsize=8)
        ax.set_xlabel("training steps per task")
        ax.set_ylim(-0.02, 1.02)
    axes[0].set_ylabel("success probability")
    axes[0].legend(fontsize=7)
    try:
        save_figure(fig, out, force)
    finally:
        plt.close(fig)


def reproduce(out: str | Path, budget: Budget, sections: tuple[str, ...] = SECTIONS,
              workers: int = 2, *, log: Callable[[str], None] = print,
              command: str = "moprl reproduce", config: PpoConfig | None = None,
              force: bool = False, on_progress: OnProgress | None = None) -> dict[str, Any]:
    """Run the chosen sections and write ``report.md``, ``results.json`` and figures.

    Sections not run now but present in ``out/results.json`` from an earlier run
    with the same budget and learner settings are kept, so a reproduction can be
    done in parts.

    :param config: the learner settings of every method (default: the defaults).
    :param force: replace existing files in ``out`` that moprl did not write (checked
        before any work starts, :func:`moprl.io.check_output`).
    :param on_progress: ``(what, done, total)`` for the sections (``"sections"``) and
        the jobs of each (``"comparison: baseline jobs"``, ...; :mod:`moprl.progress`).
    """
    out = Path(out)
    for name in output_files(sections):
        check_output(out / name, force)
    out.mkdir(parents=True, exist_ok=True)
    cfg = config if config is not None else PpoConfig()
    results: dict[str, Any] = {"budget": budget.to_json(), "learner": cfg.to_json(),
                               "sections": list(sections)}
    previous = out / "results.json"
    if previous.is_file():  # sections run earlier with the same budget are kept
        try:
            old = json.loads(previous.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = {}
        if old.get("budget") == budget.to_json() and \
                old.get("learner", PpoConfig().to_json()) == results["learner"]:
            for name in ALL_SECTIONS:
                if name not in sections and name in old:
                    results[name] = old[name]
            results["sections"] = [n for n in ALL_SECTIONS if n in results or n in sections]
    t0 = time.perf_counter()
    report = on_progress or no_progress
    done = 0

    def section_done() -> None:
        nonlocal done
        done += 1
        report("sections", done, len(sections))

    report("sections", 0, len(sections))
    if "comparison" in sections:
        results["comparison"] = comparison(out, budget, workers, log, cfg, on_progress)
        plot_comparison(results["comparison"], out / "comparison.png", force)
        section_done()
    if "pareto" in sections:
        results["pareto"] = pareto(out, budget, workers, log, cfg, on_progress)

        for i, task in enumerate(NINE_ROOM_TASKS, start=1):
            rs = [r for r in results["pareto"] if r["task"] == task and not r.get("unsat")]
            if rs:
                plot_front([("estimated", [(r["estimated"]["cost"], r["estimated"]["success"])
                                           for r in rs]),
                            ("measured", [(r["measured"]["cost"] or 0.0,
                                           r["measured"]["success"]) for r in rs])],
                           out / f"pareto-task{i}.png", title=task, force=force)
        section_done()
    if "scalability" in sections:
        results["scalability"] = scalability(log, on_progress=on_progress)
        section_done()
    if "pac" in sections:
        results["pac"] = pac(out, budget, log, on_progress)
        section_done()
    if "curves" in sections:
        results["curves"] = curves(out, budget, workers, log, cfg,
                                   results.get("comparison"), on_progress)
        plot_curves(results["curves"], out / "curves.png", force)
        section_done()
    if "rooms" in sections:
        from moprl.experiments import rooms

        seeds = tuple(range(budget.seeds))
        results["rooms"] = rooms.rooms_benchmark(
            out, seeds=seeds, steps=min(rooms.ROOMS_STEPS, budget.task_steps),
            episodes=min(EPISODES, budget.episodes), workers=workers, config=config, log=log)
        rooms.plot(results["rooms"], out / "rooms.png", force)
        section_done()
    if "pointmaze" in sections:
        from moprl.experiments import pointmaze

        results["pointmaze"] = pointmaze.pointmaze_benchmark(
            out, seeds=tuple(range(budget.maze_seeds)), episodes=min(EPISODES, budget.episodes),
            workers=workers, log=log)
        section_done()
    html = _html_report(out, budget, command, force, on_progress)
    if html is not None:
        results["html"] = html
    results["seconds"] = round(time.perf_counter() - t0, 1)
    write_output_text(out / "results.json",
                      dumps_json(results, indent=2) + "\n", force)
    write_output_text(out / "report.md", report_markdown(results, budget, command), force)
    return results


def _html_report(out: Path, budget: Budget, command: str, force: bool,
                 on_progress: OnProgress | None) -> str | None:
    """``report.html`` beside ``report.md``: the explorable report of the five
    four-room tasks over MOPRL's (small subtasks, seed 0) run of the comparison, when
    that run exists; its file name, else ``None``."""
    from moprl.experiments.html_report import report_document, write_report

    run_dir = out / "runs" / "moprl-small-seed0"
    if not (run_dir / "manifest.json").is_file():
        return None
    doc = report_document(load_grid_run(run_dir), FOUR_ROOM_TASKS, episodes=budget.episodes,
                          seed=0, command=command, on_progress=on_progress)
    write_report(doc, out / "report.html", force)
    return "report.html"


def output_files(sections: tuple[str, ...]) -> list[str]:
    """The files :func:`reproduce` writes into its folder for these sections (run
    directories under ``runs/`` aside)."""
    names = ["results.json", "report.md", "report.html"]
    if "comparison" in sections:
        names.append("comparison.png")
    if "pareto" in sections:
        names += [f"pareto-task{i}.png" for i in range(1, len(NINE_ROOM_TASKS) + 1)]
    if "curves" in sections:
        names.append("curves.png")
    if "rooms" in sections:
        names.append("rooms.png")
    return names
