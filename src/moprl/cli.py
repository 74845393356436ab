"""The ``moprl`` command: parse arguments, call the library, print results.

Exit status: 0 success, 1 no subtask sequence satisfies the task, 2 bad input
(a message on stderr, never a traceback). ``--json`` prints one JSON document on
stdout for scripts.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from moprl.defaults import (
    CONTROLLER_STEPS,
    DEFAULT_STEPS,
    EPISODES,
    MAX_STATES,
    SUBTASK_STEPS,
    THESIS_STEPS,
)
from moprl.errors import MoprlError, Unsatisfiable

if TYPE_CHECKING:
    pass

EXIT_OK, EXIT_UNSAT, EXIT_BAD_INPUT = 0, 1, 2


def _console() -> Any:
    """A rich console for tables: full width in a terminal, 200 columns in a pipe."""
    import shutil

    from rich.console import Console

    if sys.stdout.isatty():
        return Console()
    return Console(width=max(200, shutil.get_terminal_size().columns))


def _print_json(doc: Any) -> None:
    from moprl.io import dumps_json

    sys.stdout.write(dumps_json(doc, indent=2) + "\n")


# ------------------------------------------------------------------- commands
# ------------------------------------------------ argument types and shared options
#: Most episodes one command simulates or estimates (memory is bounded by chunks).
MAX_EPISODES = 10_000_000


def _int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in ``[lo, hi]`` (a clear message otherwise,
    exit status 2 through argparse)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < lo or (hi is not None and value > hi):
            bound = f"at least {lo:,}" if hi is None else f"between {lo:,} and {hi:,}"
            raise argparse.ArgumentTypeError(f"must be {bound} (got {value:,})")
        return value

    return parse


def _json_flag(help: str = "print JSON on stdout") -> argparse.ArgumentParser:
    """Parent parser: ``--json``."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--json", action="store_true", help=help)
    return p


def _seed_option(help: str) -> argparse.ArgumentParser:
    """Parent parser: ``--seed`` (a whole number, default 0)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--seed", type=_int_in(0, 2**63 - 1), default=0, help=help)
    return p


def _episodes_option(help: str, metavar: str | None = None) -> argparse.ArgumentParser:
    """Parent parser: ``--episodes`` (default :data:`~moprl.defaults.EPISODES`)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--episodes", type=_int_in(1, MAX_EPISODES), default=EPISODES,
                   metavar=metavar, help=help)
    return p


def _model_option() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--independent", action="store_true",
                   help="plan with the thesis's model: every subtask's success is its own "
                        "training estimate, whatever came before it (default: the success "
                        "right after its predecessor where both work in a room with "
                        "obstacles, measured once per run and kept in RUN/pairs.json)")
    return p


def _workers_option(help: str, metavar: str | None = None) -> argparse.ArgumentParser:
    """Parent parser: ``--workers`` (default: the command's)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--workers", type=_int_in(1, 256), metavar=metavar, help=help)
    return p


def _out_option(help: str, default: str | None = None, metavar: str | None = None,
                ) -> argparse.ArgumentParser:
    """Parent parser: ``--out``."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--out", default=default, metavar=metavar, help=help)
    return p


