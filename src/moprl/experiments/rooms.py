"""DiRL's 16-rooms benchmark: MOPRL on phi1-phi5 in both door variants.

For each layout and seed, every task trains only the subtasks its product can use
(:func:`moprl.planning.select.useful_subtasks` with a prior: every subtask succeeds
and costs 10 per door, the distance between two room centres), into one run per
layout and seed, so a subtask two tasks share is trained once; each task is charged
in full for every subtask it uses. Samples are counted as DiRL counts them: every
training step and every estimation step (the mode pick and the estimate) of those
subtasks. Then the task is planned over those subtasks, its safest Pareto path run
as the controller for 100 and for 600 episodes of at most DiRL's 181 steps, and the
estimate compared with the measured 95% Clopper-Pearson interval.

DiRL's own figures (its code on a machine like ours, one core, seed 0, ARS 100
iterations per edge; ``docs/rooms.md``) are :data:`DIRL`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from moprl.domains.rooms import LAYOUTS, PHI, RoomsDomain, chain_subtask, dirl_chains
from moprl.learning.config import PpoConfig
from moprl.learning.domain_run import DomainRun
from moprl.pipeline import evaluate_paths, plan_task, run_model
from moprl.planning.hlm import hlm_from_domain
from moprl.planning.select import useful_subtasks

#: DiRL's own code on the 16 rooms (one core, seed 0, 100 ARS iterations per edge):
#: (success, samples, seconds) per layout and task; its planner's estimate is 0.636.
DIRL: dict[str, dict[str, tuple[float, int, float]]] = {
    "rooms16": {"phi1": (0.76, 410_000, 131.0), "phi2": (0.81, 410_000, 111.0),
                "phi3": (0.80, 790_000, 154.0), "phi4": (0.77, 1_450_000, 318.0),
                "phi5": (0.81, 1_810_000, 352.0)},
    "rooms16-blocked": {"phi1": (0.76, 410_000, 95.0), "phi2": (0.81, 410_000, 93.0),
                        "phi3": (0.74, 730_000, 169.0)},
}

#: Controller episodes per chained pair of subtasks (the conditioned model): fewer
#: than the grid's 2,400, since they are samples DiRL's count charges.
PAIR_EPISODES_ROOMS = 600

#: A DiRL-style edge gets this many times a subtask's training steps (its edges
#: cross two doors on average).
DIRL_EDGE_DOORS = 2

#: DiRL's evaluation horizon on the 16 rooms: the controller's step cap here.
DIRL_HORIZON = 181

#: The learner of the rooms' subtasks (continuous actions: SB3's Gaussian PPO).
ROOMS_CONFIG = PpoConfig(n_envs=16, n_steps=32, batch_size=256, n_epochs=5,
                         learning_rate=1e-3, net_arch=(64, 64), ent_coef=0.0,
                         shield=False)
#: Training steps per subtask (one door each; 15k left some subtasks at 0.97, 30k
#: every one of eight at 0.997 or more, greedy or sampled).
ROOMS_STEPS = 30_000


def _view(run: DomainRun, names: Sequence[str]) -> DomainRun:
    """The run as a task sees it: only the subtasks it trained for."""
    keep = set(names)
    return DomainRun(run.path, run.domain, run.seed, run.steps, run.episodes, run.config,
                     {k: v for k, v in run.statistics.items() if k in keep},
                     {k: v for k, v in run.weights.items() if k in keep},
                     {k: v for k, v in run.samples.items() if k in keep},
                     {k: v for k, v in run.seconds.items() if k in keep})


def rooms_benchmark(out: str | Path, *, layouts: Sequence[str] = ("rooms16", "rooms16-blocked"),
                    tasks: Sequence[str] = tuple(PHI), seeds: Sequence[int] = (0, 1, 2),
                    steps: int = ROOMS_STEPS, episodes: int = 600, slack: float = 0.0,
                    longest: int = 1, workers: int = 2, conditioned: bool = True,
                    pair_episodes: int = PAIR_EPISODES_ROOMS, config: PpoConfig | None = None,
                    methods: Sequence[str] = ("moprl", "moprl-map-free", "dirl-style"),
                    log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run the benchmark; one record per (layout, task, seed).

    :param out: folder of the runs (``rooms/<layout>-seed<seed>``).
    :param layouts: layout names (:data:`moprl.domains.rooms.LAYOUTS`).
    :param tasks: task names (:data:`moprl.domains.rooms.PHI`).
    :param seeds: seeds.
    :param steps: training steps per subtask.
    :param episodes: estimation episodes per subtask.
    :param slack: train the subtasks of ways up to this much dearer than the cheapest.
    :param longest: the most doors one subtask passes.
    :param workers: processes training side by side.
    :param conditioned: plan with the chained pairs measured by the controller
        (their steps counted as samples, their time in the CPU seconds).
    :param pair_episodes: controller episodes per chained pair.
    :param config: the learner's settings (default :data:`ROOMS_CONFIG`; a settings
        file's, as ``moprl reproduce --config`` gives, replaces it whole).
    :param methods: ``"moprl"``, ``"moprl-map-free"`` (the same, its policies seeing
        only their position and the goal vector, shaped by the straight distance to the
        goal centre as DiRL's reward: what the map is worth) and/or ``"dirl-style"``:
        DiRL's decomposition with our learner: one edge per step of the task's
        automaton between the regions it names
        (:func:`~moprl.domains.rooms.dirl_chains`), each along a shortest chain of
        rooms, trained with :data:`DIRL_EDGE_DOORS` times the steps, planned on the
        independent estimates (DiRL's planner), its safest path run.
    """
    records = []
    cfg = config or ROOMS_CONFIG
    for name in layouts:
        layout = LAYOUTS[name]
        domain = RoomsDomain(layout, longest=longest)
        prior = hlm_from_domain(domain, {s.name: (1.0, 10.0 * (len(domain.geometry(s).chain)
                                                               - 1)) for s in domain.subtasks})
        # DiRL-style: one domain with every task's edges, so an edge two tasks share is
        # trained once (and charged to each)
        edges = {t: dirl_chains(layout, PHI[t]) for t in tasks}
        union = list(dict.fromkeys(ch for t in tasks for ch in edges[t]))
        dirl_domain = RoomsDomain(layout, chains=union)
        free_domain = RoomsDomain(layout, longest=longest, map_free=True)
        for method in methods:
            for seed in seeds:
                for task in tasks:
                    formula = PHI[task]
                    if method == "moprl":
                        dom, names = domain, useful_subtasks(prior, formula, slack)
                        run_dir = Path(out) / "rooms" / f"{name}-seed{seed}"
                        budget, cond = steps, conditioned
                    elif method == "moprl-map-free":
                        dom, names = free_domain, useful_subtasks(prior, formula, slack)
                        run_dir = Path(out) / "rooms" / f"mapfree-{name}-seed{seed}"
                        budget, cond = steps, conditioned
                    elif method == "dirl-style":
                        dom = dirl_domain
                        names = [chain_subtask(ch)[0].name for ch in edges[task]]
                        run_dir = Path(out) / "rooms" / f"dirl-{name}-seed{seed}"
                        budget, cond = DIRL_EDGE_DOORS * steps, False
                    else:
                        raise ValueError(f"unknown method {method!r} (moprl, "
                                         "moprl-map-free, dirl-style)")
                    rec = _one(dom, run_dir, formula, names, budget, seed, episodes, cfg,
                               workers, cond, pair_episodes)
                    rec = {"method": method, "layout": name, "task": task, "seed": seed,
                           **rec}
                    records.append(rec)
                    log(f"rooms: {method} {name} {task} seed {seed}: {len(names)} subtasks, "
                        f"{rec['samples']:,} samples, success {rec['success']:.2f} (100) "
                        f"{rec['success600']:.3f} (600), estimate "
                        f"{rec.get('estimated', 0.0):.3f} "
                        f"{'inside' if rec.get('inside') else 'outside'} the interval, "
                        f"{rec['cpu_seconds']:.0f} cpu-s")
    return records


