"""Another processor, emulated: the same seed must give the same bits on it.

Forcing instruction sets down by environment variables (``.ci/run``'s FORCED) runs on
the same processor, so it cannot show a kernel whose rounding depends on the processor
itself (SB3's default Adam did: MKL's ``COMPATIBLE`` square root, docs/learning.md).
This script trains every learner briefly (the torch and numpy batched learners through
``train_run``, with estimation; SB3's subtask learner; the SPECTRL-style product
baseline; the domains' learner on the corridor example and on MuJoCo's PointMaze),
hashes the weights and the
estimates, and compares the hashes computed here with those computed under Debian's
``qemu-user`` emulating other processors (an Intel Haswell: AVX2, no AVX-512; an AMD
EPYC Rome: another vendor, which MKL and OpenBLAS tell apart). Exit status 1 names what
differs; 2 when ``qemu-x86_64`` is missing.

    python .ci/emulated_cpu.py [--cpus Haswell EPYC-Rome]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def _digest(arrays: list[Any]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _state_digest(policy: Any) -> str:
    return _digest([v.detach().numpy() for _, v in sorted(policy.state_dict().items())])


def measure() -> dict[str, str]:
    """Every learner, briefly; a hash per learner (weights, and estimates where the
    learner estimates)."""
    import moprl  # noqa: F401  (pins the numerics before numpy and torch load)
    from moprl.baselines.product import train_product_policy
    from moprl.learning import domain, load_run
    from moprl.learning.config import PpoConfig
    from moprl.learning.ppo import train_policy
    from moprl.learning.train import train_run
    from moprl.subtasks import builtin_set
    from moprl.tasks import compile
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = [s for s in builtin_set("four-rooms/small", world) if s.name in ("start->d1", "d1->p")]
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for learner in ("batched", "numpy"):
            run_dir = Path(tmp) / learner
            train_run(world, subs, run_dir, steps=512, episodes=50, workers=1, seed=3,
                      config=PpoConfig(learner=learner))
            run = load_run(run_dir)
            weights = b"".join(p.read_bytes() for p in sorted(run_dir.rglob("*.safetensors")))
            stats = json.dumps({k: [v.success, v.cost] for k, v in run.statistics.items()})
            out[learner] = hashlib.sha256(weights + stats.encode()).hexdigest()[:16]
    out["sb3"] = _state_digest(train_policy(world, subs[0], 512, 0, PpoConfig(learner="sb3")))
    dfa = compile("F g", letters=world.letters)
    out["product"] = _state_digest(train_product_policy(world, dfa, 512, 0, "spectrl"))
    sys.path.insert(0, str(ROOT / "docs" / "examples"))
    import corridor  # type: ignore[import-not-found]

    env = corridor.Corridor()
    out["domain"] = _state_digest(domain.train_policy(env, env.subtasks[0], 256, 0,
                                                      PpoConfig()))
    try:  # MuJoCo's PointMaze (the robotics extra), if installed
        from moprl.domains.pointmaze import MAZES, PointMazeDomain

        maze = PointMazeDomain(MAZES["pointmaze-umaze"])
    except ImportError:
        return out
    out["pointmaze"] = _state_digest(domain.train_policy(maze, maze.subtasks[0], 256, 0,
                                                         PpoConfig()))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cpus", nargs="+", default=["Haswell", "EPYC-Rome"],
                        help="qemu CPU models to compare with this processor")
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.inner:
        print(json.dumps(measure()))
        return 0
    qemu = shutil.which("qemu-x86_64")
    if qemu is None:
        print("qemu-x86_64 not found (Debian: apt-get install qemu-user)", file=sys.stderr)
        return 2
    cmd = [sys.executable, str(Path(__file__).resolve()), "--inner"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("MOPRL_")}

    def run(prefix: list[str]) -> dict[str, str]:
        done = subprocess.run(prefix + cmd, env=env, capture_output=True, text=True,
                              check=False)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(prefix) or 'native'}: exit {done.returncode}\n"
                             f"{done.stderr[-3000:]}")
        result: dict[str, str] = json.loads(done.stdout.strip().splitlines()[-1])
        return result

    here = run([])
    print(f"this processor: {here}")
    failed = False
    for model in args.cpus:
        there = run([qemu, "-cpu", model])
        differ = sorted(k for k in here if here[k] != there.get(k))
        print(f"{model} (emulated): " + ("the same bits for every learner" if not differ
                                         else f"other bits for {', '.join(differ)}"))
        failed = failed or bool(differ)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