def _force_option() -> argparse.ArgumentParser:
    """Parent parser: ``--force`` for commands that write output files."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--force", action="store_true",
                   help="overwrite existing output files that moprl did not write (files "
                        "it wrote itself are replaced without it; symbolic links are "
                        "followed, devices and FIFOs written in place)")
    return p


def _parser_worlds(sub: Any) -> None:
    """The ``moprl worlds`` command line."""
    parents = [_json_flag()]
    p = sub.add_parser(
        "worlds", parents=parents,
        help="list the built-in worlds",
        description="List the built-in worlds with their size, rooms, doors "
                    "and obstacles.")
    p.set_defaults(func=cmd_worlds)


def cmd_worlds(args: argparse.Namespace) -> int:
    from moprl.world import BUILTIN_WORLDS, load_world

    worlds = [load_world(n) for n in BUILTIN_WORLDS]
    if args.json:
        _print_json({"worlds": [{
            "name": w.name, "width": w.width, "height": w.height, "rooms": list(w.room_labels),
            "doors": len(w.doors), "obstacles": w.num_obstacles, "atoms": sorted(w.atoms),
            "description": w.description} for w in worlds]})
        return EXIT_OK
    from rich.table import Table

    table = Table(title="built-in worlds")
    for col in ("name", "size", "rooms", "doors", "obstacles", "description"):
        table.add_column(col)
    for w in worlds:
        table.add_row(w.name, f"{w.width}x{w.height}", str(w.num_rooms), str(len(w.doors)),
                      str(w.num_obstacles), w.description)
    _console().print(table)
    return EXIT_OK


def _parser_show(sub: Any) -> None:
    """The ``moprl show`` command line."""
    parents = [_seed_option("seed of the obstacle spawn drawn in the picture (default 0)"),
               _out_option("write a picture of the world to this PNG file", metavar="PNG"),
               _json_flag(), _force_option()]
    p = sub.add_parser(
        "show", parents=parents,
        help="print a world's map and legend, optionally draw it",
        description="Print the ASCII map of WORLD next to its room map, a legend "
                    "of rooms, labelled cells and doors, and with --out draw it "
                    "as a PNG (walls, doors, coloured goals, start, rooms).")
    p.add_argument("world", metavar="WORLD",
                   help="a built-in world name (see 'moprl worlds') or a TOML file")
    p.add_argument("--subtasks", metavar="SET|FILE",
                   help="also list and draw a subtask set (built-in name or TOML file)")
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    from moprl.world import WorldBatch, load_world
    from moprl.world.render import ROOM_SYMBOLS, describe, plot_world, room_overlay, world_summary

    world = load_world(args.world)
    subtasks = []
    if args.subtasks:
        from moprl.subtasks import load_subtasks

        subtasks = load_subtasks(args.subtasks, world)
    batch = WorldBatch(world, 1, seed=args.seed)
    batch.reset()
    obstacles = batch.obstacles_xy[0]
    if args.out:
        plot_world(world, obstacles=obstacles, out=args.out, force=args.force,
                   subtasks=[(s.start, s.goal) for s in subtasks],
                   title=f"{world.name} (obstacles: one spawn, seed {args.seed})")
    if args.json:
        _print_json({**world_summary(world, obstacles),
                     "subtasks": [s.to_dict() for s in subtasks], "png": args.out})
        return EXIT_OK
    overlay = room_overlay(world)
    width = world.width
    print(f"{'map (o = obstacle)':<{width}}   rooms (+ = door)")
    from moprl.world.render import ascii_map

    drawn = ascii_map(world, None, obstacles).split("\n")
    for map_row, room_row in zip(drawn, overlay, strict=True):
        print(f"{map_row}   {room_row}")
    if world.num_rooms > len(ROOM_SYMBOLS):
        print(f"(room symbols repeat every {len(ROOM_SYMBOLS)} rooms: the {world.num_rooms} "
              "rooms are listed below)")
    print()
    print(describe(world))
    if subtasks:
        print(f"\n{len(subtasks)} subtasks:")
        for s in subtasks:
            print(f"  {s.name:<16} {s.start} -> {s.goal}  area {list(s.area)}")
    if args.out:
        print(f"\nwrote {args.out}")
    return EXIT_OK


def _parser_task(sub: Any) -> None:
    """The ``moprl task`` command line."""
    parents = [_json_flag(), _force_option()]
    p = sub.add_parser(
        "task", parents=parents,
        help="parse a finite-trace LTL task and build its automaton",
        description="Parse FORMULA (LTLf in Spot syntax: ! X X[!] F G U R W M & "
                    "xor | -> <->), print it fully parenthesised, its atoms, "
                    "the size of its minimal DFA and whether it is a pure "
                    "safety or guarantee task.")
    p.add_argument("formula", metavar="FORMULA", help='e.g. "F g & G !r3"')
    p.add_argument("--world", metavar="WORLD",
                   help="build the automaton over the letters this world produces (and warn "
                        "about atoms it never produces)")
    p.add_argument("--dot", metavar="FILE", help="write the automaton in Graphviz dot")
    p.set_defaults(func=cmd_task)


def cmd_task(args: argparse.Namespace) -> int:
    from moprl.io import write_output_text
    from moprl.tasks import compile, parse

    formula = parse(args.formula)
    letters = None
    unknown: list[str] = []
    if args.world:
        from moprl.world import load_world

        world = load_world(args.world)
        letters = world.letters
        unknown = sorted(formula.atoms - world.atoms)
    dfa = compile(formula, letters=letters)
    if args.dot:
        write_output_text(args.dot, dfa.to_dot(), args.force)
    kind = dfa.kind
    doc = {"formula": str(formula), "atoms": sorted(formula.atoms), "states": dfa.num_states,
           "letters": len(dfa.alphabet), "safety": dfa.is_safety,
           "guarantee": dfa.is_guarantee, "rejecting_sink": dfa.rejecting_sink,
           "accepting_states": [int(q) for q in range(dfa.num_states) if dfa.is_accepting(q)],
           "unknown_atoms": unknown, "dot": args.dot}
    for atom in unknown:
        print(f"moprl: warning: atom {atom!r} is never produced by world {args.world!r}",
              file=sys.stderr)
    if args.json:
        _print_json(doc)
        return EXIT_OK
    print(f"formula   {formula}")
    print(f"atoms     {', '.join(sorted(formula.atoms)) or '(none)'}")
    alphabet = f"the letters of {args.world}" if args.world else "all subsets of the atoms"
    print(f"automaton {dfa.num_states} states over {len(dfa.alphabet)} letters ({alphabet}), "
          f"accepting {doc['accepting_states']}, rejecting sink "
          f"{'none (cannot be violated)' if dfa.rejecting_sink is None else dfa.rejecting_sink}")
    print(f"class     {kind}")
    for q in range(min(dfa.num_states, 12)):
        mark = "accepting" if dfa.is_accepting(q) else "rejecting" if dfa.is_rejecting(q) else ""
        print(f"  q{q:<3} {mark:<10} {dfa.state_formulas[q]}")
    if dfa.num_states > 12:
        print(f"  ... {dfa.num_states - 12} more states")
    if args.dot:
        print(f"wrote {args.dot}")
    return EXIT_OK


def _load_hlm_source(args: argparse.Namespace) -> tuple[Any, str]:
    """The HLM and task from ``plan``'s positional arguments."""
    from moprl.planning import load_hlm

    if args.hlm:
        if len(args.args) != 1:
            raise MoprlError("with --hlm FILE give exactly one TASK")
        return load_hlm(args.hlm), args.args[0]
    if len(args.args) != 2:
        raise MoprlError("give RUN TASK (a run directory and a task), or --hlm FILE TASK")
    from moprl.learning.store import load_run
    from moprl.pipeline import run_model

    return run_model(load_run(args.args[0]), conditioned=not args.independent), args.args[1]