def _one(domain: RoomsDomain, run_dir: Path, formula: str, names: Sequence[str], steps: int,
         seed: int, episodes: int, config: PpoConfig, workers: int, conditioned: bool,
         pair_episodes: int) -> dict[str, Any]:
    """Train ``names`` (if not yet), plan the task over them, run its safest path."""
    from moprl.learning.domain import train_domain

    t0 = time.perf_counter()
    run = train_domain(domain, run_dir, steps, seed, episodes=episodes, config=config,
                       only=names, workers=workers)
    t1 = time.perf_counter()
    view = _view(run, names)
    pair_steps: list[int] = []
    tp = time.perf_counter()
    model = run_model(view, conditioned=conditioned, pair_episodes=pair_episodes,
                      fresh=False, on_pair_steps=pair_steps.append)
    pair_seconds = time.perf_counter() - tp
    plan = plan_task(view, formula, model)
    rec: dict[str, Any] = {
        "subtasks": len(names), "samples": sum(view.samples.values()) + sum(pair_steps),
        "pair_samples": sum(pair_steps),
        "cpu_seconds": round(sum(view.seconds.values()) + pair_seconds, 2),
        "train_wall_seconds": round(t1 - t0, 2), "front": [p.to_json() for p in plan.paths]}
    if not plan.satisfiable:
        rec.update(success=0.0, success600=0.0, path=[], inside=False)
        return rec
    best = plan.safest()
    ev100, = evaluate_paths(view, plan, [best], 100, seed, max_steps=DIRL_HORIZON)
    ev600, = evaluate_paths(view, plan, [best], 600, seed + 1, max_steps=DIRL_HORIZON)
    cp = ev600.report.clopper_pearson
    m = ev600.report.measured
    # the plan's cost against the measured mean's normal 95% interval
    half = (1.96 * m.cost_std / math.sqrt(m.successes)
            if m.cost is not None and m.cost_std is not None and m.successes else None)
    eb = ev600.report.cost_bound.empirical_bernstein  # the report's interval
    rec.update(estimated_cost=best.cost,
               cost_inside=bool(half is not None and m.cost is not None
                                and abs(best.cost - m.cost) <= half),
               cost_eb=None if eb is None else [eb.low, eb.high],
               cost_eb_inside=bool(eb is not None and eb.low <= best.cost <= eb.high))
    rec.update(path=list(best.subtasks), estimated=best.success,
               success=ev100.report.measured.success,
               success600=ev600.report.measured.success, cp600=[cp.low, cp.high],
               inside=bool(cp.low <= best.success <= cp.high),
               cost600=ev600.report.measured.cost,
               wall_seconds=round(time.perf_counter() - t0, 2),
               failures=ev600.report.measured.failures)
    return rec


