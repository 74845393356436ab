"""Progress reports of long work, as plain callbacks (the library draws nothing).

A long stage calls ``on_progress(what, done, total)``: once with ``done == 0`` when it
starts and after each unit (a subtask trained, a pair measured, a path simulated, a
job finished), ``done == total`` at its end. ``what`` names the stage ("measuring
consecutive subtasks"); a stage of a stage puts a colon in it ("comparison: baseline
jobs"). The command line shows each stage as a rich progress bar on a terminal
(``moprl.cli.common.progress_bars``); a script passes its own callback, or nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

__all__ = ["OnProgress", "counted", "no_progress"]

#: ``on_progress(what, done, total)``.
OnProgress = Callable[[str, int, int], None]

T = TypeVar("T")


def no_progress(what: str, done: int, total: int) -> None:
    """The callback that reports nothing (the default everywhere)."""


def counted(items: Iterable[T], what: str, total: int,
            on_progress: OnProgress | None) -> Iterator[T]:
    """Yield ``items``, reporting ``(what, k, total)`` before the first (k = 0) and
    after each (k = 1..total).

    :param items: the units of work.
    :param what: the stage's name.
    :param total: how many units there are.
    :param on_progress: the callback (``None``: report nothing).
    """
    report = on_progress or no_progress
    report(what, 0, total)
    for k, item in enumerate(items, start=1):
        yield item
        report(what, k, total)