def _parser_plan(sub: Any) -> None:
    """The ``moprl plan`` command line."""
    parents = [_json_flag('print {"task": ..., "pareto": [{"success", "cost", "subtasks"}]}'),
               _model_option(), _force_option()]
    p = sub.add_parser(
        "plan", parents=parents,
        help="every Pareto-optimal (success, cost) subtask sequence for a task",
        description="Build the product of the subtask graph (from a trained RUN directory, or "
                    "an abstract --hlm JSON file) and the task's automaton, and find every "
                    "Pareto-optimal subtask sequence for (success probability, cost). "
                    "Over a RUN, a subtask's success may depend on the one before it: the "
                    "first plan measures consecutive subtasks with the run's policies "
                    "(about 10 s for four rooms) and keeps the counts in RUN/pairs.json. "
                    "Exit 1 if no subtask sequence satisfies the task.",
        usage="moprl plan (RUN | --hlm FILE) TASK [options]")
    p.add_argument("args", nargs="+", metavar="RUN TASK",
                   help="a run directory and a task, or just the task with --hlm")
    p.add_argument("--hlm", metavar="FILE", help="an abstract high-level model (JSON)")
    p.add_argument("--algorithm", choices=["boa", "martins"], default="boa",
                   help="Pareto search: BOA* (default) or Martins' label setting")
    p.add_argument("--plot", metavar="PNG", help="plot the Pareto front to this PNG")
    p.add_argument("--draw", metavar="PNG", help="draw the picked path on the map (RUN only)")
    p.add_argument("--pick", default="safest",
                   help="path to --draw: safest (default), cheapest or a rank 1..N")
    p.set_defaults(func=cmd_plan)


