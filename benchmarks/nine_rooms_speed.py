"""Nine rooms, side by side: ``moprl train nine-rooms`` (the thesis's 40,000 steps per
subtask, all 68 subtasks, all cores) with this checkout and with an earlier commit,
alternating, each into a fresh run directory with the optima cache warm, and the two
runs' statistics and weights hashes compared (they must be equal).

Run: ``python benchmarks/nine_rooms_speed.py --before 3521139 [--rounds 1] [--cache DIR]``. It makes
a git worktree of ``--before`` in a temporary folder and runs its code with
``PYTHONPATH``; the machine should be otherwise quiet.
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

ROOT = Path(__file__).resolve().parent.parent


def train(src: Path, out: Path, cache: Path) -> tuple[float, dict[str, object]]:
    env = {**os.environ, "PYTHONPATH": str(src), "MOPRL_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "moprl", "train", "nine-rooms", "--out", str(out),
                    "--json"], check=True, env=env, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    doc = json.loads((out / "manifest.json").read_text())
    return seconds, {"statistics": doc["statistics"],
                     "weights": {k: v["sha256"] for k, v in doc["weights"].items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="the commit to compare with")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--cache", help="the optima cache to use (default: a fresh one, filled "
                                    "by a first run that is not timed)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="moprl-speed-") as tmp:
        work = Path(tmp)
        old = work / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                        args.before], check=True, capture_output=True)
        try:
            cache = Path(args.cache) if args.cache else work / "cache"
            if not args.cache:
                train(ROOT / "src", work / "warm", cache)  # fills the optima cache
            times: dict[str, list[float]] = {"before": [], "now": []}
            results = {}
            for r in range(args.rounds):
                for name, src in (("before", old / "src"), ("now", ROOT / "src")):
                    secs, res = train(src, work / f"{name}{r}", cache)
                    times[name].append(secs)
                    results[name] = res
                    print(f"round {r + 1}: {name} {secs:.1f} s", flush=True)
            same = results["before"] == results["now"]
            b, n = min(times["before"]), min(times["now"])
            print(f"before ({args.before}): {', '.join(f'{t:.1f}' for t in times['before'])} s; "
                  f"now: {', '.join(f'{t:.1f}' for t in times['now'])} s; "
                  f"best ratio {b / n:.2f}x; statistics and weights equal: {same}")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)


if __name__ == "__main__":
    main()
