"""``moprl run``, ``moprl demo`` and ``moprl reproduce``: controllers, their reports,
and the thesis's experiments."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from moprl.cli.common import (
    EXIT_OK,
    EXIT_UNSAT,
    default_workers,
    domain_option,
    episodes_option,
    force_option,
    int_in,
    json_flag,
    model_option,
    named_task,
    out_option,
    print_json,
    probability,
    progress_bars,
    seed_option,
    table_console,
    unsat_json,
    workers_option,
)
from moprl.defaults import (
    CONTROLLER_STEPS,
    EPISODES,
    TIME_ESTIMATES,
)
from moprl.errors import MoprlError, Unsatisfiable

# Lazy imports: the library is imported inside each handler (start-up of the command
# line).


def parser_run(sub: Any) -> None:
    """The ``moprl run`` command line."""
    parents = [seed_option("simulation seed (default 0)"),
               episodes_option(f"episodes (default {EPISODES})"),
               json_flag(), model_option(), force_option(), domain_option()]
    p = sub.add_parser(
        "run", parents=parents,
        help="simulate a planned path as a controller and report PAC guarantees",
        description="Plan TASK over a trained RUN, pick a Pareto path, run its subtask "
                    "policies as a controller (the task's automaton monitors every step) for "
                    "--episodes batched episodes and report estimated vs measured success and "
                    "cost, failure causes, Hoeffding and Clopper-Pearson intervals and the "
                    "thesis's cost bound.")
    p.add_argument("run", metavar="RUN", help="a run directory from 'moprl train'")
    p.add_argument("task", metavar="TASK", help='e.g. "F g & G !r3"')
    p.add_argument("--pick",
                   help="safest (default), cheapest or a rank 1..N of the Pareto front")
    p.add_argument("--all", action="store_true",
                   help="simulate every Pareto path (instead of --pick)")
    p.add_argument("--max-steps", type=int_in(1, 1_000_000),
                   help=f"step cap of an episode (default: {CONTROLLER_STEPS}, the thesis's, "
                        "on a grid world; on any other domain the sum of the path's subtask "
                        "step caps, which never cuts a path short)")
    p.add_argument("--deterministic", action="store_true",
                   help="greedy actions (default: sampled, as in the thesis)")
    p.add_argument("--plot", metavar="PNG", help="plot estimated and measured fronts")
    p.add_argument("--gif", metavar="GIF", help="animate episode 0 of the picked path")
    p.add_argument("--target", type=probability, metavar="P",
                   help="also list the simulated paths' subtasks estimated below P and each "
                        "path's success if they reached P")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    from moprl.learning.runs import load_run
    from moprl.pipeline import episode_cap, evaluate_paths, pick_path, plan_task, run_model

    if args.all and args.pick is not None:
        raise MoprlError("--all simulates every Pareto path and --pick chooses one: give "
                         "one of them")
    run = load_run(args.run, args.domain)
    world = run.world
    if args.gif and world is None:
        raise MoprlError(f"--gif draws a map, and the domain {run.domain.name} has none "
                         "(a grid world's runs do): leave --gif out, or see the path in "
                         "moprl report")
    args.task = named_task(run, args.task)
    with progress_bars() as (on_progress, _):
        model = run_model(run, conditioned=not args.independent, on_progress=on_progress)
    result = plan_task(run, args.task, model)
    if not result.satisfiable:
        if args.json:
            print_json(unsat_json(result, paths=[]))
        raise Unsatisfiable(result.explain())
    chosen = list(result.paths) if args.all else [pick_path(result, args.pick or "safest")]
    caps = [episode_cap(run, p) if args.max_steps is None else args.max_steps for p in chosen]
    long = [(p, cap) for p, cap in zip(chosen, caps, strict=True) if p.cost > cap]
    if long:  # a large world: the thesis's 300 steps do not fit a path across it
        most = max(p.cost for p, _ in long)
        print(f"moprl: warning: {len(long)} path(s) expect more steps ({most:.0f}) than "
              f"the episode's step cap ({min(cap for _, cap in long)}); most of their "
              "episodes will stop at the cap: raise --max-steps", file=sys.stderr)
    evals = evaluate_paths(run, result, chosen, args.episodes, args.seed,
                           deterministic=args.deterministic, max_steps=args.max_steps,
                           record=bool(args.gif))
    reports = [ev.report for ev in evals]
    if args.gif and len(chosen) == 1 and world is not None:
        from moprl.world.render import write_gif

        write_gif(world, evals[0].simulation.trajectories, args.gif, args.force)
    if args.plot:
        from moprl.planning.plots import plot_front

        plot_front([("estimated", [(r.estimated.cost, r.estimated.success) for r in reports]),
                    ("measured", [(r.measured.cost or 0.0, r.measured.success)
                                  for r in reports])], args.plot,
                   title=f"estimated vs measured: {args.task}", force=args.force)
    gains = None
    if args.target is not None:
        from moprl.planning import target_gains

        gains = target_gains(chosen, args.target)
    if args.json:
        docs = [r.to_json() for r in reports]
        if gains is not None:
            for d, g in zip(docs, gains, strict=True):
                d["target"] = {"target": args.target, **g}
        print_json(docs[0] if len(docs) == 1 else {"task": args.task, "paths": docs})
        return EXIT_OK
    _print_run_tables(reports, args)
    if gains is not None:
        from moprl.cli.tasks import print_target_gains

        print_target_gains(table_console(), gains, args.target)
    return EXIT_OK


def _print_run_tables(reports: Sequence[Any], args: argparse.Namespace) -> None:
    """``moprl run``'s tables: one row per simulated path; for one path, where it
    loses its episodes (per subtask, estimated vs measured)."""
    from rich.table import Table

    table = Table(title=f"{args.task}: {args.episodes} episodes per path "
                        f"({'deterministic' if args.deterministic else 'stochastic'} actions)")
    for col in ("path", "est. p", "meas. p", "diff", "est. cost", "meas. cost", "diff",
                "Hoeffding (eps, conf)", "Clopper-Pearson 95%", "cost bound", "failures"):
        table.add_column(col)
    for r in reports:
        m, e, cb = r.measured, r.estimated, r.cost_bound
        fails = ", ".join(f"{k} {v}" for k, v in m.failures.items() if v) or "none"
        bound = (f"[{cb.lower}, {cb.upper:.0f}] eps {cb.epsilon:.1f} conf {1 - cb.delta:.3f}"
                 if cb.delta is not None and cb.upper is not None and cb.epsilon is not None
                 else "n/a")
        table.add_row(" ".join(r.path), f"{e.success:.3f}", f"{m.success:.3f}",
                      f"{m.success - e.success:+.3f}", f"{e.cost:.1f}",
                      "n/a" if m.cost is None else f"{m.cost:.1f} ± {m.cost_std:.1f}",
                      "" if m.cost is None else f"{m.cost - e.cost:+.1f}",
                      f"±{r.hoeffding.epsilon} @ {r.hoeffding.confidence:.3f}",
                      f"[{r.clopper_pearson.low:.3f}, {r.clopper_pearson.high:.3f}]",
                      bound, fails)
    table_console().print(table)
    if len(reports) == 1 and reports[0].stages:  # where the path loses its episodes
        stages = Table(title="per subtask: estimated vs measured success (completed of "
                             "started)")
        for col in ("subtask", "est. p", "meas. p", "completed / started"):
            stages.add_column(col, justify="left" if col == "subtask" else "right")
        for st in reports[0].stages:
            stages.add_row(st.subtask, f"{st.estimated:.3f}",
                           "-" if st.measured is None else f"{st.measured:.3f}",
                           f"{st.completed} / {st.started}")
        table_console().print(stages)


def parser_demo(sub: Any) -> None:
    """The ``moprl demo`` command line."""
    parents = [seed_option("seed (default 0)"),
               episodes_option(f"episodes per path (default {EPISODES})"),
               workers_option("training worker processes (default: cores)"),
               out_option("output directory (default runs/demo)", default="runs/demo"),
               json_flag(), model_option(), force_option()]
    p = sub.add_parser(
        "demo", parents=parents,
        help=f"the main job end to end on four rooms ({TIME_ESTIMATES['demo']} on 2 cores, "
             f"{TIME_ESTIMATES['demo_reused']} when its run is reused)",
        description="Train the 20 small four-room subtasks at the thesis's budget (reused on "
                    "a second call), plan the thesis's five four-room tasks, simulate the "
                    "cheapest and the safest path of each and print one table with "
                    "estimated and measured performance and guarantees; writes plots. "
                    f"Takes {TIME_ESTIMATES['demo']} on 2 cores, "
                    f"{TIME_ESTIMATES['demo_reused']} when the run is reused.")
    p.add_argument("--html", metavar="FILE", nargs="?", const="",
                   help="also write the explorable HTML report of the five tasks (default "
                        "FILE: OUT/report.html)")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from moprl.experiments.demo import demo

    out = Path(args.out)
    with progress_bars() as (on_progress, log):
        rows = demo(out, args.episodes, args.workers, args.seed, log=log,
                    conditioned=not args.independent, force=args.force,
                    on_progress=on_progress)
    html = _demo_html(args, out)
    if args.json:
        print_json({"run": str(out / "run"), "results": [r.to_json() for r in rows],
                    "html": html})
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"moprl demo: four rooms, small subtasks, {args.episodes} episodes")
    for col in ("task", "path", "est. p / cost", "meas. p / cost", "Hoeffding", "CP 95%",
                "cost bound"):
        table.add_column(col)
    reports = []
    for row in rows:
        r = row.report
        if r is None:
            table.add_row(row.task, "no plan", "", "", "", "", "")
            continue
        reports.append(r)
        m, e, cb = r.measured, r.estimated, r.cost_bound
        mc = "n/a" if m.cost is None else f"{m.cost:.1f}"
        bound = (f"[{cb.lower}, {cb.upper:.0f}] @ {1 - cb.delta:.2f}"
                 if cb.delta is not None and cb.upper is not None else "n/a")
        table.add_row(r.task, f"{r.choice}: {len(r.path)} subtasks",
                      f"{e.success:.3f} / {e.cost:.1f}", f"{m.success:.3f} / {mc}",
                      f"±{r.hoeffding.epsilon} @ {r.hoeffding.confidence:.3f}",
                      f"[{r.clopper_pearson.low:.3f}, {r.clopper_pearson.high:.3f}]", bound)
    table_console().print(table)
    inside = [r.estimate_inside_clopper_pearson for r in reports]
    print(f"estimate inside the measured Clopper-Pearson interval: {sum(inside)} of "
          f"{len(inside)} paths; plots in {out}/")
    if html:
        print(f"report: {html} (open it in a browser)")
    return EXIT_OK


def _demo_html(args: argparse.Namespace, out: Path) -> str | None:
    """``moprl demo --html``: the report of the demo's five tasks (its run, episodes
    and seed); the file's name, or ``None`` without ``--html``."""
    if args.html is None:
        return None
    from moprl.defaults import FOUR_ROOM_TASKS

    path = args.html or str(out / "report.html")
    _write_html(args, out / "run", FOUR_ROOM_TASKS, path)
    return path


