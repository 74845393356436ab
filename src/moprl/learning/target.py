"""Training to a target: the rule that decides, after each round, whether a subtask
trains on (``moprl train --target P``; docs/learning.md, "Training to a target").

A subtask trains in rounds of the per-subtask budget, each round continuing from the
weights of the best round so far, until

- the lower end of the 95% Clopper-Pearson interval of its estimated success reaches
  ``P`` (``"target"``), or, where the subtask's exact optimum is known and ``P`` is
  above what the optimum minus :data:`~moprl.learning.config.TARGET_SLACK` allows,
  reaches that instead (``"optimum"``);
- or another round would take it past its cap of steps (``"cap"``; the best round's
  weights and estimate stand).

Every round runs the learner's own schedule (the full step size falling to zero over
the round; a quarter of it for continuing rounds made seed 0 of four rooms worse:
670,000 steps and 7 subtasks at the cap against 560,000 and 4). Two rounds in a row
without a better estimate than the best so far make the next round start afresh (a
new initialisation and seed: a run stuck in a poor optimum), counted against the same
cap. Estimates in target mode use enough episodes that a policy at the target can show
it (:func:`target_episodes`), in stages (:func:`staged_estimate`): a quarter of them
first, the rest only for a policy whose point value reaches the target, and one whose
point value reaches it but whose lower end does not is extended by as many episodes
again, up to :data:`EXTEND` times, before another round is trained (more episodes of
the same policy, not more training). Pure
functions: the run loop is :func:`moprl.learning.train.train_run`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from moprl.learning.config import TARGET_SLACK, target_episodes
from moprl.learning.store import SubtaskStats

__all__ = ["EXTEND", "STOP_REASONS", "TrainingRecord", "borderline", "decide",
           "lower_bound", "merge_stats", "staged_estimate", "target_episodes", "target_goal"]

#: Why a subtask stopped training: reached the target, reached its optimum (minus the
#: slack), or ran into its cap of steps.
STOP_REASONS = ("target", "optimum", "cap")

#: Rounds in a row without a better estimate before the next round starts afresh.
STALL_ROUNDS = 2

#: How many times a borderline estimate is extended by as many episodes again.
EXTEND = 3


def lower_bound(stats: SubtaskStats) -> float:
    """The lower end of the 95% Clopper-Pearson interval of an estimate."""
    if stats.episodes <= 0 or stats.successes <= 0:
        return 0.0
    from scipy.stats import beta  # the exact interval's lower end (as moprl.guarantees)

    k, n = stats.successes, stats.episodes
    return float(beta.ppf(0.025, k, n - k + 1))


def borderline(stats: SubtaskStats, target: float) -> bool:
    """Whether an estimate's point value reaches ``target`` but its lower bound does
    not: more episodes of the same policy (not more training) may settle it."""
    return stats.success >= target and lower_bound(stats) < target


def merge_stats(a: SubtaskStats, b: SubtaskStats) -> SubtaskStats:
    """Two estimates of the same policy in the same mode as one: the episodes and
    successes add up; the cost is the successes' pooled mean and standard deviation."""
    k = a.successes + b.successes
    cost = cost_std = None
    if k:
        parts = [(s.successes, s.cost or 0.0, s.cost_std or 0.0) for s in (a, b) if s.successes]
        cost = sum(n * m for n, m, _ in parts) / k
        second = sum(n * (sd * sd + m * m) for n, m, sd in parts) / k
        cost_std = math.sqrt(max(0.0, second - cost * cost))
    n = a.episodes + b.episodes
    return SubtaskStats(k / n if n else 0.0, cost, cost_std, n, k, a.deterministic,
                        a.max_steps)


