"""The ``moprl`` command: parse arguments, call the library, print results.

Exit status: 0 success, 1 no subtask sequence satisfies the task, 2 bad input
(a message on stderr, never a traceback). ``--json`` prints one JSON document on
stdout for scripts.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from moprl.cli.common import EXIT_BAD_INPUT, EXIT_OK, EXIT_UNSAT
from moprl.cli.running import parser_demo, parser_report, parser_reproduce, parser_run
from moprl.cli.tasks import parser_plan, parser_task
from moprl.cli.training import parser_optimal, parser_train
from moprl.cli.worlds import cmd_show, parser_show, parser_subtasks, parser_worlds
from moprl.errors import MoprlError, Unsatisfiable

__all__ = ["build_parser", "main"]

# Lazy imports: the command modules import the library inside their handlers, so a
# command pays only for what it uses (``moprl task`` never loads training or plotting).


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

    for register in (parser_worlds, parser_show, parser_task, parser_subtasks,
                     parser_train, parser_optimal, parser_plan, parser_run, parser_report,
                     parser_demo, parser_reproduce):
        register(sub)
    # before or after the command; the command's own copy only when given
    parser.add_argument("--numerics", choices=NUMERIC_MODES, help=NUMERICS_HELP)
    for name in ("train", "optimal", "plan", "run", "report", "demo", "reproduce"):
        sub.choices[name].add_argument("--numerics", choices=NUMERIC_MODES,
                                       default=argparse.SUPPRESS, help=NUMERICS_HELP)
    return parser


#: The numerics modes (:mod:`moprl.numerics`; imported by name: it imports nothing).
NUMERIC_MODES = ("pinned", "native")
NUMERICS_HELP = ("pinned (default): the same seed gives the same numbers on any x86-64 CPU "
                 "with AVX2 (torch, MKL, numpy and OpenBLAS held to one kernel level, one "
                 "torch thread per process); native: every library picks its kernels for "
                 "this CPU (numbers hold on this machine only). Also MOPRL_NUMERICS; the "
                 "run's manifest records it")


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
        from moprl import numerics

        numerics.pin(args.numerics)  # before torch loads: every command imports it late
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
        # a second Ctrl-C (or the one the terminal sent the workers too) must not break
        # the interpreter's shutdown with "Exception ignored in ..." tracebacks
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return 130
    return status


#: Options naming a file a command writes (checked before any work starts).
OUTPUT_FILE_OPTIONS = ("plot", "gif", "draw", "dot", "hoa", "output")


def _needed_extras(args: argparse.Namespace) -> list[tuple[str, str]]:
    """The extras this command line needs, as (extra, what needs it)."""
    command = f"moprl {args.command}"
    needed = []
    # planning over a run measures consecutive subtasks with its policies (unless the
    # thesis's independent model is asked for; pairs already measured are checked in
    # the library, which asks for the extra only when it must run policies)
    over_run = (args.command == "plan" and not getattr(args, "hlm", None)
                and not getattr(args, "independent", False))
    if args.command in ("train", "run", "demo", "reproduce", "report") or over_run:
        needed.append(("learn", command + (" over a run" if over_run else "")))
    if getattr(args, "backend", None) == "ray":
        needed.append(("ray", "--backend ray"))
    if getattr(args, "log", None) == "tensorboard":
        needed.append(("tensorboard", "--log tensorboard"))
    return needed


def _check_early(args: argparse.Namespace) -> None:
    """Refuse at once what would otherwise fail only after the work: a missing extra,
    an output file that cannot be written, a malformed ``--pick``."""
    from moprl.extras import require
    from moprl.io import check_output

    for extra, needed_for in _needed_extras(args):
        require(extra, needed_for)

    files = [getattr(args, name, None) for name in OUTPUT_FILE_OPTIONS]
    if args.func is cmd_show:
        files.append(args.out)
    html = getattr(args, "html", None)
    if html is not None:  # moprl demo --html [FILE]
        files.append(html or str(Path(args.out) / "report.html"))
    for path in files:
        if path:
            check_output(path, getattr(args, "force", False))
    pick = getattr(args, "pick", None)
    if (pick is not None and pick not in ("safest", "cheapest")
            and (not pick.isdigit() or int(pick) < 1)):
        raise MoprlError(f"--pick must be safest, cheapest or a rank 1..N, not {pick!r}")


#: What the command line adds to a library error, by its hint: (prefix, suffix).
HINTS = {"retrain": ("", " (moprl train ... --force retrains it)"),
         "restore": ("", " (rerun the same 'moprl train' command with --force)"),
         "out": ("", " (--out)"),
         "pick": ("--", "")}


def _report_error(exc: MoprlError) -> None:
    from moprl.io import OutputExistsError

    text = getattr(exc, "pretty", None)
    message = text() if callable(text) else str(exc)
    prefix, suffix = HINTS.get(getattr(exc, "hint", None) or "", ("", ""))
    message = prefix + message + suffix
    if isinstance(exc, OutputExistsError):
        message += "; pass --force to overwrite it"
    print(f"moprl: error: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