def summary(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (layout, task): mean and worst over seeds of the 100- and 600-episode
    success, mean samples, CPU and wall seconds, the estimates inside the interval,
    and DiRL's own figures."""
    out = []
    keys = sorted({(r.get("method", "moprl"), r["layout"], r["task"]) for r in records},
                  key=lambda k: (k[0] != "moprl", list(LAYOUTS).index(k[1]), k[2]))
    for method, layout, task in keys:
        rs = [r for r in records
              if (r.get("method", "moprl"), r["layout"], r["task"]) == (method, layout, task)]
        n = len(rs)
        dirl = DIRL.get(layout, {}).get(task)
        out.append({
            "method": method, "layout": layout, "task": task, "seeds": n,
            "success": sum(r["success"] for r in rs) / n,
            "worst": min(r["success"] for r in rs),
            "success600": sum(r["success600"] for r in rs) / n,
            "worst600": min(r["success600"] for r in rs),
            "samples": sum(r["samples"] for r in rs) / n,
            "cpu_seconds": sum(r["cpu_seconds"] for r in rs) / n,
            "wall_seconds": sum(r.get("wall_seconds", 0.0) for r in rs) / n,
            "inside": sum(1 for r in rs if r.get("inside")),
            "cost_inside": sum(1 for r in rs if r.get("cost_inside")),
            "cost_eb_inside": sum(1 for r in rs if r.get("cost_eb_inside")),
            "dirl": None if dirl is None else {"success": dirl[0], "samples": dirl[1],
                                                "seconds": dirl[2]}})
    return out


def markdown(records: Sequence[dict[str, Any]]) -> list[str]:
    """The report's section: one row per layout and task."""
    lines = ["| method | layout | task | success (100 / 600 episodes; mean, worst) | samples | "
             "CPU s | wall s | estimate inside CP 95% | DiRL's code: success / samples / s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summary(records):
        d = s["dirl"]
        theirs = "—" if d is None else f"{d['success']:.2f} / {d['samples'] / 1e6:.2f}M / " \
                                       f"{d['seconds']:.0f}"
        lines.append(f"| {s['method']} | {s['layout']} | {s['task']} | "
                     f"{s['success']:.2f} ({s['worst']:.2f}) / "
                     f"{s['success600']:.3f} ({s['worst600']:.3f}) | "
                     f"{s['samples'] / 1e6:.2f}M | {s['cpu_seconds']:.0f} | "
                     f"{s['wall_seconds']:.0f} | {s['inside']} of {s['seeds']} | {theirs} |")
    return lines


def plot(records: Sequence[dict[str, Any]], path: Path, force: bool = False) -> None:
    """Success (600 episodes) against samples per task: MOPRL's seeds and means, DiRL's
    own figures beside them."""
    import matplotlib.pyplot as plt

    from moprl.io import save_figure

    layouts = [x for x in LAYOUTS if any(r["layout"] == x for r in records)]
    fig, axes = plt.subplots(1, len(layouts), figsize=(6 * len(layouts), 4.2), squeeze=False)
    try:
        for ax, layout in zip(axes[0], layouts, strict=True):
            for i, task in enumerate(PHI):
                rs = [r for r in records if r["layout"] == layout and r["task"] == task
                      and r.get("method", "moprl") == "moprl"]
                ds = [r for r in records if r["layout"] == layout and r["task"] == task
                      and r.get("method") == "dirl-style"]
                if not rs and not ds:
                    continue
                colour = f"C{i}"
                ax.scatter([r["samples"] / 1e6 for r in rs], [r["success600"] for r in rs],
                           color=colour, marker="o", label=f"{task} MOPRL")
                if ds:
                    ax.scatter([r["samples"] / 1e6 for r in ds], [r["success600"] for r in ds],
                               color=colour, marker="^", facecolors="none",
                               label=f"{task} our DiRL-style")
                dirl = DIRL.get(layout, {}).get(task)
                if dirl is not None:
                    ax.scatter([dirl[1] / 1e6], [dirl[0]], color=colour, marker="x", s=60,
                               label=f"{task} DiRL (its code)")
            ax.set_title(layout)
            ax.set_xlabel("samples (millions)")
            ax.set_ylabel("success")
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        save_figure(fig, path, force=force)
    finally:
        plt.close(fig)
