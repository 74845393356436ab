"""A runtime monitor: feed letters one at a time, ask for the verdict.

Verdicts: ``"accepted"`` (the trace read so far satisfies the task: a controller
stops at once and counts a success), ``"rejected"`` (no continuation can satisfy
the task: a violation) or ``"pending"``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

from moprl.tasks.automaton import Dfa

Verdict = Literal["accepted", "rejected", "pending"]


class Monitor:
    """Tracks one trace through a task's DFA.

    :param dfa: the task's automaton.
    """

    def __init__(self, dfa: Dfa) -> None:
        self.dfa = dfa
        self.state = dfa.initial
        self.steps = 0

    def reset(self) -> None:
        """Forget the trace read so far."""
        self.state = self.dfa.initial
        self.steps = 0

    def step(self, letter: Iterable[str]) -> Verdict:
        """Read one letter (the set of atoms true now) and return the verdict."""
        self.state = self.dfa.step(self.state, letter)
        self.steps += 1
        return self.verdict

    @property
    def verdict(self) -> Verdict:
        """The verdict on the trace read so far (``pending`` before any letter)."""
        if self.steps == 0:
            return "pending"
        if self.dfa.is_accepting(self.state):
            return "accepted"
        if self.dfa.is_rejecting(self.state):
            return "rejected"
        return "pending"