def cmd_plan(args: argparse.Namespace) -> int:
    from moprl.pipeline import pick_path
    from moprl.planning import plan
    from moprl.tasks import parse

    hlm, task = _load_hlm_source(args)
    formula = parse(task)
    for atom in sorted(formula.atoms - hlm.atoms):
        print(f"moprl: warning: atom {atom!r} is never produced by any subtask",
              file=sys.stderr)
    result = plan(hlm, formula, args.algorithm, text=task)
    if not result.satisfiable:
        if args.json:
            _print_json(_unsat_json(result, pareto=[]))
        raise Unsatisfiable(result.explain())
    picked = pick_path(result, args.pick)  # a rank beyond the front is an error, --draw or not
    if args.plot:
        from moprl.planning.plots import plot_plan_front

        plot_plan_front(result, args.plot, args.force)
    if args.draw:
        if hlm.world is None:
            raise MoprlError("--draw needs a world: plan from a RUN, not --hlm")
        from moprl.planning.plots import draw_path

        draw_path(result, picked, args.draw, args.force)
    if args.json:
        _print_json(result.to_json())
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"Pareto-optimal subtask sequences for {task}")
    for col in ("rank", "success", "cost", "subtasks", "sequence"):
        table.add_column(col, justify="right" if col in ("rank", "success", "cost",
                                                         "subtasks") else "left")
    for k, p in enumerate(result.paths, start=1):
        table.add_row(str(k), f"{p.success:.4f}", f"{p.cost:.2f}", str(len(p.subtasks)),
                      " -> ".join(p.vertices))
    console = _console()
    console.print(table)
    console.print(f"automaton {result.dfa.num_states} states; product {result.product.size} "
                  f"(vertices x edges); build {result.build_seconds * 1e3:.1f} ms, "
                  f"{result.algorithm} search {result.search_seconds * 1e3:.1f} ms")
    for what, path in (("plot", args.plot), ("draw", args.draw)):
        if path:
            console.print(f"wrote {path} ({what})")
    return EXIT_OK


def _unsat_json(result: Any, **empty: list[Any]) -> dict[str, Any]:
    """The ``--json`` document of an unsatisfiable task (exit status 1)."""
    return {"task": result.task, **empty, "satisfiable": False, "reason": result.explain()}


def _parser_subtasks(sub: Any) -> None:
    """The ``moprl subtasks`` command line."""
    p = sub.add_parser("subtasks", help="subtask sets: generate one from a world",
        description="Subtask sets. 'generate' writes one subtask for every "
                    "ordered pair of waypoints (start, doors, labelled cells) "
                    "of each room, with the room's bounding box as area.")
    ssub = p.add_subparsers(dest="subcommand", metavar="SUBCOMMAND", required=True)
    parents = [_json_flag(), _force_option()]
    g = ssub.add_parser(
        "generate", parents=parents,
        help="generate every waypoint-pair subtask of a world",
        description="Print (or write with -o) the generated subtasks of WORLD "
                    "as a TOML subtask file.")
    g.add_argument("world", metavar="WORLD", help="a built-in world name or a TOML file")
    g.add_argument("-o", "--output", metavar="FILE", help="write the TOML file here")
    g.set_defaults(func=cmd_subtasks_generate)


