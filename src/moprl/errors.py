"""Errors that describe bad user input.

Every error a user can cause with a file or an argument derives from
:class:`MoprlError` (a :class:`ValueError`); the command line prints its message
and exits with status 2 instead of showing a traceback.
"""

from __future__ import annotations


class MoprlError(ValueError):
    """Bad input from the user (a file, a formula, an argument).

    :param message: what is wrong, in the library's terms (parameter names, not
        command-line flags).
    :param hint: what a front end may add, by key: ``"retrain"`` (train the subtask
        again, forcing it), ``"restore"`` (train again, forcing it, restores the
        manifest from its backup), ``"out"`` (another run directory), ``"pick"``
        (the message is about the path pick). The command line maps each to its
        flags.
    """

    def __init__(self, message: str = "", *, hint: str | None = None) -> None:
        super().__init__(message)
        self.hint = hint


class Unsatisfiable(Exception):
    """No subtask sequence satisfies the task (the command line exits with 1)."""


class WorldError(MoprlError):
    """A world file that cannot be loaded.

    :param message: what is wrong.
    :param source: the file name (or ``"<string>"``).
    :param line: 1-based line in the source file, if known.
    :param column: 1-based column in the source file, if known.
    """

    def __init__(
        self, message: str, source: str = "<string>", line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.message = message
        self.source = source
        self.line = line
        self.column = column
        where = source
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")
