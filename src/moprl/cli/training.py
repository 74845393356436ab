"""``moprl train`` and ``moprl optimal``: learned subtask policies and their exact
optima."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from moprl.cli.common import (
    EXIT_OK,
    episodes_option,
    int_in,
    json_flag,
    out_option,
    print_json,
    probability,
    seed_option,
    table_console,
    workers_option,
)
from moprl.defaults import (
    DEFAULT_STEPS,
    EPISODES,
    MAX_STATES,
    SUBTASK_STEPS,
    THESIS_STEPS,
)
from moprl.errors import MoprlError

# Lazy imports: the library is imported inside each handler (start-up of the command
# line).


def parser_train(sub: Any) -> None:
    """The ``moprl train`` command line."""
    parents = [seed_option("run seed (default 0)"),
               episodes_option(f"evaluation episodes per subtask (default {EPISODES})",
                                metavar="N"),
               workers_option("worker processes (default: cores)", metavar="K"),
               out_option("run directory (default runs/WORLD-SET-seedS)", metavar="RUN"),
               json_flag()]
    p = sub.add_parser(
        "train", parents=parents,
        help="learn one PPO policy per subtask and estimate it",
        description="Train one PPO policy per subtask (stable-baselines3) in parallel "
                    "workers, estimate each with --episodes batched episodes (success rate, "
                    "mean cost of successes) and store weights (safetensors) and a manifest "
                    "in the run directory. Rerunning the same command resumes: finished "
                    "subtasks are not retrained.")
    p.add_argument("world", metavar="WORLD", nargs="?",
                   help="a built-in world or domain (moprl worlds), a grid TOML file, or a "
                        "domain's entry point package.module:factory")
    p.add_argument("--subtasks", metavar="SET|FILE",
                   help="a built-in set (four-rooms/small, four-rooms/big, nine-rooms/all, or "
                        "small/big for short), a TOML subtask file; default: generated")
    p.add_argument("--steps", type=int_in(0), metavar="N",
                   help="training steps per subtask (default: the thesis's budget, "
                        f"{THESIS_STEPS['four-rooms']} for four-rooms, "
                        f"{THESIS_STEPS['nine-rooms']} for nine-rooms, {DEFAULT_STEPS} "
                        "otherwise)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local worker processes (default) or Ray tasks")
    p.add_argument("--ray-address", metavar="ADDR", help="Ray cluster address (default: local)")
    p.add_argument("--force", action="store_true",
                   help="retrain subtasks whose stored weights are missing or fail their hash")
    p.add_argument("--preset", choices=["default", "thesis"], default="default",
                   help="learner: default (distance shaping, per-action risk/progress "
                        "features, greedy or sampled execution picked per subtask) or thesis "
                        "(the thesis's rewards +1/-1/-1/-0.03, one-hot crop, sampled)")
    p.add_argument("--learner", choices=["sb3", "batched", "numpy"],
                   help="numpy (the default preset's: the same PPO and network for groups "
                        "of up to 20 subtasks in one stacked model, in numpy with its "
                        "gradient by hand, no torch in the workers), batched (the same in "
                        "torch, 0.2's default: other rounding, about 1.4 times slower) or "
                        "sb3 (stable-baselines3's PPO, one process per subtask; the thesis "
                        "preset's)")
    p.add_argument("--config", metavar="TOML",
                   help="learner settings on top of --preset: any PpoConfig field by name "
                        "and a [rewards] table (see --print-config); kept in the manifest")
    p.add_argument("--print-config", action="store_true",
                   help="print the effective learner settings as TOML (JSON with --json) "
                        "and exit; a file for --config")
    p.add_argument("--no-optimum", action="store_true",
                   help="do not compute the exact optimum of each subtask for the summary")
    p.add_argument("--log", choices=["csv", "tensorboard"], default="csv",
                   help="learning curves (success, return, losses per rollout): csv "
                        "(default, RUN/curves/<subtask>.csv) or tensorboard (also event "
                        "files in RUN/tensorboard; needs the tensorboard extra)")
    p.add_argument("--target", type=probability, metavar="P",
                   help="train each subtask in rounds of the budget until the lower end of "
                        "the 95%% Clopper-Pearson interval of its estimated success reaches P "
                        "(or its exact optimum minus 0.005, where that is lower), or until "
                        "--max-steps-per-subtask; the manifest keeps each subtask's rounds, "
                        "steps and why it stopped (also a 'target' setting of --config)")
    p.add_argument("--max-steps-per-subtask", type=int_in(1, 10**10), metavar="N",
                   help="with --target: the most steps one subtask may take (default: 10x "
                        "the per-subtask budget)")
    p.add_argument("--shield", action=argparse.BooleanOptionalAction, default=None,
                   help="the risk shield: a policy never takes a move riskier than its "
                        "least risky one (leaving the area counts as certain failure), and "
                        "the risk counts an obstacle that leaves the cell for another to "
                        "enter (default: on, since 0.2; --no-shield trains as 0.1 did; off in the "
                        "thesis preset; also a 'shield' setting of --config)")
    domain = p.add_argument_group(
        "domains other than the grid (WORLD a built-in domain such as rooms16, or an entry "
        "point package.module:factory)")
    domain.add_argument("--domain-arg", action="append", default=[], metavar="KEY=VALUE",
                        help="a keyword argument of the domain's factory (VALUE read as TOML: "
                             "longest=1, only=[\"c00->c01\"], a bare word is text); "
                             "repeatable; recorded in the run")
    domain.add_argument("--domain-args", metavar="TOML",
                        help="the factory's keyword arguments from a TOML file (--domain-arg "
                             "items override its keys)")
    domain.add_argument("--for", dest="for_task", metavar="TASK",
                        help="train only the subtasks on a cheapest way to satisfy TASK "
                             "(every subtask assumed to succeed, each costing its step cap); "
                             "with --target, a subtask that stops at its step budget below "
                             "the target gets the ways round it trained too; the rooms take "
                             "DiRL's task names phi1..phi5, the large PointMaze its own")
    p.set_defaults(func=cmd_train)


def _printed_config(config: Any, args: argparse.Namespace) -> bool:
    """Check the target settings; with ``--print-config`` print the effective learner
    settings (TOML, or JSON with ``--json``) and say so."""
    from moprl.learning.config import dumps_config

    if config.target_steps is not None and config.target is None:
        raise MoprlError("--max-steps-per-subtask bounds training to a target: give --target")
    if not args.print_config:
        return False
    if args.json:
        print_json(config.to_json())
    else:
        print(dumps_config(config), end="")
    return True


def _check_rounds(config: Any, steps: int) -> None:
    """A cap of steps below one round of the budget is refused (a round trains it all)."""
    if config.target_steps is not None and config.target_steps < steps:
        raise MoprlError(f"--max-steps-per-subtask {config.target_steps:,} is less than one "
                         f"round of the budget (--steps {steps:,}): a round always trains "
                         "the whole budget; give at least that many")


def _target_cells(stats: Any, record: Any) -> list[str]:
    """The summary's training-to-a-target columns of one subtask."""
    from moprl.learning.target import lower_bound

    rec = record or {}
    return [f"{lower_bound(stats):.4f}", str(rec.get("rounds", "-")),
            f"{rec.get('steps', 0):,}", str(rec.get("stopped") or "-")]


