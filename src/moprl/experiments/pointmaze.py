"""MOPRL on MuJoCo's PointMaze beside flat RL on the product (``moprl reproduce --only
pointmaze``; docs/pointmaze.md).

Per task of :data:`~moprl.domains.pointmaze.PHI` and seed:

- **moprl**: the subtasks the task's product can use (``useful_subtasks`` under the
  prior that every subtask succeeds at its step cap) trained to a target (rounds of
  :data:`STEPS` steps until the Clopper-Pearson lower end of the estimate reaches
  ``target``, at most ``target_steps``), the chained pairs measured by the
  controller, the task planned, its safest path run; samples counted as the rooms
  count them (every training, estimation and pair-measurement step); a run per seed
  shared by the tasks, each task charged the subtasks it uses;
- **moprl-map-free**: the same with policies that see only position, velocity and
  the goal vector, shaped by the straight distance (``map_free=True``);
- **flat** and **flat-shaped**: one PPO policy on the maze x the task's automaton
  (:mod:`moprl.baselines.maze_product`), trained for as many environment steps as
  moprl's samples for that task and seed (at most ``flat_cap``: the record then says
  at which budget it stopped), sparse or with potential-based shaping.

Every method's success is measured over ``episodes`` controller episodes from the
start cell, with one step cap (:data:`HORIZON`).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from moprl.control.pairs import DOMAIN_RULE
from moprl.domains.pointmaze import MAZES, PHI, Maze, PointMazeDomain
from moprl.experiments.rooms import ROOMS_CONFIG
from moprl.learning.config import PpoConfig
from moprl.learning.domain_run import DomainRun
from moprl.learning.train import forked_map
from moprl.pipeline import evaluate_paths, plan_task, run_model
from moprl.planning.select import train_for

__all__ = ["HORIZON", "METHODS", "RECORDS", "STEPS", "flat_baseline", "markdown",
           "pointmaze_benchmark", "summary"]

#: The learner of the subtasks and of the product baselines: the rooms' settings.
CONFIG: PpoConfig = ROOMS_CONFIG
#: Training steps of a subtask per round.
STEPS = 30_000
#: The subtasks' target success (the lower end of the Clopper-Pearson interval).
TARGET = 0.99
#: The most training steps one subtask may take to reach the target.
TARGET_STEPS = 300_000
#: The step cap of every method's controller episodes (0.01 s a step: 30 s).
HORIZON = 3000
#: Controller episodes per chained pair.
PAIR_EPISODES = 600
#: The most environment steps a flat baseline trains (moprl's samples run to millions).
FLAT_CAP = 300_000
#: The methods, in the report's order.
METHODS = ("moprl", "moprl-map-free", "flat", "flat-shaped")


def _view(run: DomainRun, names: Sequence[str]) -> DomainRun:
    keep = set(names)
    return replace(run, statistics={k: v for k, v in run.statistics.items() if k in keep},
                   weights={k: v for k, v in run.weights.items() if k in keep},
                   samples={k: v for k, v in run.samples.items() if k in keep},
                   seconds={k: v for k, v in run.seconds.items() if k in keep},
                   training={k: v for k, v in run.training.items() if k in keep},
                   completion={k: v for k, v in run.completion.items() if k in keep})


def pointmaze_benchmark(out: str | Path, *, maze: str = "pointmaze-large",
                        tasks: Sequence[str] = tuple(PHI), seeds: Sequence[int] = (0, 1, 2, 3, 4),
                        target: float | None = TARGET, steps: int = STEPS,
                        target_steps: int = TARGET_STEPS, episodes: int = 600,
                        methods: Sequence[str] = METHODS, workers: int = 2,
                        formulas: dict[str, str] | None = None,
                        pair_episodes: int = PAIR_EPISODES,
                        flat_cap: int | None = FLAT_CAP,
                        log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run the comparison; one record per (method, task, seed), seed by seed.

    Each record is appended to ``<out>/pointmaze/records.jsonl`` as soon as it is
    measured, and a record there with the same settings is taken instead of measured
    again: an interrupted comparison continues where it stopped (the trained runs
    resume as well).

    :param out: folder of the runs (``pointmaze/<method>-seed<seed>``).
    :param maze: a built-in map (:data:`~moprl.domains.pointmaze.MAZES`).
    :param tasks: task names (keys of ``formulas``).
    :param seeds: seeds.
    :param target: the subtasks' target success (``None``: ``steps`` once).
    :param steps: training steps per round.
    :param target_steps: most training steps per subtask.
    :param episodes: controller episodes per path (and estimation episodes).
    :param methods: any of :data:`METHODS`; the flat ones need a moprl record of the
        same task and seed for their budget (``moprl`` runs first).
    :param workers: processes training subtasks (and flat baselines) side by side.
    :param formulas: task name -> LTLf (default :data:`~moprl.domains.pointmaze.PHI`).
    :param pair_episodes: controller episodes per chained pair.
    :param flat_cap: the most environment steps a flat baseline trains (``None``: as
        many as moprl's samples, however many; SB3's PPO on this product runs a few
        thousand steps a second, so equal budgets of millions take hours).
    """
    from moprl.learning.domain import train_domain

    forms = dict(formulas or PHI)
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r} ({', '.join(METHODS)})")
    if any(not m.startswith("moprl") for m in methods) and "moprl" not in methods:
        raise ValueError("the flat baselines take moprl's samples: include the method "
                         "'moprl'")
    cfg = CONFIG if target is None else replace(CONFIG, target=target,
                                                target_steps=target_steps)
    folder = Path(out) / "pointmaze"
    kept = _Kept(folder / RECORDS, dict(  # the domain's fingerprint: its rules, versions
        maze=maze, domain=PointMazeDomain(MAZES[maze]).fingerprint(), target=target,
        steps=steps, target_steps=target_steps, episodes=episodes,
        pair_episodes=pair_episodes, flat_cap=flat_cap, horizon=HORIZON),
        planned={"pairs": DOMAIN_RULE})
    records: list[dict[str, Any]] = []

    def done(rec: dict[str, Any], wall: float | None) -> None:
        if wall is not None:  # measured now (else kept from an earlier call)
            rec["wall_seconds"] = round(wall, 2)
            kept.add(rec)
        records.append(rec)
        log(f"pointmaze: {rec['method']} {rec['task']} seed {rec['seed']}: "
            f"{rec['samples']:,} samples, success {rec['success']:.3f} ({episodes}), "
            f"{rec['cpu_seconds']:.0f} cpu-s{' (kept)' if wall is None else ''}")

    ordered = [m for m in METHODS if m in methods]  # moprl before the flat ones
    for seed in seeds:
        budget: dict[str, int] = {}
        flat_jobs: list[tuple[str, str, int, int]] = []
        for method in ordered:
            for task in tasks:
                formula = forms[task]
                head = {"method": method, "maze": maze, "task": task, "seed": seed,
                        "formula": formula}
                old = kept.get(head)
                if method.startswith("moprl"):
                    if old is None:
                        t0 = time.perf_counter()
                        dom = PointMazeDomain(MAZES[maze],
                                              map_free=method == "moprl-map-free")

                        def train(only: list[str], dom: PointMazeDomain = dom,
                                  where: Path = folder / f"{method}-seed{seed}",
                                  seed: int = seed) -> DomainRun:
                            return train_domain(dom, where, steps, seed, episodes=episodes,
                                                config=cfg, only=only, workers=workers)

                        run, names = train_for(dom, formula, train)
                        done({**head, **_moprl(_view(run, names), formula, seed, episodes,
                                               pair_episodes)}, time.perf_counter() - t0)
                    else:
                        done(old, None)
                    if method == "moprl":
                        budget[task] = records[-1]["samples"]
                elif old is not None:
                    done(old, None)
                else:
                    given = budget[task]
                    steps_flat = given if flat_cap is None else min(given, flat_cap)
                    flat_jobs.append((method, task, steps_flat, given))
        jobs = [(MAZES[maze], forms[task], n, seed, episodes,
                 "shaped" if method == "flat-shaped" else "flat")
                for method, task, n, _ in flat_jobs]
        for (method, task, n, given), (rec, wall) in zip(
                flat_jobs, forked_map(_flat_timed, jobs, workers), strict=True):
            done({"method": method, "maze": maze, "task": task, "seed": seed,
                  "formula": forms[task], **rec, "capped": n < given}, wall)
    return records