def _write_html(args: argparse.Namespace, run_dir: str | Path, tasks: Sequence[str],
                path: str, simulate: int | None = None) -> tuple[dict[str, Any], int]:
    """Build the HTML report of ``tasks`` over a run (the command's episodes, seed and
    model) and write it to ``path``: the document and the file's size."""
    import shlex

    from moprl.experiments.html_report import SIMULATE, report_document, write_report
    from moprl.learning.runs import load_run

    run = load_run(run_dir, getattr(args, "domain", None))
    tasks = [named_task(run, t) for t in tasks]
    with progress_bars() as (on_progress, _):
        doc = report_document(run, tasks, episodes=args.episodes, seed=args.seed,
                              conditioned=not args.independent,
                              simulate=SIMULATE if simulate is None else simulate,
                              command=shlex.join(["moprl", *args.argv]),
                              on_progress=on_progress)
    return doc, write_report(doc, path, args.force)


def parser_reproduce(sub: Any) -> None:
    """The ``moprl reproduce`` command line."""
    parents = [workers_option("parallel workers (default: cores)"),
               out_option("output directory", default="reproduction"),
               json_flag("print results JSON on stdout"), force_option()]
    p = sub.add_parser(
        "reproduce", parents=parents,
        help="the thesis's experiments and a report",
        description="Run the thesis's experiments (comparison with DiRL-style, "
                    "SPECTRL-style and flat PPO baselines; nine-room Pareto paths; planning "
                    "scalability; PAC guarantees) and write DIR/report.md, DIR/results.json "
                    "and figures. The full run uses the thesis's budgets "
                    f"({TIME_ESTIMATES['full']} on 2 cores); --quick reduced ones "
                    f"({TIME_ESTIMATES['quick']}) and says so in the report.")
    p.add_argument("--quick", action="store_true",
                   help=f"reduced budgets ({TIME_ESTIMATES['quick']} on 2 cores)")
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--seeds", type=int_in(1, 100),
                   help="seeds to average over (default 3; quick 1)")
    p.add_argument("--only", metavar="SECTIONS",
                   help="comma-separated subset of comparison,pareto,scalability,pac,curves "
                        "(the default: all of them), or rooms: DiRL's 16-rooms benchmark "
                        "(phi1-phi5, both door variants), or pointmaze: MuJoCo's PointMaze "
                        "against flat RL on the product (robotics extra; --seeds, default 5); "
                        "these two run only when named")
    p.add_argument("--config", metavar="TOML",
                   help="learner settings of every method, as for 'moprl train --config' "
                        "(default: the default preset's)")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from moprl.experiments.reproduce import ALL_SECTIONS, FULL, QUICK, SECTIONS, TINY, reproduce

    budget = TINY if args.tiny else QUICK if args.quick else FULL
    if args.seeds is not None:
        from dataclasses import replace

        budget = replace(budget, seeds=args.seeds, maze_seeds=args.seeds)
    if args.only is not None and not args.only.strip(" ,"):
        raise MoprlError(f"--only: no section named (choose from {', '.join(ALL_SECTIONS)}; "
                         "leave --only out for all of them)")
    sections = tuple("rooms" if s == "rooms16" else s  # the name for it
                     for s in args.only.split(",") if s.strip()) if args.only else SECTIONS
    bad = [s for s in sections if s not in ALL_SECTIONS]
    if bad:
        raise MoprlError(f"--only: unknown section(s) {', '.join(bad)} "
                         f"(choose from {', '.join(ALL_SECTIONS)})")
    if "pointmaze" in sections:  # before anything is written
        from moprl.domains.pointmaze import require_robotics

        require_robotics()
    t0 = time.time()
    import shlex

    command = shlex.join(["moprl", *args.argv])
    config = None
    if args.config is not None:
        from moprl.learning.config import PpoConfig, load_config

        config = load_config(args.config, PpoConfig())
    with progress_bars() as (on_progress, show):
        def log(msg: str) -> None:
            show(f"[{time.time() - t0:7.1f} s] {msg}")

        results = reproduce(args.out, budget, sections, args.workers or default_workers(),
                            log=log, command=command, config=config, force=args.force,
                            on_progress=on_progress)
    if args.json:
        print_json(results)
    else:
        print(f"wrote {args.out}/report.md and results.json in {results['seconds']} s")
    return EXIT_OK