def _mean_worst(stats: Any) -> tuple[float, float]:
    """The mean and the lowest success of a summary's subtasks."""
    mean = sum(v.success for v in stats.values()) / max(1, len(stats))
    return mean, min((v.success for v in stats.values()), default=0.0)


def _grid_world_named(text: str) -> bool:
    """Whether ``text`` is a grid world: a built-in world's name or an existing file."""
    from pathlib import Path

    from moprl.world import BUILTIN_WORLDS

    return text in BUILTIN_WORLDS or Path(text).exists()


def cmd_train(args: argparse.Namespace) -> int:
    if args.backend == "local" and not args.print_config and args.world is not None \
            and _grid_world_named(args.world):
        from moprl.defaults import PRESET_LEARNERS
        from moprl.workers import start_local_workers

        # a settings file may choose another learner: then the workers import what
        # their server lacks
        learner = args.learner or PRESET_LEARNERS.get(args.preset, "")
        start_local_workers(torch=learner != "numpy")  # its imports overlap the set-up
    from moprl.domains.registry import is_domain_name
    from moprl.learning.config import PpoConfig
    from moprl.learning.store import default_run_dir, load_manifest, optima_json
    from moprl.learning.train import default_steps, train
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    if args.world is not None and not _grid_world_named(args.world) \
            and is_domain_name(args.world):
        return cmd_train_domain(args)
    for flag, value in (("--domain-arg", args.domain_arg), ("--domain-args", args.domain_args),
                        ("--for", args.for_task)):
        if value:
            raise MoprlError(f"{flag} is for a domain other than the grid (rooms16, or "
                             "package.module:factory); a grid world takes --subtasks")
    overrides: dict[str, object] = {}
    if args.learner is not None:
        overrides["learner"] = args.learner
    if args.target is not None:
        overrides["target"] = args.target
    if args.max_steps_per_subtask is not None:
        overrides["target_steps"] = args.max_steps_per_subtask
    if args.shield is not None:
        overrides["shield"] = args.shield
    config = PpoConfig.resolve(args.preset, args.config, overrides or None,
                               "--learner, --target, --max-steps-per-subtask, --shield")
    if _printed_config(config, args):
        return EXIT_OK
    if args.world is None:
        raise MoprlError("moprl train needs a WORLD (a built-in world name or a TOML file)")
    world = load_world(args.world)
    subtasks = load_subtasks(args.subtasks, world)
    if not subtasks:
        raise MoprlError(f"no subtasks to train: {args.subtasks or 'the generated set of'} "
                         f"{world.name!r} is empty (a world of one room without doors or "
                         "labelled cells has none); give a subtask file with --subtasks")
    steps = args.steps if args.steps is not None else default_steps(world)
    _check_rounds(config, steps)
    out = args.out or default_run_dir(world, args.subtasks, args.seed)
    progress, on_progress = _train_progress([s.name for s in subtasks], steps, args.json)
    with progress:
        result = train(world, subtasks, out, steps=steps, episodes=args.episodes,
                       workers=args.workers, backend=args.backend, seed=args.seed,
                       force=args.force, config=config, optimum=not args.no_optimum,
                       on_progress=on_progress, ray_address=args.ray_address, log=args.log)
    summary, optima = result.summary, result.optima
    stats = summary.statistics
    training = load_manifest(summary.out).training or {}
    if args.json:
        doc = {"run": str(summary.out), "world": world.name, "steps": steps,
               "trained": summary.trained, "skipped": summary.skipped,
               "seconds": summary.seconds,
               "statistics": {k: v.to_json() for k, v in stats.items()},
               "optimum": optima_json(optima)}
        if config.target is not None:
            doc["target"] = config.target
            doc["training"] = dict(training)
        print_json(doc)
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"{len(stats)} subtasks in {summary.out} ({steps} steps each, "
                        f"{args.episodes} evaluation episodes)")
    columns = ["subtask", "success", "optimum", "mode", "cost", "optimal cost", "cost std"]
    if config.target is not None:
        columns += ["CP low", "rounds", "steps", "stopped"]
    for col in columns:
        table.add_column(col, justify="left" if col == "subtask" else "right")
    shown = [s for s in subtasks if s.name in stats]
    if len(shown) > MANY_SUBTASKS:  # the weakest ones; --json lists every subtask
        shown = sorted(shown, key=lambda s: (stats[s.name].success, s.name))[:SUMMARY_ROWS]
        table.title = (f"the {SUMMARY_ROWS} weakest of {len(stats)} subtasks in {summary.out} "
                       f"({steps} steps each, {args.episodes} evaluation episodes; --json "
                       "lists all)")
    for s in shown:
        st = stats[s.name]
        opt = optima.get(s.name)
        cells = [s.name, f"{st.success:.3f}",
                 "-" if opt is None else f"{opt.success:.3f}",
                 "greedy" if st.deterministic else "sampled",
                 "-" if st.cost is None else f"{st.cost:.1f}",
                 "-" if opt is None or opt.cost is None else f"{opt.cost:.1f}",
                 "-" if st.cost_std is None else f"{st.cost_std:.1f}"]
        if config.target is not None:
            cells += _target_cells(st, training.get(s.name))
        table.add_row(*cells)
    table_console().print(table)
    mean, worst = _mean_worst(stats)
    print(f"trained {len(summary.trained)}, reused {len(summary.skipped)} in "
          f"{summary.seconds:.1f} s; mean success {mean:.3f}, worst {worst:.3f}")
    if config.target is not None and training:
        spent = sum(int(r.get("steps", 0)) for r in training.values())
        why = [str(r.get("stopped")) for r in training.values()]
        print(f"target {config.target}: {spent:,} steps in all "
              f"({spent / max(1, len(training)):,.0f} per subtask); stopped: "
              + ", ".join(f"{w} {why.count(w)}" for w in ("target", "optimum", "cap")
                          if why.count(w)))
    return EXIT_OK


