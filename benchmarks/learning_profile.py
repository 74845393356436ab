"""Where one subtask's PPO training time goes (cProfile, one core).

Trains one subtask with the default learner under cProfile and splits the time by
the functions that own it: the rollout's policy calls, the environment's steps,
GAE, and in the optimisation phase the forward pass (features, MLPs), backward,
Adam and gradient clipping; callbacks are our progress reporter. The shares are
what matters (cProfile itself slows everything by about 1.5 x); the wall time
without the profiler is printed too.

Run: ``python benchmarks/learning_profile.py [--subtask d1->p] [--steps 5120]``.
"""

from __future__ import annotations

# moprl first: importing it pins the numerics (moprl.numerics) before numpy and torch load
import moprl  # noqa: F401  isort: skip

import argparse
import cProfile
import pstats
import time

import torch

from moprl.learning.config import PpoConfig
from moprl.learning.ppo import train_policy
from moprl.subtasks import builtin_set
from moprl.world import load_world

#: (label, module path suffix, function name): the cumulative time of that function.
PARTS = (
    ("rollout in all (collect_rollouts)", "stable_baselines3/common/on_policy_algorithm.py",
     "collect_rollouts"),
    ("rollout: environment steps", "stable_baselines3/common/vec_env/base_vec_env.py", "step"),
    ("rollout: GAE", "stable_baselines3/common/buffers.py", "compute_returns_and_advantage"),
    ("update in all (PPO.train)", "stable_baselines3/ppo/ppo.py", "train"),
    ("update: forward (evaluate_actions)", "stable_baselines3/common/policies.py",
     "evaluate_actions"),
    ("update: backward", "torch/_tensor.py", "backward"),
    ("update: Adam step", "torch/optim/adam.py", "step"),
    ("update: gradient clipping", "torch/nn/utils/clip_grad.py", "clip_grad_norm_"),
    ("features (OneHotCrop, rollout and update)", "moprl/learning/ppo.py", "OneHotCrop"),
    ("callbacks", "moprl/learning/ppo.py", "_on_rollout_end"),
)


def _cumulative(stats: dict[tuple[str, int, str], tuple[int, int, float, float, object]],
                path: str, func: str) -> float:
    """Cumulative seconds of ``func`` in a file ending with ``path`` (a class name
    stands for that class's ``forward``)."""
    line = None
    if func == "OneHotCrop":
        from moprl.learning.ppo import OneHotCrop

        func, line = "forward", OneHotCrop.forward.__code__.co_firstlineno
    return sum(v[3] for (f, ln, name), v in stats.items()
               if name == func and f.replace("\\", "/").endswith(path)
               and (line is None or ln == line))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subtask", default="d1->p")
    ap.add_argument("--steps", type=int, default=5120)
    args = ap.parse_args()
    torch.set_num_threads(1)
    world = load_world("four-rooms")
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == args.subtask)
    cfg = PpoConfig()
    train_policy(world, sub, 512, 0, cfg)  # warm-up (imports, first allocations)
    t0 = time.perf_counter()
    train_policy(world, sub, args.steps, 0, cfg)
    wall = time.perf_counter() - t0
    prof = cProfile.Profile()
    prof.enable()
    train_policy(world, sub, args.steps, 0, cfg)
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = _cumulative(stats, "moprl/learning/ppo.py", "train_policy")
    print(f"subtask {args.subtask}, {args.steps} steps: {wall:.2f} s without the profiler "
          f"({args.steps / wall:,.0f} env steps/s); profiled total {total:.2f} s\n")
    print("| part | seconds (profiled) | share |")
    print("|---|---:|---:|")
    for label, path, func in PARTS:
        secs = _cumulative(stats, path, func)
        print(f"| {label} | {secs:.2f} | {secs / total:.0%} |")


if __name__ == "__main__":
    main()