def parser_report(sub: Any) -> None:
    """The ``moprl report`` command line."""
    parents = [seed_option("simulation seed (default 0)"),
               episodes_option(f"episodes per simulated path (default {EPISODES})"),
               json_flag("print the report's JSON document on stdout (the data the page "
                         "embeds)"), model_option(), force_option(), domain_option()]
    p = sub.add_parser(
        "report", parents=parents,
        help="an HTML page to explore the Pareto paths of tasks (offline, one file)",
        description="Plan each TASK over a trained RUN, simulate its Pareto paths (up to "
                    "--simulate of them; the others show their estimates) and write one "
                    "self-contained HTML file: per task the Pareto front (click or keyboard "
                    "to select a path), the path on the map, its subtasks' estimated and "
                    "measured success and failure causes, its guarantees, and an animation "
                    "of one recorded episode. Works offline; open it in a browser.",
        usage="moprl report RUN TASK [TASK ...] -o FILE [options]")
    p.add_argument("run", metavar="RUN", help="a run directory from 'moprl train'")
    p.add_argument("tasks", nargs="+", metavar="TASK", help='e.g. "F g & G !r3"')
    p.add_argument("-o", "--output", metavar="HTML", required=True, help="the HTML file")
    p.add_argument("--simulate", type=int_in(1, 1000), default=12, metavar="K",
                   help="paths of each front to simulate (default 12: all of a small front; "
                        "of a larger one the cheapest, the safest and evenly spread others)")
    p.set_defaults(func=cmd_report)


def cmd_report(args: argparse.Namespace) -> int:
    """The page is written either way; the status is 1 (as ``plan``'s) when no task has
    a subtask sequence that satisfies it."""
    doc, size = _write_html(args, args.run, args.tasks, args.output, args.simulate)
    status = EXIT_OK if any(t["satisfiable"] for t in doc["tasks"]) else EXIT_UNSAT
    if args.json:
        print_json(doc)
        return status
    print(f"wrote {args.output} ({size / 1024:.0f} KiB, {len(doc['tasks'])} task(s)); open it "
          "in a browser")
    if status == EXIT_UNSAT:
        print("moprl: no subtask sequence satisfies any of the tasks (the page explains why)",
              file=sys.stderr)
    return status
