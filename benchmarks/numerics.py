"""What the pinned numerics cost, side by side: the same ``moprl train`` (default: the
20 small four-room subtasks at the thesis's 5,000 steps, train + estimate, all cores)
with ``MOPRL_NUMERICS=pinned`` and ``native``, alternating, each into a fresh run
directory with the optima cache warm; then the pinned run again with every
instruction set forced down from outside, to show its weights do not move.

Run: ``python benchmarks/numerics.py [--rounds 3] [--world nine-rooms] [--steps N]``.
The machine should be otherwise quiet. Prints one table (median and each round's
wall time, the ratio to native) and whether the weights agree.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Another machine, as the libraries would see it (what the pin must override).
FORCED = {"ATEN_CPU_CAPABILITY": "default", "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
          "MKL_CBWR": "AUTO", "ONEDNN_MAX_CPU_ISA": "SSE41",
          "NPY_DISABLE_CPU_FEATURES": "X86_V3", "OPENBLAS_CORETYPE": "Nehalem",
          "OMP_NUM_THREADS": "2"}
#: What moprl sets (taken out of the environment the runs start from).
OURS = ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "ONEDNN_MAX_CPU_ISA", "NPY_DISABLE_CPU_FEATURES",
        "OPENBLAS_CORETYPE", "MOPRL_NUMERICS")


def train(args: argparse.Namespace, out: Path, cache: Path, env: dict[str, str],
          ) -> tuple[float, str, dict[str, object]]:
    """One ``moprl train``: wall seconds, the weights' hash, the manifest's numerics."""
    base = {k: v for k, v in os.environ.items() if k not in OURS}
    cmd = [sys.executable, "-m", "moprl", "train", args.world, "--out", str(out), "--json",
           "--no-optimum"]
    if args.subtasks:
        cmd += ["--subtasks", args.subtasks]
    if args.steps:
        cmd += ["--steps", str(args.steps)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**base, "MOPRL_CACHE_DIR": str(cache),
                                         "PYTHONPATH": str(ROOT / "src"), **env},
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    h = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(out.rglob("*.safetensors"))))
    doc = json.loads((out / "manifest.json").read_text())
    return seconds, h.hexdigest()[:16], doc.get("numerics", {})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="four-rooms")
    ap.add_argument("--subtasks", default=None, help="default: small for four-rooms")
    ap.add_argument("--steps", type=int, default=None, help="default: the thesis's budget")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    if args.subtasks is None and args.world == "four-rooms":
        args.subtasks = "small"
    modes = {"pinned": {"MOPRL_NUMERICS": "pinned"}, "native": {"MOPRL_NUMERICS": "native"}}
    with tempfile.TemporaryDirectory(prefix="moprl-numerics-") as tmp:
        work = Path(tmp)
        cache = work / "cache"
        times: dict[str, list[float]] = {m: [] for m in modes}
        hashes: dict[str, set[str]] = {m: set() for m in modes}
        record: dict[str, object] = {}
        for r in range(args.rounds):
            for name, env in modes.items():
                secs, digest, numerics = train(args, work / f"{name}{r}", cache, env)
                times[name].append(secs)
                hashes[name].add(digest)
                record[name] = numerics
                print(f"round {r + 1}: {name} {secs:.1f} s ({digest})", flush=True)
        _, forced, forced_rec = train(args, work / "forced", cache,
                                      {**FORCED, "MOPRL_NUMERICS": "pinned"})
    ref = statistics.median(times["native"])
    print(f"\n{args.world}{' ' + args.subtasks if args.subtasks else ''}, "
          f"{args.rounds} rounds, wall time of `moprl train` (train + estimate):\n")
    print("| numerics | median s | rounds | x native | weights |")
    print("|---|---|---|---|---|")
    for name in modes:
        med = statistics.median(times[name])
        rounds = " / ".join(f"{t:.1f}" for t in times[name])
        print(f"| {name} | {med:.1f} | {rounds} | {med / ref:.2f} | "
              f"{', '.join(sorted(hashes[name]))} |")
    same = hashes["pinned"] == {forced}
    print(f"\npinned with {', '.join(f'{k}={v}' for k, v in FORCED.items())} forced: "
          f"weights {forced} ({'the same' if same else 'DIFFERENT'}); level "
          f"{forced_rec.get('level')}")
    cpu = record["pinned"].get("cpu", {}) if isinstance(record["pinned"], dict) else {}
    print(f"CPU: {cpu.get('model')} ({cpu.get('vendor')}, {cpu.get('isa')})")
    if not same or len(hashes["pinned"]) != 1:
        sys.exit(1)


if __name__ == "__main__":
    main()
