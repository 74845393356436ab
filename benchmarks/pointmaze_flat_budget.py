"""How much a flat baseline on PointMaze needs: PPO on the large maze x a task's
automaton (sparse and shaped) at growing budgets, beside the samples MOPRL used.

    python benchmarks/pointmaze_flat_budget.py [--task phi1] [--seed 0]
        [--steps 300000,1000000,2156747] [--episodes 600] [--workers 2]

``moprl reproduce --only pointmaze`` gives each flat baseline MOPRL's samples up to
300,000 steps (SB3's PPO on this product runs a few thousand steps a second); this runs
the same baseline (:func:`moprl.experiments.pointmaze.flat_baseline`) at the budgets
given, both modes side by side in ``--workers`` processes, and prints one row per
(mode, budget): success over ``--episodes`` episodes from the start cell, training
CPU seconds, the failures.
"""

from __future__ import annotations

import argparse
import time
from typing import Any


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="phi1", help="a task of the large maze (phi1..phi5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", default="300000,1000000,2156747",
                   help="comma-separated training budgets (environment steps)")
    p.add_argument("--episodes", type=int, default=600)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    from moprl.domains.pointmaze import MAZES, PHI, require_robotics
    from moprl.learning.train import forked_map

    require_robotics()
    budgets = [int(x) for x in args.steps.split(",")]
    jobs = [(MAZES["pointmaze-large"], PHI[args.task], n, args.seed, args.episodes, mode)
            for n in budgets for mode in ("flat", "shaped")]
    t = time.perf_counter()
    rows = list(forked_map(_one, jobs, args.workers))
    print(f"| task | seed | mode | steps | success ({args.episodes}) | cost | "
          "training CPU s | failures |")
    print("|---|---:|---|---:|---:|---:|---:|---|")
    for job, r in zip(jobs, rows, strict=True):
        cost = "–" if r["cost"] is None else f"{r['cost']:.1f}"
        print(f"| {args.task} | {args.seed} | {job[5]} | {job[2]:,} | {r['success']:.3f} | "
              f"{cost} | {r['cpu_seconds']:.0f} | {r['failures']} |")
    print(f"wall {time.perf_counter() - t:.0f} s")


def _one(job: tuple[Any, ...]) -> dict[str, Any]:
    from moprl.experiments.pointmaze import flat_baseline

    return flat_baseline(*job)


if __name__ == "__main__":
    main()
