"""``moprl task`` and ``moprl plan``: a task's automaton, and every Pareto-optimal
subtask sequence for it."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from moprl.cli.common import (
    EXIT_OK,
    domain_option,
    force_option,
    json_flag,
    model_option,
    named_task,
    print_json,
    probability,
    progress_bars,
    table_console,
    unsat_json,
)
from moprl.defaults import TIME_ESTIMATES
from moprl.errors import MoprlError, Unsatisfiable

# Lazy imports: the library is imported inside each handler (start-up of the command
# line).


def parser_task(sub: Any) -> None:
    """The ``moprl task`` command line."""
    parents = [json_flag(), force_option()]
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
    p.add_argument("--dot", metavar="FILE",
                   help="write the automaton in Graphviz dot (- for stdout: only it)")
    p.add_argument("--hoa", metavar="FILE",
                   help="write the automaton in the HOA format (a Buchi automaton with "
                        "Spot's finite-word encoding: the extra atom 'alive'), for Spot's "
                        "autfilt and other omega-automata tools (- for stdout: only it, "
                        "e.g. moprl task 'F g' --hoa - | autfilt)")
    p.set_defaults(func=cmd_task)


def cmd_task(args: argparse.Namespace) -> int:
    from moprl.io import write_output_text
    from moprl.tasks import compile, parse

    to_stdout = [flag for flag, value in (("--dot", args.dot), ("--hoa", args.hoa))
                 if value == "-"]
    if len(to_stdout) > 1 or (to_stdout and args.json):
        raise MoprlError("only one of --dot -, --hoa - and --json can write to stdout")
    formula = parse(args.formula)
    letters = None
    unknown: list[str] = []
    if args.world:
        from moprl.world import load_world

        world = load_world(args.world)
        letters = world.letters
        unknown = sorted(formula.atoms - world.atoms)
    dfa = compile(formula, letters=letters)
    texts = {}
    if args.dot:
        texts["--dot"] = dfa.to_dot()
    if args.hoa:
        try:
            texts["--hoa"] = dfa.to_hoa(name=args.formula)
        except ValueError as exc:
            raise MoprlError(str(exc)) from None
    for flag, path in (("--dot", args.dot), ("--hoa", args.hoa)):
        if path and path != "-":
            write_output_text(path, texts[flag], args.force)
    if to_stdout:  # the automaton is the output: nothing else on stdout
        sys.stdout.write(texts[to_stdout[0]])
        return EXIT_OK
    kind = dfa.kind
    doc = {"formula": str(formula), "atoms": sorted(formula.atoms), "states": dfa.num_states,
           "letters": len(dfa.alphabet), "safety": dfa.is_safety,
           "guarantee": dfa.is_guarantee, "rejecting_sink": dfa.rejecting_sink,
           "accepting_states": [int(q) for q in range(dfa.num_states) if dfa.is_accepting(q)],
           "unknown_atoms": unknown, "dot": args.dot, "hoa": args.hoa}
    for atom in unknown:
        print(f"moprl: warning: atom {atom!r} is never produced by world {args.world!r}",
              file=sys.stderr)
    if args.json:
        print_json(doc)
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
    for written in (args.dot, args.hoa):
        if written:
            print(f"wrote {written}")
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
    from moprl.learning.runs import load_run
    from moprl.pipeline import run_model

    run = load_run(args.args[0], args.domain)
    with progress_bars() as (on_progress, _):
        model = run_model(run, conditioned=not args.independent, on_progress=on_progress)
    return model, named_task(run, args.args[1])


def parser_plan(sub: Any) -> None:
    """The ``moprl plan`` command line."""
    parents = [json_flag('print {"task": ..., "pareto": [{"success", "cost", "subtasks"}]}'),
               model_option(), force_option(), domain_option()]
    p = sub.add_parser(
        "plan", parents=parents,
        help="every Pareto-optimal (success, cost) subtask sequence for a task",
        description="Build the product of the subtask graph (from a trained RUN directory, or "
                    "an abstract --hlm JSON file) and the task's automaton, and find every "
                    "Pareto-optimal subtask sequence for (success probability, cost). "
                    "Over a RUN, a subtask's success may depend on the one before it: the "
                    "first plan measures consecutive subtasks with the run's policies "
                    f"({TIME_ESTIMATES['pairs']} for four rooms) and keeps the counts in "
                    "RUN/pairs.json. "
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
    p.add_argument("--target", type=probability, metavar="P",
                   help="list, per Pareto path, the subtasks estimated below P and the "
                        "path's success if they reached P (where 'moprl train --target P' "
                        "would pay)")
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
            print_json(unsat_json(result, pareto=[]))
        raise Unsatisfiable(result.explain())
    picked = pick_path(result, args.pick)  # a rank beyond the front is an error, --draw or not
    if args.plot:
        from moprl.planning.plots import plot_plan_front

        plot_plan_front(result, args.plot, args.force)
    if args.draw:
        if hlm.world is None:
            raise MoprlError("--draw needs a grid world's map: plan from a grid RUN (not --hlm "
                             "or a domain's run)")
        from moprl.planning.plots import draw_path

        draw_path(result, picked, args.draw, args.force)
    gains = None
    if args.target is not None:
        from moprl.planning import target_gains

        gains = target_gains(result.paths, args.target)
    if args.json:
        doc = result.to_json()
        if gains is not None:
            doc["target"] = {"target": args.target, "paths": gains}
        print_json(doc)
        return EXIT_OK
    from rich.table import Table

    table = Table(title=f"Pareto-optimal subtask sequences for {task}")
    for col in ("rank", "success", "cost", "subtasks", "sequence"):
        table.add_column(col, justify="right" if col in ("rank", "success", "cost",
                                                         "subtasks") else "left")
    for k, p in enumerate(result.paths, start=1):
        table.add_row(str(k), f"{p.success:.4f}", f"{p.cost:.2f}", str(len(p.subtasks)),
                      " -> ".join(p.vertices))
    console = table_console()
    console.print(table)
    if gains is not None:
        print_target_gains(console, gains, args.target)
    console.print(f"automaton {result.dfa.num_states} states; product {result.product.size} "
                  f"(vertices x edges); build {result.build_seconds * 1e3:.1f} ms, "
                  f"{result.algorithm} search {result.search_seconds * 1e3:.1f} ms")
    for what, path in (("plot", args.plot), ("draw", args.draw)):
        if path:
            console.print(f"wrote {path} ({what})")
    return EXIT_OK


def print_target_gains(console: Any, gains: list[dict[str, Any]], target: float) -> None:
    """The table of ``--target``: per path, its subtasks below the target and what
    reaching it would give."""
    from rich.table import Table

    table = Table(title=f"where training to {target} pays: subtasks estimated below it")
    for col in ("rank", "success", f"at {target}", "gain", "subtasks below"):
        table.add_column(col, justify="left" if col == "subtasks below" else "right")
    for k, g in enumerate(gains, start=1):
        weak = ", ".join(f"{w['subtask']} {w['success']:.3f}" for w in g["weak"]) or "none"
        table.add_row(str(k), f"{g['success']:.4f}", f"{g['at_target']:.4f}",
                      f"{g['gain']:+.4f}", weak)
    console.print(table)