#: The file of a comparison's records, one JSON object per line (in ``pointmaze/``).
RECORDS = "records.jsonl"


class _Kept:
    """The records of earlier calls with the same settings (``path``, JSON lines).

    :param settings: what every record was measured under.
    :param planned: what the planned methods' records (``moprl...``) were measured
        under besides (the pair measurement's rule: a flat baseline does not depend on
        it and is kept across a change of it).
    """

    def __init__(self, path: Path, settings: dict[str, Any],
                 planned: dict[str, Any] | None = None) -> None:
        self.path, self.settings, self.planned = path, settings, dict(planned or {})
        self.records: dict[tuple[Any, ...], dict[str, Any]] = {}
        if path.is_file():
            for line in path.read_text(encoding="utf-8").splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:  # a line cut short by an interruption
                    continue
                if isinstance(rec, dict) and rec.get("settings") == self._settings(rec):
                    self.records[self._key(rec)] = rec

    def _settings(self, rec: dict[str, Any]) -> dict[str, Any]:
        method = rec.get("method")
        if isinstance(method, str) and method.startswith("moprl"):
            return {**self.settings, **self.planned}
        return self.settings

    @staticmethod
    def _key(rec: dict[str, Any]) -> tuple[Any, ...]:
        return tuple(rec.get(k) for k in ("method", "maze", "task", "seed", "formula"))

    def get(self, head: dict[str, Any]) -> dict[str, Any] | None:
        rec = self.records.get(self._key(head))
        if rec is None:
            return None
        return {k: v for k, v in rec.items() if k != "settings"}

    def add(self, rec: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        settings = self._settings(rec)
        line = json.dumps({**rec, "settings": settings}, sort_keys=True)
        with self.path.open("a", encoding="utf-8") as f:  # one line per record, flushed
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records[self._key(rec)] = {**rec, "settings": settings}


def _flat_timed(job: tuple[Any, ...]) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    rec = flat_baseline(*job)
    return rec, time.perf_counter() - t0


def _moprl(view: DomainRun, formula: str, seed: int, episodes: int,
           pair_episodes: int) -> dict[str, Any]:
    pair_steps: list[int] = []
    tp = time.perf_counter()
    model = run_model(view, pair_episodes=pair_episodes, fresh=False,
                      on_pair_steps=pair_steps.append)
    pair_seconds = time.perf_counter() - tp
    plan = plan_task(view, formula, model)
    rec: dict[str, Any] = {
        "subtasks": len(view.statistics),
        "samples": sum(view.samples.values()) + sum(pair_steps),
        "cpu_seconds": round(sum(view.seconds.values()) + pair_seconds, 2)}
    if not plan.satisfiable:
        rec.update(success=0.0, path=[], inside=False, cost_inside=False)
        return rec
    best = plan.safest()
    ev, = evaluate_paths(view, plan, [best], episodes, seed + 1, max_steps=HORIZON)
    cp, m = ev.report.clopper_pearson, ev.report.measured
    half = (1.96 * m.cost_std / math.sqrt(m.successes)
            if m.cost is not None and m.cost_std is not None and m.successes else None)
    eb = ev.report.cost_bound.empirical_bernstein  # the report's interval
    rec.update(path=list(best.subtasks), estimated=best.success, success=m.success,
               cp=[cp.low, cp.high], inside=bool(cp.low <= best.success <= cp.high),
               estimated_cost=best.cost, cost=m.cost,
               cost_inside=bool(half is not None and m.cost is not None
                                and abs(best.cost - m.cost) <= half),
               cost_eb_inside=bool(eb is not None and eb.low <= best.cost <= eb.high),
               failures=dict(m.failures))
    return rec


def flat_baseline(maze: Maze, formula: str, samples: int, seed: int, episodes: int,
                  mode: str) -> dict[str, Any]:
    """One flat baseline: PPO on ``maze`` x the task's automaton trained for
    ``samples`` environment steps (:func:`~moprl.baselines.maze_product.train_maze_product`,
    ``mode`` ``"flat"`` or ``"shaped"``), then measured over ``episodes`` episodes from the
    start cell (at most :data:`HORIZON` steps each).

    :returns: ``samples``, ``cpu_seconds`` (training), ``success``, ``cost`` (mean steps
        of the successful episodes, ``None`` without any) and ``failures`` (cause -> count).
    """
    from moprl.baselines.maze_product import simulate_maze_product, train_maze_product
    from moprl.tasks import compile

    dom = PointMazeDomain(maze)
    dfa = compile(formula, letters=dom.letters)
    t0 = time.process_time()
    policy = train_maze_product(dom, dfa, samples, seed, CONFIG, mode, max_steps=HORIZON)
    seconds = time.process_time() - t0
    sim = simulate_maze_product(dom, dfa, policy, episodes, seed + 1, max_steps=HORIZON)
    ok = sim.success
    return {"samples": samples, "cpu_seconds": round(seconds, 2),
            "success": float(ok.mean()),
            "cost": float(sim.steps[ok].mean()) if ok.any() else None,
            "failures": {c: sim.cause.count(c) for c in sorted(set(sim.cause)) if c}}


def summary(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (method, task): mean and worst success over seeds, mean samples and CPU
    seconds, estimates inside the measured interval."""
    out = []
    keys = list(dict.fromkeys((r["method"], r["task"]) for r in records))
    for method, task in keys:
        rs = [r for r in records if (r["method"], r["task"]) == (method, task)]
        n = len(rs)
        out.append({"method": method, "task": task, "seeds": n,
                    "success": sum(r["success"] for r in rs) / n,
                    "worst": min(r["success"] for r in rs),
                    "samples": sum(r["samples"] for r in rs) / n,
                    "cpu_seconds": sum(r["cpu_seconds"] for r in rs) / n,
                    "inside": sum(1 for r in rs if r.get("inside")),
                    "cost_inside": sum(1 for r in rs if r.get("cost_inside")),
                    "cost_eb_inside": sum(1 for r in rs if r.get("cost_eb_inside")),
                    "capped": any(r.get("capped") for r in rs),
                    "planned": method.startswith("moprl")})
    return out


def markdown(records: Sequence[dict[str, Any]]) -> list[str]:
    """The report's table: one row per method and task."""
    lines = ["| method | task | success (mean, worst) | samples | CPU s | estimate inside "
             "CP 95% | cost inside the report's 95% (the mean's) |",
             "|---|---|---|---|---|---|---|"]
    for s in summary(records):
        est = f"{s['inside']} of {s['seeds']}" if s["planned"] else "—"
        cost = (f"{s['cost_eb_inside']} of {s['seeds']} ({s['cost_inside']})"
                if s["planned"] else "—")
        lines.append(f"| {s['method']} | {s['task']} | {s['success']:.3f} ({s['worst']:.3f}) "
                     f"| {s['samples'] / 1e6:.2f}M{' (cap)' if s['capped'] else ''} | "
                     f"{s['cpu_seconds']:.0f} | {est} | {cost} |")
    return lines
