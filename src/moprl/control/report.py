"""The measured performance of a controller with its PAC guarantees."""

from __future__ import annotations

import math
from typing import Any

from moprl.control.controller import Simulation
from moprl.guarantees import (
    clopper_pearson,
    empirical_bernstein,
    hoeffding_cost_delta,
    hoeffding_delta,
    shortest_task_cost,
)
from moprl.tasks.automaton import Dfa
from moprl.world.spec import World


def _num(x: float) -> float | None:
    return None if x != x or math.isinf(x) else float(x)


def cost_bound(world: World, dfa: Dfa, sim: Simulation, eps_share: float = 0.05,
               ) -> dict[str, Any]:
    """The thesis's cost guarantee (section 3.5, Tables 5.10-5.12).

    ``a`` is the obstacle-free shortest cost of the task; ``b = k a`` with ``k``
    raised from 2 until the number of successful episodes costing more than
    ``k a`` stops changing; ``eps = eps_share * b``; ``n`` = successes with cost in
    ``[a, b]``; ``delta = 2 exp(-2 n eps^2 / (b - a)^2)``. Also reports the
    counts above 2a, 3a, 4a and an empirical-Bernstein interval at the same delta.
    """
    a = shortest_task_cost(world, dfa)
    costs = sim.costs
    out: dict[str, Any] = {"lower": a}
    if a is None or a == 0 or costs.size == 0:
        out.update({"upper": None, "epsilon": None, "delta": None, "n": int(costs.size)})
        return out
    above = {f"{k}a": int((costs > k * a).sum()) for k in (2, 3, 4)}
    k = 2
    while k < 100 and int((costs > k * a).sum()) != int((costs > (k + 1) * a).sum()):
        k += 1
    b = float(k * a)
    inside = costs[(costs >= a) & (costs <= b)]
    n = int(inside.size)
    eps = eps_share * b
    delta = hoeffding_cost_delta(n, float(a), b, eps) if n else None
    out.update({"upper": b, "k": k, "epsilon": eps, "delta": delta, "n": n,
                "above": above, "mean": _num(float(inside.mean())) if n else None})
    if n >= 2 and delta is not None and delta < 1:
        eb = empirical_bernstein(inside.tolist(), float(a), b, delta)
        out["empirical_bernstein"] = {"low": eb.low, "high": eb.high,
                                      "confidence": eb.confidence}
    return out


def path_report(task: str, names: list[str], estimated: tuple[float, float],
                world: World, dfa: Dfa, sim: Simulation, eps: float = 0.05,
                confidence: float = 0.95) -> dict[str, Any]:
    """Everything ``moprl run --json`` prints for one simulated path."""
    n, k = sim.episodes, sim.successes
    p = sim.success_rate
    delta = hoeffding_delta(n, eps)
    cp = clopper_pearson(k, n, confidence)
    return {
        "task": task, "path": names,
        "estimated": {"success": estimated[0], "cost": estimated[1]},
        "measured": {"success": p, "cost": _num(sim.cost), "cost_std": _num(sim.cost_std),
                     "episodes": n, "successes": k, "failures": sim.failures(),
                     "actions": "deterministic" if sim.deterministic else "stochastic",
                     "step_cap": sim.max_steps},
        "hoeffding": {"epsilon": eps, "delta": delta, "confidence": 1 - delta,
                      "low": max(0.0, p - eps), "high": min(1.0, p + eps)},
        "clopper_pearson": {"confidence": confidence, "low": cp.low, "high": cp.high},
        "cost_bound": cost_bound(world, dfa, sim),
        "estimate_inside_clopper_pearson": bool(cp.low <= estimated[0] <= cp.high),
    }


