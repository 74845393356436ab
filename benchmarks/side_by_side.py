"""The same numbers, faster? This checkout against an earlier commit, side by side.

Training (default): ``moprl train WORLD`` of the world's built-in subtask set at the
thesis's budget (four rooms 20 x 5,000 steps, nine rooms 68 x 40,000; all cores, the
optima cache warm) for each seed with both versions, alternating (the order swapped
from seed to seed), each into a fresh run directory; then the two runs' statistics and
weights hashes compared (for a change meant to keep every number they must be equal).

Pairs (``--pairs RUN``): the consecutive-pair measurement of a trained run (``moprl plan
RUN TASK`` on a copy without ``pairs.json``: it measures every dependent pair of the
run, then plans), with both versions alternating, and the two ``pairs.json`` counts
compared.

Run: ``python benchmarks/side_by_side.py --before COMMIT [--world four-rooms|nine-rooms]
[--seeds 0-9] [--rounds 1]`` or ``--before COMMIT --pairs RUN [--task "F g"]``. It makes a
git worktree of ``--before`` in a temporary folder and runs its code with
``PYTHONPATH``; the machine should be otherwise quiet (two cores: one run at a time).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SETS = {"four-rooms": "small", "nine-rooms": "all"}


def _moprl(src: Path, cache: Path, *args: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(src), "MOPRL_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "moprl", *args], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def train(src: Path, world: str, seed: int, out: Path, cache: Path,
          ) -> tuple[float, dict[str, object]]:
    """Seconds of ``moprl train`` and what must be equal (statistics, weights hashes)."""
    secs = _moprl(src, cache, "train", world, "--subtasks", SETS[world], "--seed", str(seed),
                  "--out", str(out), "--json")
    doc = json.loads((out / "manifest.json").read_text())
    return secs, {"statistics": doc["statistics"],
                  "weights": {k: v["sha256"] for k, v in doc["weights"].items()}}


def pairs(src: Path, run: Path, out: Path, task: str, cache: Path) -> tuple[float, object]:
    """Seconds of the first ``moprl plan`` over a copy of ``run`` and its pair counts."""
    out.mkdir()
    shutil.copy2(run / "manifest.json", out / "manifest.json")
    shutil.copytree(run / "policies", out / "policies")
    secs = _moprl(src, cache, "plan", str(out), task, "--json")
    return secs, json.loads((out / "pairs.json").read_text())["pairs"]


def seeds_of(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="the commit to compare with")
    ap.add_argument("--world", choices=sorted(SETS), default="nine-rooms")
    ap.add_argument("--seeds", default="0", help="training seeds, e.g. 0-9")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--pairs", metavar="RUN", help="time the pair measurement of this run")
    ap.add_argument("--task", default="F g", help="the task planned with --pairs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="moprl-speed-") as tmp:
        work = Path(tmp)
        old = work / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                        args.before], check=True, capture_output=True)
        try:
            cache = work / "cache"
            sides = {"before": old / "src", "now": ROOT / "src"}
            if not args.pairs:  # fill the optima cache, untimed
                train(ROOT / "src", args.world, 0, work / "warm", cache)
            times: dict[str, list[float]] = {"before": [], "now": []}
            unequal = []
            jobs = [(r, s) for r in range(args.rounds) for s in seeds_of(args.seeds)]
            for k, (r, seed) in enumerate(jobs):
                order = ("before", "now") if k % 2 == 0 else ("now", "before")
                got = {}
                for name in order:
                    out = work / f"{name}-{r}-{seed}"
                    if args.pairs:
                        secs, res = pairs(sides[name], Path(args.pairs), out, args.task, cache)
                    else:
                        secs, res = train(sides[name], args.world, seed, out, cache)
                    times[name].append(secs)
                    got[name] = res
                    shutil.rmtree(out, ignore_errors=True)
                same = got["before"] == got["now"]
                if not same:
                    unequal.append((r, seed))
                b, n = times["before"][-1], times["now"][-1]
                print(f"round {r + 1} seed {seed}: before {b:.1f} s, now {n:.1f} s "
                      f"({n / b:.2f}x), equal: {same}", flush=True)
            mb = sum(times["before"]) / len(times["before"])
            mn = sum(times["now"]) / len(times["now"])
            what = f"pairs of {args.pairs}" if args.pairs else f"{args.world} seeds {args.seeds}"
            print(f"{what}: before ({args.before}) mean {mb:.1f} s, best "
                  f"{min(times['before']):.1f} s; now mean {mn:.1f} s, best "
                  f"{min(times['now']):.1f} s; now / before {mn / mb:.2f} (means), "
                  f"{min(times['now']) / min(times['before']):.2f} (best); "
                  f"every result equal: {not unequal}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)


if __name__ == "__main__":
    main()
