"""The measured performance of a controller with its PAC guarantees, as typed
records (each with ``to_json()``, the form ``moprl run --json`` prints)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from moprl.control.controller import Simulation
from moprl.control.shortest import shortest_task_cost
from moprl.defaults import HOEFFDING_EPS
from moprl.guarantees import (
    clopper_pearson,
    empirical_bernstein,
    hoeffding_cost_delta,
    hoeffding_delta,
)
from moprl.tasks.automaton import Dfa
from moprl.world.spec import World


def _num(x: float) -> float | None:
    """``x``, or ``None`` for NaN and infinities (missing values in JSON)."""
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class Estimated:
    """What the plan predicts for a path.

    :param success: the product of its subtasks' estimated successes.
    :param cost: the sum of their estimated costs (steps).
    """

    success: float
    cost: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"success": self.success, "cost": self.cost}


@dataclass(frozen=True)
class Measured:
    """What the controller did.

    :param success: measured success probability (successes / episodes).
    :param cost: mean steps of the successful episodes (``None`` without success).
    :param cost_std: their standard deviation (``None`` without success).
    :param episodes: episodes run.
    :param successes: successful episodes.
    :param failures: episodes per failure cause (every cause of
        :data:`~moprl.control.controller.CAUSES`).
    :param actions: how the path's subtasks acted: ``"deterministic"`` (every one
        greedily), ``"stochastic"`` (every one by sampling) or ``"mixed"``.
    :param step_cap: the episode's step cap.
    """

    success: float
    cost: float | None
    cost_std: float | None
    episodes: int
    successes: int
    failures: Mapping[str, int]
    actions: str
    step_cap: int

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"success": self.success, "cost": self.cost, "cost_std": self.cost_std,
                "episodes": self.episodes, "successes": self.successes,
                "failures": dict(self.failures), "actions": self.actions,
                "step_cap": self.step_cap}


@dataclass(frozen=True)
class HoeffdingBound:
    """Two-sided Hoeffding: ``P(|p̂ - p| >= epsilon) <= delta``.

    :param epsilon: the half-width.
    :param delta: ``2 exp(-2 n epsilon^2)``.
    :param confidence: ``1 - delta``.
    :param low: ``max(0, p̂ - epsilon)``.
    :param high: ``min(1, p̂ + epsilon)``.
    """

    epsilon: float
    delta: float
    confidence: float
    low: float
    high: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"epsilon": self.epsilon, "delta": self.delta, "confidence": self.confidence,
                "low": self.low, "high": self.high}


@dataclass(frozen=True)
class ConfidenceInterval:
    """An interval holding the true value with the given confidence.

    :param confidence: e.g. 0.95.
    :param low: lower end.
    :param high: upper end.
    """

    confidence: float
    low: float
    high: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"confidence": self.confidence, "low": self.low, "high": self.high}


@dataclass(frozen=True)
class CostBound:
    """The thesis's cost guarantee (section 3.5, Tables 5.10-5.12), see :func:`cost_bound`.

    :param lower: ``a``, the obstacle-free shortest cost of the task (``None``: no
        way to satisfy it).
    :param upper: ``b = k a`` (``None`` when there is no bound).
    :param epsilon: ``0.05 b``.
    :param delta: ``2 exp(-2 n eps^2 / (b - a)^2)``.
    :param n: successes with cost in ``[a, b]`` (all successes without a bound).
    :param k: the multiple of ``a`` chosen.
    :param above: successes costing more than 2a, 3a and 4a.
    :param mean: mean cost of the ``n`` successes.
    :param empirical_bernstein: the empirical-Bernstein interval at ``delta``.
    """

    lower: int | None
    upper: float | None
    epsilon: float | None
    delta: float | None
    n: int
    k: int | None = None
    above: Mapping[str, int] = field(default_factory=dict)
    mean: float | None = None
    empirical_bernstein: ConfidenceInterval | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        if self.upper is None:
            return {"lower": self.lower, "upper": self.upper, "epsilon": self.epsilon,
                    "delta": self.delta, "n": self.n}
        out: dict[str, Any] = {"lower": self.lower, "upper": self.upper, "k": self.k,
                               "epsilon": self.epsilon, "delta": self.delta, "n": self.n,
                               "above": dict(self.above), "mean": self.mean}
        if self.empirical_bernstein is not None:
            eb = self.empirical_bernstein
            out["empirical_bernstein"] = {"low": eb.low, "high": eb.high,
                                          "confidence": eb.confidence}
        return out


@dataclass(frozen=True)
class StageReport:
    """One subtask of a simulated path: its estimate against what the controller did.

    :param subtask: the subtask's name.
    :param estimated: its estimated success (as the plan used it).
    :param started: episodes that started it.
    :param completed: episodes that completed it (or had the task accepted in it).
    """

    subtask: str
    estimated: float
    started: int
    completed: int

    @property
    def measured(self) -> float | None:
        """``completed / started`` (``None`` when no episode started it)."""
        return self.completed / self.started if self.started else None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"subtask": self.subtask, "estimated": self.estimated,
                "started": self.started, "completed": self.completed,
                "measured": self.measured}


@dataclass(frozen=True)
class PathReport:
    """Everything ``moprl run`` reports for one simulated path.

    :param task: the task's text.
    :param path: the subtasks' names in order.
    :param estimated: the plan's prediction.
    :param measured: the controller's outcome.
    :param hoeffding: Hoeffding's bound on the success.
    :param clopper_pearson: the exact binomial interval of the success.
    :param cost_bound: the thesis's cost guarantee.
    :param choice: how the path was picked (``"cheapest"``, ``"safest"``, a rank),
        when a caller says so.
    :param stages: per subtask, estimated against measured success (when known).
    """

    task: str
    path: tuple[str, ...]
    estimated: Estimated
    measured: Measured
    hoeffding: HoeffdingBound
    clopper_pearson: ConfidenceInterval
    cost_bound: CostBound
    choice: str | None = None
    stages: tuple[StageReport, ...] = ()

    @property
    def estimate_inside_clopper_pearson(self) -> bool:
        """Whether the estimated success lies inside the measured interval."""
        cp = self.clopper_pearson
        return bool(cp.low <= self.estimated.success <= cp.high)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (``moprl run --json``)."""
        out: dict[str, Any] = {
            "task": self.task, "path": list(self.path), "estimated": self.estimated.to_json(),
            "measured": self.measured.to_json(), "hoeffding": self.hoeffding.to_json(),
            "clopper_pearson": self.clopper_pearson.to_json(),
            "cost_bound": self.cost_bound.to_json(),
            "estimate_inside_clopper_pearson": self.estimate_inside_clopper_pearson}
        if self.stages:
            out["stages"] = [st.to_json() for st in self.stages]
        if self.choice is not None:
            out["choice"] = self.choice
        return out