def cmd_subtasks_generate(args: argparse.Namespace) -> int:
    from moprl.io import write_output_text
    from moprl.subtasks import dumps_subtasks, generate
    from moprl.world import load_world

    world = load_world(args.world)
    subs = generate(world)
    text = dumps_subtasks(subs, world)
    if args.output:
        write_output_text(args.output, text, args.force)
        print(f"wrote {len(subs)} subtasks to {args.output}", file=sys.stderr)
    elif args.json:
        _print_json({"world": world.name, "subtasks": [x.to_dict() for x in subs]})
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _parser_train(sub: Any) -> None:
    """The ``moprl train`` command line."""
    parents = [_seed_option("run seed (default 0)"),
               _episodes_option(f"evaluation episodes per subtask (default {EPISODES})",
                                metavar="N"),
               _workers_option("worker processes (default: cores)", metavar="K"),
               _out_option("run directory (default runs/WORLD-SET-seedS)", metavar="RUN"),
               _json_flag()]
    p = sub.add_parser(
        "train", parents=parents,
        help="learn one PPO policy per subtask and estimate it",
        description="Train one PPO policy per subtask (stable-baselines3) in parallel "
                    "workers, estimate each with --episodes batched episodes (success rate, "
                    "mean cost of successes) and store weights (safetensors) and a manifest "
                    "in the run directory. Rerunning the same command resumes: finished "
                    "subtasks are not retrained.")
    p.add_argument("world", metavar="WORLD", nargs="?",
                   help="a built-in world name or a TOML file")
    p.add_argument("--subtasks", metavar="SET|FILE",
                   help="a built-in set (four-rooms/small, four-rooms/big, nine-rooms/all, or "
                        "small/big for short), a TOML subtask file; default: generated")
    p.add_argument("--steps", type=_int_in(0), metavar="N",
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
    p.add_argument("--learner", choices=["sb3", "batched"],
                   help="batched (the default preset's: the same PPO and network for groups "
                        "of 10 subtasks in one batched model, several times faster) or sb3 "
                        "(stable-baselines3's PPO, one process per subtask; the thesis "
                        "preset's)")
    p.add_argument("--config", metavar="TOML",
                   help="learner settings on top of --preset: any PpoConfig field by name "
                        "and a [rewards] table (see --print-config); kept in the manifest")
    p.add_argument("--print-config", action="store_true",
                   help="print the effective learner settings as TOML (JSON with --json) "
                        "and exit; a file for --config")
    p.add_argument("--no-optimum", action="store_true",
                   help="do not compute the exact optimum of each subtask for the summary")
    p.set_defaults(func=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    from moprl.learning.config import PpoConfig, dumps_config
    from moprl.learning.store import default_run_dir, optima_json
    from moprl.learning.train import default_steps, train
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    config = PpoConfig.resolve(args.preset, args.config,
                               None if args.learner is None else {"learner": args.learner},
                               "--learner")
    if args.print_config:
        if args.json:
            _print_json(config.to_json())
        else:
            print(dumps_config(config), end="")
        return EXIT_OK
    if args.world is None:
        raise MoprlError("moprl train needs a WORLD (a built-in world name or a TOML file)")
    world = load_world(args.world)
    subtasks = load_subtasks(args.subtasks, world)
    steps = args.steps if args.steps is not None else default_steps(world)
    out = args.out or default_run_dir(world, args.subtasks, args.seed)
    progress, on_progress = _train_progress([s.name for s in subtasks], steps, args.json)
    with progress:
        result = train(world, subtasks, out, steps=steps, episodes=args.episodes,
                       workers=args.workers, backend=args.backend, seed=args.seed,
                       force=args.force, config=config, optimum=not args.no_optimum,
                       on_progress=on_progress, ray_address=args.ray_address)
    summary, optima = result.summary, result.optima
    stats = summary.statistics
    if args.json:
        _print_json({"run": str(summary.out), "world": world.name, "steps": steps,
                     "trained": summary.trained, "skipped": summary.skipped,
                     "seconds": summary.seconds,
                     "statistics": {k: v.to_json() for k, v in stats.items()},
                     "optimum": optima_json(optima)})
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"{len(stats)} subtasks in {summary.out} ({steps} steps each, "
                        f"{args.episodes} evaluation episodes)")
    for col in ("subtask", "success", "optimum", "mode", "cost", "optimal cost", "cost std"):
        table.add_column(col, justify="left" if col == "subtask" else "right")
    for s in subtasks:
        st = stats.get(s.name)
        if st is None:
            continue
        opt = optima.get(s.name)
        table.add_row(s.name, f"{st.success:.3f}",
                      "-" if opt is None else f"{opt.success:.3f}",
                      "greedy" if st.deterministic else "sampled", f"{st.cost:.1f}",
                      "-" if opt is None or opt.cost is None else f"{opt.cost:.1f}",
                      f"{st.cost_std:.1f}")
    _console().print(table)
    mean = sum(v.success for v in stats.values()) / max(1, len(stats))
    print(f"trained {len(summary.trained)}, reused {len(summary.skipped)} in "
          f"{summary.seconds:.1f} s; mean success {mean:.3f}")
    return EXIT_OK


def _train_progress(names: Sequence[str], steps: int, quiet: bool,
                    ) -> tuple[Any, Callable[[str, int, int, int], None]]:
    """A progress display of one row per subtask (on a terminal, not with --json)
    and the callback that updates it."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[info]}"), console=console,
                        disable=quiet or not console.is_terminal)
    rows = {n: progress.add_task(n, total=steps, info="waiting", visible=True) for n in names}

    def on_progress(name: str, done: int, episodes: int, successes: int) -> None:
        row = rows[name]
        if episodes < 0:
            progress.update(row, completed=steps, info="trained and estimated")
        else:
            rate = successes / episodes if episodes else 0.0
            progress.update(row, completed=done,
                            info=f"{episodes} episodes, success {rate:.2f}")

    return progress, on_progress


def _parser_optimal(sub: Any) -> None:
    """The ``moprl optimal`` command line."""
    parents = [_json_flag("print a JSON list of {name, start, goal, area, success, cost, ...}")]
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
    p.add_argument("--max-steps", type=_int_in(1, 1_000_000), default=SUBTASK_STEPS,
                   metavar="N",
                   help=f"step cap per episode (default {SUBTASK_STEPS}, the estimation cap)")
    p.add_argument("--max-states", type=_int_in(1), default=MAX_STATES, metavar="N",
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
        _print_json(rows)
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
    _console().print(table)
    for r in rows:
        if r["success"] is None:
            print(f"moprl: {r['error']}", file=sys.stderr)
    return EXIT_OK


def _parser_run(sub: Any) -> None:
    """The ``moprl run`` command line."""
    parents = [_seed_option("simulation seed (default 0)"),
               _episodes_option(f"episodes (default {EPISODES})"),
               _json_flag(), _model_option(), _force_option()]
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
    p.add_argument("--max-steps", type=_int_in(1, 1_000_000),
                   default=CONTROLLER_STEPS,
                   help=f"step cap of an episode (default {CONTROLLER_STEPS})")
    p.add_argument("--deterministic", action="store_true",
                   help="greedy actions (default: sampled, as in the thesis)")
    p.add_argument("--plot", metavar="PNG", help="plot estimated and measured fronts")
    p.add_argument("--gif", metavar="GIF", help="animate episode 0 of the picked path")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    from moprl.learning.store import load_run
    from moprl.pipeline import evaluate_paths, pick_path, plan_task, run_model

    if args.all and args.pick is not None:
        raise MoprlError("--all simulates every Pareto path and --pick chooses one: give "
                         "one of them")
    run = load_run(args.run)
    result = plan_task(run, args.task, run_model(run, conditioned=not args.independent))
    if not result.satisfiable:
        if args.json:
            _print_json(_unsat_json(result, paths=[]))
        raise Unsatisfiable(result.explain())
    chosen = list(result.paths) if args.all else [pick_path(result, args.pick or "safest")]
    evals = evaluate_paths(run, result, chosen, args.episodes, args.seed,
                           deterministic=args.deterministic, max_steps=args.max_steps,
                           record=bool(args.gif))
    reports = [ev.report for ev in evals]
    if args.gif and len(chosen) == 1:
        from moprl.world.render import write_gif

        write_gif(run.world, evals[0].simulation.trajectories, args.gif, args.force)
    if args.plot:
        from moprl.planning.plots import plot_front

        plot_front([("estimated", [(r.estimated.cost, r.estimated.success) for r in reports]),
                    ("measured", [(r.measured.cost or 0.0, r.measured.success)
                                  for r in reports])], args.plot,
                   title=f"estimated vs measured: {args.task}", force=args.force)
    if args.json:
        docs = [r.to_json() for r in reports]
        _print_json(docs[0] if len(docs) == 1 else {"task": args.task, "paths": docs})
        return EXIT_OK
    _print_run_tables(reports, args)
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
    _console().print(table)
    if len(reports) == 1 and reports[0].stages:  # where the path loses its episodes
        stages = Table(title="per subtask: estimated vs measured success (completed of "
                             "started)")
        for col in ("subtask", "est. p", "meas. p", "completed / started"):
            stages.add_column(col, justify="left" if col == "subtask" else "right")
        for st in reports[0].stages:
            stages.add_row(st.subtask, f"{st.estimated:.3f}",
                           "-" if st.measured is None else f"{st.measured:.3f}",
                           f"{st.completed} / {st.started}")
        _console().print(stages)


def _parser_demo(sub: Any) -> None:
    """The ``moprl demo`` command line."""
    parents = [_seed_option("seed (default 0)"),
               _episodes_option(f"episodes per path (default {EPISODES})"),
               _workers_option("training worker processes (default: cores)"),
               _out_option("output directory (default runs/demo)", default="runs/demo"),
               _json_flag(), _model_option(), _force_option()]
    p = sub.add_parser(
        "demo", parents=parents,
        help="the main job end to end on four rooms (a few minutes)",
        description="Train the 20 small four-room subtasks at the thesis's budget (reused on "
                    "a second call), plan the thesis's five four-room tasks, simulate the "
                    "cheapest and the safest path of each and print one table with "
                    "estimated and measured performance and guarantees; writes plots.")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from moprl.experiments.demo import demo

    out = Path(args.out)
    rows = demo(out, args.episodes, args.workers, args.seed,
                log=lambda msg: print(msg, file=sys.stderr), conditioned=not args.independent,
                force=args.force)
    if args.json:
        _print_json({"run": str(out / "run"), "results": [r.to_json() for r in rows]})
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
    _console().print(table)
    inside = [r.estimate_inside_clopper_pearson for r in reports]
    print(f"estimate inside the measured Clopper-Pearson interval: {sum(inside)} of "
          f"{len(inside)} paths; plots in {out}/")
    return EXIT_OK


def _parser_reproduce(sub: Any) -> None:
    """The ``moprl reproduce`` command line."""
    parents = [_workers_option("parallel workers (default 2)"),
               _out_option("output directory", default="reproduction"),
               _json_flag("print results JSON on stdout"), _force_option()]
    p = sub.add_parser(
        "reproduce", parents=parents,
        help="the thesis's experiments and a report",
        description="Run the thesis's experiments (comparison with DiRL-style, "
                    "SPECTRL-style and flat PPO baselines; nine-room Pareto paths; planning "
                    "scalability; PAC guarantees) and write DIR/report.md, DIR/results.json "
                    "and figures. The full run uses the thesis's budgets; --quick reduced ones "
                    "(under 15 minutes on 2 cores) and says so in the report.")
    p.add_argument("--quick", action="store_true", help="reduced budgets (about 10 minutes)")
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--seeds", type=_int_in(1, 100),
                   help="seeds to average over (default 3; quick 1)")
    p.add_argument("--only", metavar="SECTIONS",
                   help="comma-separated subset of comparison,pareto,scalability,pac,curves")
    p.add_argument("--config", metavar="TOML",
                   help="learner settings of every method, as for 'moprl train --config' "
                        "(default: the default preset's)")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from moprl.experiments.reproduce import FULL, QUICK, SECTIONS, TINY, reproduce

    budget = TINY if args.tiny else QUICK if args.quick else FULL
    if args.seeds is not None:
        from dataclasses import replace

        budget = replace(budget, seeds=args.seeds)
    sections = tuple(args.only.split(",")) if args.only else SECTIONS
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        raise MoprlError(f"--only: unknown section(s) {', '.join(bad)} "
                         f"(choose from {', '.join(SECTIONS)})")
    from rich.console import Console

    console = Console(stderr=True)
    t0 = time.time()

    def log(msg: str) -> None:
        console.print(f"[{time.time() - t0:7.1f} s] {msg}")

    import shlex

    command = shlex.join(["moprl", *args.argv])
    config = None
    if args.config is not None:
        from moprl.learning.config import PpoConfig, load_config

        config = load_config(args.config, PpoConfig())
    results = reproduce(args.out, budget, sections, args.workers or 2, log=log,
                        command=command, config=config, force=args.force)
    if args.json:
        _print_json(results)
    else:
        print(f"wrote {args.out}/report.md and results.json in {results['seconds']} s")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``moprl`` command."""
    parser = argparse.ArgumentParser(
        prog="moprl",
        description="Learn subtask policies in a grid world with moving obstacles, plan every "
                    "Pareto-optimal (success, cost) subtask sequence for a finite-trace LTL "
                    "task, run it and report PAC guarantees (the MOPRL method).",
        epilog="Exit status: 0 ok, 1 no subtask sequence satisfies the task, 2 bad input.")
    from moprl import __version__

    parser.add_argument("--version", action="version", version=f"moprl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    for register in (_parser_worlds, _parser_show, _parser_task, _parser_subtasks,
                     _parser_train, _parser_optimal, _parser_plan, _parser_run, _parser_demo,
                     _parser_reproduce):
        register(sub)
    return parser


def _show_notes() -> None:
    """Print the library's notes (the ``moprl`` logger, warnings and above) on stderr
    as ``moprl: note: ...``, once per process."""
    import logging

    class Notes(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            print(f"moprl: note: {record.getMessage()}", file=sys.stderr)  # stderr as now

    log = logging.getLogger("moprl")
    if not any(type(h).__name__ == "Notes" for h in log.handlers):
        log.addHandler(Notes(logging.WARNING))
        log.propagate = False


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``moprl`` command; returns the exit status."""
    _show_notes()
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]  # as the command was given
    try:
        _check_early(args)
        status: int = args.func(args)
    except MoprlError as exc:
        _report_error(exc)
        return EXIT_BAD_INPUT
    except Unsatisfiable as exc:
        print(f"moprl: {exc}", file=sys.stderr)
        return EXIT_UNSAT
    except BrokenPipeError:
        return EXIT_OK
    except OSError as exc:
        print(f"moprl: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except RecursionError:
        print("moprl: error: the input nests too deeply to process; simplify it",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print("moprl: error: out of memory; try a smaller input (fewer episodes, a smaller "
              "task or world)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("moprl: interrupted", file=sys.stderr)
        return 130
    return status


#: Options naming a file a command writes (checked before any work starts).
OUTPUT_FILE_OPTIONS = ("plot", "gif", "draw", "dot", "output")


def _check_early(args: argparse.Namespace) -> None:
    """Refuse at once what would otherwise fail only after the work: an output file
    that cannot be written, a malformed ``--pick``."""
    from moprl.io import check_output

    files = [getattr(args, name, None) for name in OUTPUT_FILE_OPTIONS]
    if args.func is cmd_show:
        files.append(args.out)
    for path in files:
        if path:
            check_output(path, getattr(args, "force", False))
    pick = getattr(args, "pick", None)
    if (pick is not None and pick not in ("safest", "cheapest")
            and (not pick.isdigit() or int(pick) < 1)):
        raise MoprlError(f"--pick must be safest, cheapest or a rank 1..N, not {pick!r}")


def _report_error(exc: MoprlError) -> None:
    from moprl.io import OutputExistsError

    text = getattr(exc, "pretty", None)
    message = text() if callable(text) else str(exc)
    if isinstance(exc, OutputExistsError):
        message += "; pass --force to overwrite it"
    print(f"moprl: error: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