def staged_estimate(estimate: Callable[[int, int, list[int]], list[SubtaskStats]],
                    count: int, episodes: int, target: float | None) -> list[SubtaskStats]:
    """Estimates of a group of policies, in stages when there is a target.

    Without one: every policy on ``episodes``. With one: a quarter of the episodes
    first; the policies whose point estimate reaches the target get the other three
    quarters (the rest are clearly below it: another round will be trained, the
    quarter tells it enough); then a borderline one (:func:`borderline`) gets
    ``episodes`` more, up to :data:`EXTEND` times. Each stage runs only the policies
    that take part in it.

    :param estimate: ``estimate(n, stage, which)`` estimates the policies ``which``
        (indices into the group, in order) on ``n`` episodes each with the stage's own
        seeds (stage 0 the usual ones), one estimate per index; a policy's estimate
        must not depend on which others are estimated with it.
    :param count: the policies in the group.
    :param episodes: the full number of episodes (:func:`target_episodes`).
    """
    everyone = list(range(count))
    if target is None:
        return estimate(episodes, 0, everyone)
    first = max(1, episodes // 4)
    stats = estimate(first, 0, everyone)

    def extend(n: int, stage: int, which: list[int]) -> None:
        for i, more in zip(which, estimate(n, stage, which), strict=True):
            stats[i] = merge_stats(stats[i], more)

    want = [i for i, st in enumerate(stats) if st.success >= target]
    if want:
        extend(episodes - first, 1, want)
    for stage in range(2, EXTEND + 2):
        want = [i for i, st in enumerate(stats) if borderline(st, target)]
        if not want:
            break
        extend(episodes, stage, want)
    return stats


def target_goal(target: float, optimum: float | None) -> tuple[float, str]:
    """The value a subtask's lower bound must reach, and its stop reason:
    ``(target, "target")``, or ``(optimum - slack, "optimum")`` where that is lower."""
    if optimum is not None and optimum - TARGET_SLACK < target:
        return max(0.0, optimum - TARGET_SLACK), "optimum"
    return target, "target"


@dataclass(frozen=True)
class TrainingRecord:
    """How a subtask was trained to its target (kept in the run's manifest).

    :param rounds: rounds trained so far.
    :param steps: environment steps spent so far (restarts included).
    :param stopped: why training stopped (:data:`STOP_REASONS`), ``None`` while it goes on.
    :param restarts: rounds that started afresh.
    :param best_round: the round whose weights and estimate the run keeps.
    :param best_low: that round's Clopper-Pearson lower end.
    :param stalled: rounds in a row without a better estimate.
    :param fresh: whether the next round starts afresh.
    """

    rounds: int = 0
    steps: int = 0
    stopped: str | None = None
    restarts: int = 0
    best_round: int = 0
    best_low: float = -1.0
    stalled: int = 0
    fresh: bool = True

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"rounds": self.rounds, "steps": self.steps, "stopped": self.stopped,
                "restarts": self.restarts, "best_round": self.best_round,
                "best_low": self.best_low, "stalled": self.stalled, "fresh": self.fresh}

    @staticmethod
    def from_json(doc: Any) -> TrainingRecord:
        """Inverse of :meth:`to_json` (a malformed record starts over)."""
        if not isinstance(doc, dict):
            return TrainingRecord()
        try:
            stopped = doc.get("stopped")
            return TrainingRecord(int(doc["rounds"]), int(doc["steps"]),
                                  stopped if stopped in STOP_REASONS else None,
                                  int(doc.get("restarts", 0)), int(doc.get("best_round", 0)),
                                  float(doc.get("best_low", -1.0)), int(doc.get("stalled", 0)),
                                  bool(doc.get("fresh", False)))
        except (KeyError, TypeError, ValueError):
            return TrainingRecord()


def decide(record: TrainingRecord, stats: SubtaskStats, round_steps: int, goal: float,
           reason: str, cap: int) -> tuple[TrainingRecord, bool]:
    """The record after a round that spent ``round_steps`` and estimated ``stats``, and
    whether this round is the best so far (its weights are kept).

    :param goal: the lower bound to reach and ``reason`` the stop reason it gives
        (:func:`target_goal`).
    :param cap: the most steps the subtask may take.
    """
    low = lower_bound(stats)
    rounds, steps = record.rounds + 1, record.steps + round_steps
    best = low > record.best_low
    rec = replace(record, rounds=rounds, steps=steps, fresh=False)
    if best:
        rec = replace(rec, best_round=rounds, best_low=low, stalled=0)
    else:
        rec = replace(rec, stalled=record.stalled + 1)
    if rec.best_low >= goal:
        return replace(rec, stopped=reason), best
    if steps + round_steps > cap:
        return replace(rec, stopped="cap"), best
    if rec.stalled >= STALL_ROUNDS:
        rec = replace(rec, fresh=True, restarts=rec.restarts + 1, stalled=0)
    return rec, best