def cost_bound(world: World, dfa: Dfa, sim: Simulation, eps_share: float = HOEFFDING_EPS,
               ) -> CostBound:
    """The thesis's cost guarantee (section 3.5, Tables 5.10-5.12).

    ``a`` is the obstacle-free shortest cost of the task; ``b = k a`` with ``k``
    raised from 2 until the number of successful episodes costing more than
    ``k a`` stops changing; ``eps = eps_share * b``; ``n`` = successes with cost in
    ``[a, b]``; ``delta = 2 exp(-2 n eps^2 / (b - a)^2)``. Also reports the
    counts above 2a, 3a, 4a and an empirical-Bernstein interval at the same delta.
    """
    a = shortest_task_cost(world, dfa)
    costs = sim.costs
    if a is None or a == 0 or costs.size == 0:
        return CostBound(a, None, None, None, int(costs.size))
    above = {f"{k}a": int((costs > k * a).sum()) for k in (2, 3, 4)}
    k = 2
    while k < 100 and int((costs > k * a).sum()) != int((costs > (k + 1) * a).sum()):
        k += 1
    b = float(k * a)
    inside = costs[(costs >= a) & (costs <= b)]
    n = int(inside.size)
    eps = eps_share * b
    delta = hoeffding_cost_delta(n, float(a), b, eps) if n else None
    eb = None
    if n >= 2 and delta is not None and delta < 1:
        iv = empirical_bernstein(inside.tolist(), float(a), b, delta)
        eb = ConfidenceInterval(iv.confidence, iv.low, iv.high)
    return CostBound(a, b, eps, delta, n, k, above,
                     _num(float(inside.mean())) if n else None, eb)


def range_cost_bound(sim: Simulation, eps_share: float = HOEFFDING_EPS) -> CostBound:
    """The cost guarantee where no shortest cost is known (a domain without one):
    every cost lies in ``[0, b]`` with ``b`` the controller's step cap, so Hoeffding's
    bound holds over all ``n`` successes with ``eps = eps_share * b``; plus the
    empirical-Bernstein interval at the same delta (``k`` is ``None``)."""
    costs = sim.costs
    n = int(costs.size)
    b = float(sim.max_steps)
    if n == 0 or b <= 0:
        return CostBound(0, None, None, None, n)
    eps = eps_share * b
    delta = hoeffding_cost_delta(n, 0.0, b, eps)
    eb = None
    if n >= 2 and delta < 1:
        iv = empirical_bernstein(costs.tolist(), 0.0, b, delta)
        eb = ConfidenceInterval(iv.confidence, iv.low, iv.high)
    return CostBound(0, b, eps, delta, n, None, {}, _num(float(costs.mean())), eb)


def path_report(task: str, names: Sequence[str], estimated: tuple[float, float],
                world: World | None, dfa: Dfa, sim: Simulation, *, eps: float = HOEFFDING_EPS,
                confidence: float = 0.95, choice: str | None = None,
                subtask_success: Sequence[float] | None = None,
                greedy: Sequence[bool] | None = None) -> PathReport:
    """The report of one simulated path (see :class:`PathReport`).

    :param world: the grid world (its shortest cost is the cost bound's lower end);
        ``None`` for another domain (:func:`range_cost_bound`).
    :param subtask_success: the estimated success of each subtask of the path; with
        it (and a simulation that recorded stages) the report has per-subtask stages.
    :param greedy: whether each subtask acted greedily (its estimated mode, or all
        forced greedy); default: the simulation's own flag for every one.
    """
    n, k = sim.episodes, sim.successes
    p = sim.success_rate
    delta = hoeffding_delta(n, eps)
    cp = clopper_pearson(k, n, confidence)
    stages: tuple[StageReport, ...] = ()
    if subtask_success is not None and sim.stage.size == n:
        stages = tuple(StageReport(name, est, started, done) for name, est, (started, done)
                       in zip(names, subtask_success, sim.stage_rates(len(names)),
                              strict=True))
    modes = set(greedy) if greedy else {sim.deterministic}
    actions = ("mixed" if len(modes) == 2 else
               "deterministic" if modes == {True} else "stochastic")
    measured = Measured(p, sim.cost, sim.cost_std, n, k, sim.failures(), actions,
                        sim.max_steps)
    return PathReport(task, tuple(names), Estimated(*estimated), measured,
                      HoeffdingBound(eps, delta, 1 - delta, max(0.0, p - eps),
                                     min(1.0, p + eps)),
                      ConfidenceInterval(confidence, cp.low, cp.high),
                      cost_bound(world, dfa, sim) if world is not None
                      else range_cost_bound(sim), choice, stages)
