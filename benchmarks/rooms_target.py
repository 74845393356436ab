"""DiRL's 16 rooms with and without training to a target, side by side on the same seeds.

For each seed, phi1-phi5 are trained and run as ``moprl reproduce --only rooms`` does
(``moprl.experiments.rooms.rooms_benchmark``: the subtasks each task can use, the
conditioned model, the safest path run for 100 and 600 episodes, samples counted as
DiRL counts them), once at the fixed budget (the benchmark's learner) and once with
``target`` set (rounds of the budget until each subtask's 95% Clopper-Pearson lower
end reaches it, or 10 budgets). Prints per task the mean and worst success over the
seeds, the mean samples, how many paths had the estimate inside the measured
interval (success and cost), and writes every record as JSON.

    python benchmarks/rooms_target.py --seeds 0,4 --target 0.99 --out /tmp/rooms-target
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from moprl.domains.rooms import PHI
from moprl.experiments.rooms import ROOMS_CONFIG, rooms_benchmark


def _summary(records: list[dict[str, Any]], label: str) -> list[str]:
    lines = []
    for task in PHI:
        rs = [r for r in records if r["task"] == task]
        if not rs:
            continue
        s600 = [r["success600"] for r in rs]
        lines.append(
            f"| {label} | {task} | {sum(s600) / len(s600):.3f} | {min(s600):.3f} | "
            f"{sum(r['samples'] for r in rs) / len(rs) / 1e6:.2f}M | "
            f"{sum(1 for r in rs if r.get('inside'))} of {len(rs)} | "
            f"{sum(1 for r in rs if r.get('cost_inside'))} of {len(rs)} | "
            f"{sum(r['cpu_seconds'] for r in rs) / len(rs):.0f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0,4", help="comma-separated seeds (default 0,4)")
    ap.add_argument("--target", type=float, default=0.99)
    ap.add_argument("--layout", default="rooms16")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="rooms-target", help="folder of the runs and records")
    ap.add_argument("--only-target", action="store_true",
                    help="skip the fixed-budget side")
    ap.add_argument("--map-free", action="store_true",
                    help="also the map-free learner at the fixed budget (moprl-map-free)")
    args = ap.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    out = Path(args.out)
    sides: list[tuple[str, Any, Path, str]] = [
        (f"target {args.target}", replace(ROOMS_CONFIG, target=args.target), out / "target",
         "moprl")]
    if not args.only_target:
        sides.append(("fixed budget", ROOMS_CONFIG, out / "fixed", "moprl"))
        if args.map_free:
            sides.append(("map-free, fixed budget", ROOMS_CONFIG, out / "fixed",
                          "moprl-map-free"))
    table = ["| learner | task | success 600 (mean) | worst seed | samples | "
             "success estimate inside CP 95% | cost estimate inside 95% | CPU s |",
             "|---|---|---|---|---|---|---|---|"]
    every: dict[str, Any] = {}
    for label, config, folder, method in sides:
        t0 = time.perf_counter()
        records = rooms_benchmark(folder, layouts=(args.layout,), seeds=seeds,
                                  workers=args.workers, config=config, methods=(method,))
        every[label] = {"seconds": round(time.perf_counter() - t0, 1), "records": records}
        table += _summary(records, label)
        out.mkdir(parents=True, exist_ok=True)  # after every side: a stopped run keeps it
        (out / "records.json").write_text(json.dumps(every, indent=1, default=str) + "\n")
        print(f"{label}: {every[label]['seconds']:.0f} s; {args.layout}, seeds "
              f"{', '.join(map(str, seeds))}", flush=True)
        print("\n".join(table), flush=True)


if __name__ == "__main__":
    main()
