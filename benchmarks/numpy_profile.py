"""Where a group's training time goes with the numpy learner, and how far each part is
from what the machine allows.

Trains one group of subtasks (``moprl.learning.numpy_batched.train_stacked``, the
default learner's job in a worker) with a timer around each part: the forward passes
(the rollout's and the updates'), the backward pass, the Adam step, the loss and its
gradient, the environment steps and resets, the features. Timers, not a profiler: the
parts are a few numpy calls each, and the total is within a few percent of an untimed
run (printed beside it).

In the same run it measures two references for the parts that dominate:

* the machine's memory bandwidth on arrays of the stack's size (``np.add`` of two
  arrays into a third): the Adam step must read the gradient, both moments and the
  weights and write three of them back, so ``7 x 4 x K x P`` bytes over that
  bandwidth is the least it can take;
* OpenBLAS's rate on the forward pass's first product alone (``(K, B, F) @ (K, F,
  2H)``), which with the backward's ``x^T @ grad`` is most of the pass's arithmetic.

Run: ``python benchmarks/numpy_profile.py [--world nine-rooms] [--subtasks 17]
[--steps 10240]`` (one core; keep the machine otherwise quiet).
"""

from __future__ import annotations

# moprl first: importing it pins the numerics (moprl.numerics) before numpy loads
import moprl  # noqa: F401  isort: skip

import argparse
import collections
import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from moprl.learning import numpy_batched
from moprl.learning.config import PpoConfig
from moprl.subtasks import builtin_set
from moprl.subtasks.env import SubtaskBatch
from moprl.world import load_world

SETS = {"four-rooms": "four-rooms/small", "nine-rooms": "nine-rooms/all"}

#: (label, owner, attribute): the parts timed.
PARTS: tuple[tuple[str, Any, str], ...] = (
    ("forward (rollout and updates)", numpy_batched.NumpyStack, "forward"),
    ("backward", numpy_batched.NumpyStack, "backward"),
    ("Adam step (clipping included)", numpy_batched._Adam, "step"),
    ("loss and its gradient", numpy_batched, "ppo_loss_grad"),
    ("environment steps", SubtaskBatch, "step"),
    ("environment resets", SubtaskBatch, "reset"),
    ("features", numpy_batched, "crop_features"),
)


def timed(fn: Callable[..., Any], seconds: dict[str, float], calls: collections.Counter[str],
          label: str) -> Callable[..., Any]:
    """``fn`` with its wall time and calls added to ``seconds[label]`` / ``calls``."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - t0
            calls[label] += 1

    return run


def best_of(fn: Callable[[], Any], reps: int) -> float:
    """The fastest of ``reps`` calls of ``fn`` (seconds), after one warm-up call."""
    fn()
    out = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="nine-rooms", choices=sorted(SETS))
    ap.add_argument("--subtasks", type=int, default=17,
                    help="subtasks in the group (nine rooms' four groups have 17)")
    ap.add_argument("--steps", type=int, default=10240, help="training steps per subtask")
    args = ap.parse_args()
    world = load_world(args.world)
    subtasks = builtin_set(SETS[args.world], world)[:args.subtasks]
    k = len(subtasks)
    cfg = PpoConfig(learner="numpy")
    seeds = list(range(k))
    numpy_batched.train_stacked(world, subtasks, 256, seeds, cfg)  # warm-up
    t0 = time.perf_counter()
    numpy_batched.train_stacked(world, subtasks, args.steps, seeds, cfg)
    untimed = time.perf_counter() - t0

    seconds: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()
    saved = [(owner, name, getattr(owner, name)) for _, owner, name in PARTS]
    for label, owner, name in PARTS:
        setattr(owner, name, timed(getattr(owner, name), seconds, calls, label))
    try:
        t0 = time.perf_counter()
        model = numpy_batched.train_stacked(world, subtasks, args.steps, seeds, cfg)
        total = time.perf_counter() - t0
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)

    rollouts = -(-args.steps // (cfg.n_envs * cfg.n_steps))
    updates = rollouts * cfg.n_epochs * -(-(cfg.n_envs * cfg.n_steps) // cfg.batch_size)
    print(f"{args.world}, {k} subtasks x {args.steps:,} steps: {total:.2f} s timed, "
          f"{untimed:.2f} s untimed; {updates:,} updates of {cfg.batch_size} samples\n")
    print("| part | seconds | share | calls | ms a call |")
    print("|---|---:|---:|---:|---:|")
    for label, _, _ in PARTS:
        s = seconds[label]
        print(f"| {label} | {s:.2f} | {s / total:.0%} | {calls[label]:,} | "
              f"{s / max(1, calls[label]) * 1e3:.3f} |")
    rest = total - sum(seconds.values())
    print(f"| the rest (buffers, minibatch gathers, sampling) | {rest:.2f} | "
          f"{rest / total:.0%} | | |")

    # references, measured now
    p = model.flat.shape[1]
    a, b, c = (np.ones((k, p), np.float32) for _ in range(3))
    copy_s = best_of(lambda: np.add(a, b, out=c), 50)
    bandwidth = 3 * a.nbytes / copy_s
    adam_floor = 7 * a.nbytes / bandwidth
    adam_ms = seconds[PARTS[2][0]] / max(1, calls[PARTS[2][0]]) * 1e3
    rng = np.random.default_rng(0)
    x = rng.standard_normal((k, cfg.batch_size, model.n_features)).astype(np.float32)
    out = np.empty((k, cfg.batch_size, 2 * model.hidden[0]), np.float32)
    w0 = model.p["w0"]
    mm_s = best_of(lambda: np.matmul(x, w0, out=out), 50)
    flops = 2 * k * cfg.batch_size * model.n_features * 2 * model.hidden[0]
    print(f"\nmemory bandwidth on {k} x {p:,} float32 arrays: {bandwidth / 1e9:.1f} GB/s; "
          f"the Adam step's floor {adam_floor * 1e3:.2f} ms, measured {adam_ms:.2f} ms "
          f"({adam_ms / (adam_floor * 1e3):.1f} x the floor)")
    print(f"first layer's product {k} x ({cfg.batch_size} x {model.n_features}) @ "
          f"({model.n_features} x {2 * model.hidden[0]}): {mm_s * 1e3:.3f} ms, "
          f"{flops / mm_s / 1e9:.0f} GFLOP/s")


if __name__ == "__main__":
    main()
