"""Scale: generated grids of rooms, end to end through the command line.

For each size (``--sizes 2x2 3x3 5x5 7x7 10x10``): ``moprl worlds generate`` (5 x 5
rooms, one obstacle each, seed 0), ``moprl train`` (the default budget per
subtask, all cores, the exact optima), then three tasks: a reach across the map
(``F g``, g in the bottom-right room), an ordering of three goals
(``F (p & F (y & F g))``) and an avoid task (``F g & G !R2``, the room east of the
start). Each task is planned (``moprl plan``) and its safest path run
(``moprl run``, 600 controller episodes, ``--max-steps``: default 2,000). The first
plan measures the run's consecutive subtask pairs (``RUN/pairs.json``): its time
minus a second plan's is the pair time. Every command is a child process, timed by
wall clock, and its process tree's resident memory (summed over the processes,
sampled every 0.1 s) gives the peak.

Run: ``python benchmarks/scale.py [--sizes 2x2 ... 10x10] [--out DIR] [--json FILE]``.
It is a benchmark, not a test; ``benchmarks/README.md`` ("Scale") has the table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

TASKS = ("F g", "F (p & F (y & F g))", "F g & G !R2")


def _tree_rss(root: int) -> int:
    """Resident bytes of ``root`` and all its descendants (from /proc)."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    page = os.sysconf("SC_PAGE_SIZE")
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            stat = Path(f"/proc/{name}/stat").read_text()
            statm = Path(f"/proc/{name}/statm").read_text().split()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(name))
        rss[int(name)] = int(statm[1]) * page
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        total += rss.get(pid, 0)
        todo.extend(children.get(pid, []))
    return total


def timed(cmd: list[str]) -> tuple[float, int, str]:
    """Run ``cmd``: (wall seconds, peak resident bytes of its tree, stdout)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    peak = [0]
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            peak[0] = max(peak[0], _tree_rss(proc.pid))
            stop.wait(0.1)

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    out, _ = proc.communicate()
    stop.set()
    thread.join()
    seconds = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed with status {proc.returncode}")
    return seconds, peak[0], out


def moprl(*args: str) -> list[str]:
    return [sys.executable, "-m", "moprl", *args]


def one_size(size: str, out: Path, max_steps: int, learner: str | None = None,
             ) -> dict[str, Any]:
    world, run = out / f"rooms-{size}.toml", out / f"run-{size}"
    timed(moprl("worlds", "generate", "--rooms", size, "-o", str(world), "--force"))
    rec: dict[str, Any] = {"size": size}
    secs, mem, _ = timed(moprl("train", str(world), "--out", str(run), "--json",
                               *(["--learner", learner] if learner else [])))
    rec.update(train_s=secs, train_mem=mem)
    manifest = json.loads((run / "manifest.json").read_text())
    succ = [s["success"] for s in manifest["statistics"].values()]
    rec.update(subtasks=len(succ), mean=sum(succ) / len(succ), worst=min(succ),
               below_090=sum(s < 0.90 for s in succ), steps=manifest["config"]["steps"])
    optima = (manifest.get("optimum") or {}).get("subtasks") or {}
    gaps = [optima[n]["success"] - s["success"] for n, s in manifest["statistics"].items()
            if isinstance(optima.get(n), dict) and optima[n].get("success") is not None]
    rec.update(optima=len(gaps), mean_gap=(sum(gaps) / len(gaps)) if gaps else None)
    first, mem1, _ = timed(moprl("plan", str(run), TASKS[0], "--json"))
    plans, mems = [], [mem1]
    for task in TASKS:
        s, m, _ = timed(moprl("plan", str(run), task, "--json"))
        plans.append(s)
        mems.append(m)
    rec.update(pair_s=max(0.0, first - plans[0]), plan_s=plans, plan_mem=max(mems))
    pairs = json.loads((run / "pairs.json").read_text())["pairs"]
    rec["pairs"] = len(pairs)
    runs, measured, rmem = [], [], []
    for task in TASKS:
        s, m, text = timed(moprl("run", str(run), task, "--json", "--max-steps",
                                 str(max_steps)))
        runs.append(s)
        rmem.append(m)
        report = json.loads(text) if text.strip() else {}
        measured.append(report.get("measured", {}).get("success"))
    rec.update(run_s=runs, run_mem=max(rmem), measured=measured)
    rec["total_s"] = rec["train_s"] + first + sum(plans[1:]) + sum(runs)
    rec["peak_mem"] = max(rec["train_mem"], rec["plan_mem"], rec["run_mem"])
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["2x2", "3x3", "5x5", "7x7", "10x10"])
    ap.add_argument("--out", default="scale-runs")
    ap.add_argument("--json", help="also write the records to this JSON file")
    ap.add_argument("--max-steps", type=int, default=2000,
                    help="the controller's step cap (default 2,000: a path across 100 "
                         "rooms needs more than the thesis's 300)")
    ap.add_argument("--learner", help="moprl train's --learner (default: the default's)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    print("| rooms | subtasks | train s | pair s (pairs) | plan s (3 tasks) | run s (3 tasks) "
          "| total s | peak GB | mean / worst subtask | measured (3 tasks) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|---|")
    for size in args.sizes:
        r = one_size(size, out, args.max_steps, args.learner)
        records.append(r)
        meas = " / ".join("-" if m is None else f"{m:.3f}" for m in r["measured"])
        print(f"| {size} | {r['subtasks']} | {r['train_s']:.1f} | {r['pair_s']:.1f} "
              f"({r['pairs']}) | {sum(r['plan_s']):.1f} | {sum(r['run_s']):.1f} | "
              f"{r['total_s']:.1f} | {r['peak_mem'] / 2**30:.2f} | "
              f"{r['mean']:.3f} / {r['worst']:.3f} | {meas} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1) + "\n")


if __name__ == "__main__":
    main()
