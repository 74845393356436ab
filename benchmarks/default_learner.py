"""The default learner against the previous default, side by side in one run.

For each seed, ``moprl train`` of a world's built-in subtask set at the thesis's budget
(20 x 5,000 steps on four rooms, 68 x 40,000 on nine rooms; all cores, optima cached,
fresh run directory) with this checkout and with an earlier commit (``--before``, run
from a git worktree with ``PYTHONPATH``), alternating, then every task of the world
(four rooms: the thesis's five; nine rooms: its three) planned with the conditioned
model and its safest Pareto path measured over 600 controller episodes. Both sides run
from git worktrees of their commits (``--after``, default ``HEAD``). Each side
uses its own defaults (the previous one: shield off, its own numerics), so the table
is what a user gets from ``moprl train`` before and after.

Printed per seed and version: training wall seconds, peak memory of the training
process (``ru_maxrss``; its workers are its children), the mean and worst
subtask estimate (600 episodes), the worst subtask's name, and each task's measured
success; then per version the mean and worst over the seeds and the ratio of the
training times. ``--json FILE`` keeps the rows.

Run: ``python benchmarks/default_learner.py --before ef819da [--after HEAD]
[--world nine-rooms] [--seeds 0-9] [--learner-before batched --learner-after numpy]``
(two learners of one commit: ``--before HEAD`` with both ``--learner-*``). The order
of the two sides alternates from seed to seed. The machine should be otherwise quiet (two
cores: one run at a time).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SETS = {"four-rooms": "small", "nine-rooms": "all"}

#: What each side runs: train (through the command line, as a user does), then plan and
#: measure every task with the library of that side.
CHILD = r"""
import json, sys
from moprl.defaults import FOUR_ROOM_TASKS, NINE_ROOM_TASKS
from moprl.learning import load_run
from moprl.pipeline import evaluate, plan_task, run_model
run = load_run(sys.argv[1])
tasks = FOUR_ROOM_TASKS if sys.argv[2] == "four-rooms" else NINE_ROOM_TASKS
model = run_model(run)
out = {}
for task in tasks:
    ev = evaluate(run, plan_task(run, task, model), pick="safest", episodes=600, seed=0)
    out[task] = ev.report.measured.success
print(json.dumps(out))
"""


#: Runs a command and prints on stderr the peak resident memory (KiB) of the largest
#: process it waited for (the training's main process; its workers report to it).
WRAP = (
    "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
    "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)")


def parse_seeds(text: str) -> list[int]:
    """``0-9`` or ``0,1,4``."""
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def one(src: Path, world: str, seed: int, cache: Path, learner: str | None = None,
        ) -> dict[str, Any]:
    """Train and measure one seed with the code under ``src`` (``learner``: its
    ``--learner``, else that side's default)."""
    env = {**os.environ, "PYTHONPATH": str(src), "MOPRL_CACHE_DIR": str(cache)}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", WRAP, sys.executable, "-m", "moprl",
                               "train", world, "--subtasks", SETS[world], "--seed",
                               str(seed), "--out", str(out), "--json",
                               *(["--learner", learner] if learner else [])],
                              check=True, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        peak = int(done.stderr.strip().splitlines()[-1])
        doc = json.loads((out / "manifest.json").read_text())
        stats = {k: v["success"] for k, v in doc["statistics"].items()}
        settings = doc.get("hyperparameters") or {}
        shield = bool(settings.get("shield", False))
        tasks = json.loads(subprocess.run(
            [sys.executable, "-c", CHILD, str(out), world], check=True, env=env,
            capture_output=True, text=True).stdout.strip().splitlines()[-1])
    worst = min(stats, key=lambda k: stats[k])
    return {"seed": seed, "seconds": round(seconds, 1), "peak_mb": round(peak / 1024),
            "shield": shield, "learner": settings.get("learner", "sb3"),
            "mean": sum(stats.values()) / len(stats),
            "worst": stats[worst], "worst_subtask": worst, "tasks": tasks}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="the commit of the previous default")
    ap.add_argument("--after", default="HEAD",
                    help="the commit of the new default (default: HEAD; both sides run from "
                         "worktrees, so editing the checkout meanwhile changes nothing)")
    ap.add_argument("--world", choices=sorted(SETS), default="four-rooms")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--learner-before", metavar="LEARNER",
                    help="the previous side's --learner (default: its default learner)")
    ap.add_argument("--learner-after", metavar="LEARNER",
                    help="the new side's --learner (default: its default learner)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    seeds = parse_seeds(args.seeds)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"previous": Path(tmp) / "before", "new": Path(tmp) / "after"}
        for name, commit in (("previous", args.before), ("new", args.after)):
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach",
                            str(trees[name]), commit], check=True, capture_output=True)
        try:
            sides = {name: tree / "src" for name, tree in trees.items()}
            caches = {name: Path(tmp) / f"cache-{name}" for name in sides}
            learners = {"previous": args.learner_before, "new": args.learner_after}
            for seed in seeds:
                # alternate which side runs first, so a drift of the machine's speed
                # falls on both
                order = list(sides.items()) if seed % 2 == 0 else list(sides.items())[::-1]
                for name, src in order:
                    row = {"version": name, **one(src, args.world, seed, caches[name],
                                                  learners[name])}
                    rows.append(row)
                    print(json.dumps(row), flush=True)
        finally:
            for tree in trees.values():
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(tree)], check=False, capture_output=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    report(rows, args.world)


def report(rows: list[dict[str, Any]], world: str) -> None:
    """The Markdown tables of the rows (per seed, then per version)."""
    tasks = list(rows[0]["tasks"])
    print(f"\n### {world}: previous default against the new one, seeds "
          f"{rows[0]['seed']}-{rows[-1]['seed']}\n")
    heads = [f"`{t}`".replace("|", "\\|") for t in tasks]  # a pipe in a cell: escaped
    print("| seed | version | learner | shield | train s | peak MB | mean subtask | "
          "worst subtask | " + " | ".join(heads) + " |")
    print("|---:|---|---|---|---:|---:|---:|---|" + "---:|" * len(tasks))
    for r in sorted(rows, key=lambda r: (r["seed"], r["version"] != "previous")):
        print(f"| {r['seed']} | {r['version']} | {r.get('learner', '')} | "
              f"{'on' if r['shield'] else 'off'} | "
              f"{r['seconds']:.1f} | {r['peak_mb']} | {r['mean']:.4f} | "
              f"{r['worst']:.3f} ({r['worst_subtask']}) | "
              + " | ".join(f"{r['tasks'][t]:.3f}" for t in tasks) + " |")
    print("\n| version | train s (mean) | mean subtask | worst subtask (any seed) | "
          + " | ".join(f"{h} mean / worst" for h in heads) + " |")
    print("|---|---:|---:|---:|" + "---:|" * len(tasks))
    means = {}
    for name in ("previous", "new"):
        mine = [r for r in rows if r["version"] == name]
        means[name] = sum(r["seconds"] for r in mine) / len(mine)
        cells = []
        for t in tasks:
            vals = [r["tasks"][t] for r in mine]
            cells.append(f"{sum(vals) / len(vals):.3f} / {min(vals):.3f}")
        print(f"| {name} | {means[name]:.1f} | "
              f"{sum(r['mean'] for r in mine) / len(mine):.4f} | "
              f"{min(r['worst'] for r in mine):.3f} | " + " | ".join(cells) + " |")
    print(f"\ntraining time, new / previous: {means['new'] / means['previous']:.2f}")


if __name__ == "__main__":
    main()