#: Above this many subtasks, training shows one overall bar and a row per subtask in
#: progress only, and the summary table lists the weakest :data:`SUMMARY_ROWS`.
MANY_SUBTASKS = 40
SUMMARY_ROWS = 20


def _train_progress(names: Sequence[str], steps: int, quiet: bool,
                    ) -> tuple[Any, Callable[[str, int, int, int], None]]:
    """A progress display (on a terminal, not with --json) and the callback that
    updates it: one row per subtask, or for a large set (more than
    :data:`MANY_SUBTASKS`) an overall bar and rows only for the subtasks in progress."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[info]}"), console=console,
                        disable=quiet or not console.is_terminal)
    many = len(names) > MANY_SUBTASKS
    total = progress.add_task("subtasks", total=len(names), info="trained and estimated") \
        if many else None
    rows: dict[str, Any] = {} if many else {
        n: progress.add_task(n, total=steps, info="waiting", visible=True) for n in names}
    finished: set[str] = set()

    def on_progress(name: str, done: int, episodes: int, successes: int) -> None:
        row = rows.get(name)
        if row is None:
            if name in finished:
                return
            row = rows[name] = progress.add_task(name, total=steps, info="")
        if episodes < 0:
            if many:
                progress.remove_task(row)
                del rows[name]
                finished.add(name)
                if total is not None:
                    progress.advance(total)
            else:
                progress.update(row, completed=steps, info="trained and estimated")
        else:
            rate = successes / episodes if episodes else 0.0
            progress.update(row, completed=done,
                            info=f"{episodes} episodes, success {rate:.2f}")

    return progress, on_progress


def parser_optimal(sub: Any) -> None:
    """The ``moprl optimal`` command line."""
    parents = [json_flag("print a JSON list of {name, start, goal, area, success, cost, ...}")]
    p = sub.add_parser(
        "optimal", parents=parents,
        help="the exact optimum of each subtask (success, cost)",
        description="Solve each subtask's MDP exactly (backward induction over the agent's "
                    "cell and the cells of the obstacles of the area's rooms, with the world's "
                    "dynamics) and print the best achievable success probability within "
                    "--max-steps steps and the expected steps of the successful episodes of a "
                    "success-optimal policy. Subtasks whose state space exceeds --max-states "
                    "are reported as too large.")
    p.add_argument("world", metavar="WORLD", help="a built-in world name or a TOML file")
    p.add_argument("--subtasks", metavar="SET|FILE",
                   help="a built-in set or a TOML subtask file (default: generated)")
    p.add_argument("--max-steps", type=int_in(1, 1_000_000), default=SUBTASK_STEPS,
                   metavar="N",
                   help=f"step cap per episode (default {SUBTASK_STEPS}, the estimation cap)")
    p.add_argument("--max-states", type=int_in(1), default=MAX_STATES, metavar="N",
                   help=f"refuse subtasks with more states than this (default {MAX_STATES:,})")
    p.set_defaults(func=cmd_optimal)


def cmd_optimal(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from moprl.subtasks import load_subtasks
    from moprl.subtasks.optimal import TooLargeError, optimum
    from moprl.world import load_world

    world = load_world(args.world)
    subtasks = load_subtasks(args.subtasks, world)
    rows: list[dict[str, Any]] = []
    console = Console(stderr=True)
    with Progress(console=console, disable=args.json or not console.is_terminal,
                  transient=True) as progress:
        bar = progress.add_task("solving", total=len(subtasks))
        for s in subtasks:
            try:
                rows.append(optimum(world, s, args.max_steps, max_states=args.max_states)
                            .to_json())
            except TooLargeError as exc:
                rows.append({**s.to_dict(), "max_steps": args.max_steps, "success": None,
                             "cost": None, "error": str(exc)})
            progress.advance(bar)
    if args.json:
        print_json(rows)
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"exact optimum of {len(subtasks)} subtasks of {world.name} within "
                        f"{args.max_steps} steps")
    for col in ("subtask", "start", "goal", "area", "success", "cost", "states"):
        table.add_column(col, justify="left" if col == "subtask" else "right")
    for r in rows:
        ok = r["success"] is not None
        table.add_row(r["name"], str(tuple(r["start"])), str(tuple(r["goal"])),
                      str(tuple(r["area"])), f"{r['success']:.4f}" if ok else "too large",
                      f"{r['cost']:.2f}" if r["cost"] is not None else "-",
                      f"{r['states']:,}" if ok else "-")
    table_console().print(table)
    for r in rows:
        if r["success"] is None:
            print(f"moprl: {r['error']}", file=sys.stderr)
    return EXIT_OK


def cmd_train_domain(args: argparse.Namespace) -> int:
    """``moprl train`` over a domain that is not the grid (:mod:`moprl.domains.registry`)."""
    import time
    from pathlib import Path

    from moprl.cli.common import default_workers
    from moprl.defaults import DEFAULT_STEPS
    from moprl.domains.registry import DomainSource, make_domain, parse_domain_args
    from moprl.learning.config import PpoConfig, load_config

    grid_only = [("--subtasks", args.subtasks is not None),
                 ("--backend ray", args.backend != "local"),
                 ("--ray-address", args.ray_address is not None),
                 ("--learner", args.learner is not None),
                 ("--shield", bool(args.shield)),
                 ("--preset thesis", args.preset != "default"),
                 ("--log tensorboard", args.log != "csv"),
                 ("--force", args.force)]
    refused = [flag for flag, given in grid_only if given]
    if refused:
        raise MoprlError(f"{', '.join(refused)}: the grid's only for now; a domain's subtasks "
                         "come from its factory (--domain-arg) and train with "
                         "stable-baselines3's PPO in local processes, without the shield (it "
                         "reads the grid's obstacles)")
    source = DomainSource(args.world, parse_domain_args(args.domain_arg, args.domain_args))
    domain = make_domain(source)
    if source.builtin:
        from moprl.experiments.rooms import ROOMS_CONFIG, ROOMS_STEPS

        base, default_budget = ROOMS_CONFIG, ROOMS_STEPS
    else:
        base, default_budget = PpoConfig(shield=False), DEFAULT_STEPS
    config = load_config(args.config, base) if args.config else base
    if args.target is not None or args.max_steps_per_subtask is not None:
        doc = config.to_json()
        if args.target is not None:
            doc["target"] = args.target
        if args.max_steps_per_subtask is not None:
            doc["target_steps"] = args.max_steps_per_subtask
        config = PpoConfig.from_json(doc, "--target, --max-steps-per-subtask")
    if _printed_config(config, args):
        return EXIT_OK
    only = None
    task = None
    if args.for_task is not None:
        from moprl.domains.registry import named_tasks

        task = named_tasks(source.spec).get(args.for_task, args.for_task)
        only = _useful(domain, task)
    steps = args.steps if args.steps is not None else default_budget
    _check_rounds(config, steps)
    out = Path(args.out) if args.out else Path("runs") / f"{domain.name}-seed{args.seed}"
    from moprl.learning.domain import train_domain

    def train(only: list[str] | None) -> Any:
        todo = [s.name for s in domain.subtasks if only is None or s.name in only]
        progress, on_progress = _train_progress(todo, steps, args.json)
        with progress:
            def done(name: str, stats: Any, seconds: float) -> None:
                on_progress(name, steps, -1, 0)

            return train_domain(domain, out, steps, args.seed, episodes=args.episodes,
                                config=config, only=only,
                                workers=args.workers or default_workers(),
                                on_subtask=done, source=source)

    t0 = time.perf_counter()
    if task is not None and config.target is not None:
        # a subtask that stops at its cap below the target gets the ways round it
        from moprl.planning.select import train_for

        run, only = train_for(domain, task, train)
    else:
        run = train(only)
    seconds = time.perf_counter() - t0
    names = [s.name for s in domain.subtasks if only is None or s.name in only]
    stats = {n: run.statistics[n] for n in names if n in run.statistics}
    if args.json:
        print_json({"run": str(out), "domain": domain.name, "source": source.to_json(),
                    "steps": steps, "subtasks": names, "seconds": round(seconds, 1),
                    "samples": {n: run.samples.get(n, 0) for n in stats},
                    "statistics": {k: v.to_json() for k, v in stats.items()},
                    **({"target": config.target,
                        "training": {n: run.training[n] for n in stats if n in run.training}}
                       if config.target is not None else {})})
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"{len(stats)} subtasks of {domain.name} in {out} ({steps:,} steps "
                        f"each, {args.episodes} evaluation episodes)")
    columns = ["subtask", "success", "mode", "cost", "cost std", "samples"]
    if config.target is not None:
        columns += ["CP low", "rounds", "steps", "stopped"]
    for col in columns:
        table.add_column(col, justify="left" if col == "subtask" else "right")
    for n, st in stats.items():
        cells = [n, f"{st.success:.3f}", "greedy" if st.deterministic else "sampled",
                 "-" if st.cost is None else f"{st.cost:.1f}",
                 "-" if st.cost_std is None else f"{st.cost_std:.1f}",
                 f"{run.samples.get(n, 0):,}"]
        if config.target is not None:
            cells += _target_cells(st, run.training.get(n))
        table.add_row(*cells)
    table_console().print(table)
    mean, worst = _mean_worst(stats)
    print(f"{len(stats)} subtasks in {seconds:.1f} s; mean success {mean:.3f}, worst "
          f"{worst:.3f}; plan with: moprl plan {out} TASK")
    return EXIT_OK


def _useful(domain: Any, task: str) -> list[str]:
    """The subtasks of ``domain`` on a cheapest way to satisfy ``task`` (each assumed to
    succeed at the cost of its step cap)."""
    from moprl.planning import hlm_from_domain
    from moprl.planning.select import useful_subtasks
    from moprl.tasks import parse

    formula = parse(task)
    unknown = sorted(formula.atoms - set(domain.atoms))
    if unknown:
        raise MoprlError(f"--for {task!r}: atom(s) {', '.join(unknown)} are not atoms of "
                         f"{domain.name} ({', '.join(domain.atoms)})")
    prior = hlm_from_domain(domain, {s.name: (1.0, float(s.max_steps))
                                     for s in domain.subtasks})
    names = useful_subtasks(prior, task)
    if not names:
        raise MoprlError(f"--for {task!r}: no sequence of {domain.name}'s subtasks can "
                         "satisfy it")
    return names
