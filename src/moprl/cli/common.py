"""Shared pieces of the command line: exit statuses, output helpers, argument types
and the options several commands share (each command keeps its own help text)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

from moprl.defaults import (
    EPISODES,
)
from moprl.progress import OnProgress

# Lazy imports: rich is imported where a table is printed.

EXIT_OK, EXIT_UNSAT, EXIT_BAD_INPUT = 0, 1, 2


def table_console() -> Any:
    """A rich console for tables: full width in a terminal, 200 columns in a pipe."""
    import shutil

    from rich.console import Console

    if sys.stdout.isatty():
        return Console()
    return Console(width=max(200, shutil.get_terminal_size().columns))


def print_json(doc: Any) -> None:
    from moprl.io import dumps_json

    sys.stdout.write(dumps_json(doc, indent=2) + "\n")


#: Most episodes one command simulates or estimates (memory is bounded by chunks).
MAX_EPISODES = 10_000_000


def probability(text: str) -> float:
    """An argparse type: a number strictly between 0 and 1 (a target success)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1 (exclusive), not {text}")
    return value


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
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


def json_flag(help: str = "print JSON on stdout") -> argparse.ArgumentParser:
    """Parent parser: ``--json``."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--json", action="store_true", help=help)
    return p


def seed_option(help: str) -> argparse.ArgumentParser:
    """Parent parser: ``--seed`` (a whole number, default 0)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--seed", type=int_in(0, 2**63 - 1), default=0, help=help)
    return p


def episodes_option(help: str, metavar: str | None = None) -> argparse.ArgumentParser:
    """Parent parser: ``--episodes`` (default :data:`~moprl.defaults.EPISODES`)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--episodes", type=int_in(1, MAX_EPISODES), default=EPISODES,
                   metavar=metavar, help=help)
    return p


def model_option() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--independent", action="store_true",
                   help="plan with the thesis's model: every subtask's success is its own "
                        "training estimate, whatever came before it (default: the success "
                        "right after its predecessor where both work in a room with "
                        "obstacles, measured once per run and kept in RUN/pairs.json)")
    return p


def domain_option() -> argparse.ArgumentParser:
    """Parent parser: ``--domain`` (a run trained on a user's domain names its entry
    point again: moprl imports no code because a run names it)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--domain", metavar="ENTRY_POINT",
                   help="the entry point package.module:factory of a RUN trained on your own "
                        "domain (its arguments come from the run); a built-in domain's or a "
                        "grid's run needs none")
    return p


def named_task(run: Any, task: str) -> str:
    """``task``, or the formula a built-in domain's run names so (the rooms' ``phi3``)."""
    source = getattr(run, "source", None)
    if source is None:
        return task
    from moprl.domains.registry import named_tasks

    return named_tasks(source.spec).get(task, task)


def workers_option(help: str, metavar: str | None = None) -> argparse.ArgumentParser:
    """Parent parser: ``--workers`` (default: the command's)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--workers", type=int_in(1, 256), metavar=metavar, help=help)
    return p


def out_option(help: str, default: str | None = None, metavar: str | None = None,
                ) -> argparse.ArgumentParser:
    """Parent parser: ``--out``."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--out", default=default, metavar=metavar, help=help)
    return p


def force_option() -> argparse.ArgumentParser:
    """Parent parser: ``--force`` for commands that write output files."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--force", action="store_true",
                   help="overwrite existing output files that moprl did not write (files "
                        "it wrote itself are replaced without it; symbolic links are "
                        "followed, devices and FIFOs written in place)")
    return p


def unsat_json(result: Any, **empty: list[Any]) -> dict[str, Any]:
    """The ``--json`` document of an unsatisfiable task (exit status 1)."""
    return {"task": result.task, **empty, "satisfiable": False, "reason": result.explain()}


@contextlib.contextmanager
def progress_bars(enabled: bool = True) -> Iterator[tuple[OnProgress, Callable[[str], None]]]:
    """Rich progress bars on stderr, one per stage of :mod:`moprl.progress` reports,
    while the block runs (on a terminal only: redirected output stays clean), and a
    ``log(message)`` that prints above them.

    :param enabled: ``False`` shows nothing (``--json`` with ``--quiet``-style use).
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    console = Console(stderr=True)
    bars = Progress(TextColumn("{task.description:<40}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=console,
                    disable=not enabled or not console.is_terminal)
    rows: dict[str, Any] = {}

    def on_progress(what: str, done: int, total: int) -> None:
        if what not in rows:
            rows[what] = bars.add_task(what, total=max(total, 1))
        bars.update(rows[what], completed=done, total=max(total, 1))

    def log(message: str) -> None:
        console.print(message, markup=False, highlight=False, soft_wrap=True)

    with bars:
        yield on_progress, log


def default_workers() -> int:
    """The default of every ``--workers``: the machine's cores (as ``moprl train``)."""
    import os

    return max(1, os.cpu_count() or 1)
