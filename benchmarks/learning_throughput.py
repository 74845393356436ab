"""Learning throughput: the SB3 learner against the batched one, side by side.

1. PPO environment steps per second on one core (one process, one torch thread),
   the default hyper-parameters: (a) the SB3 learner on one subtask (d1->p), the
   reference; (b) the batched learner (:mod:`moprl.learning.batched`) training
   ``--group`` four-room subtasks at once, counted over all of them.
2. The environments alone: SB3's ``DummyVecEnv`` over the Gymnasium
   :class:`moprl.subtasks.env.SubtaskEnv` against our :class:`SubtaskVecEnv`.
3. End to end: ``moprl train four-rooms --subtasks small`` (20 x 5,000 steps, 600
   evaluation episodes each, all cores) with each learner, and with ``--nine``
   ``moprl train nine-rooms --subtasks nine-rooms/all`` (68 x 40,000 steps) with the
   batched learner (``--nine-sb3`` adds the SB3 learner: about 25 minutes).

Run: ``python benchmarks/learning_throughput.py [--steps 5120] [--nine] [--skip-train]``.
Targets (the throughput issue): >= 5x the SB3 learner's steps/s per core; four-room
set <= 10 s, nine-room set <= 5 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

from stable_baselines3.common.vec_env import DummyVecEnv

from moprl.learning.config import PpoConfig
from moprl.learning.vecenv import SubtaskVecEnv
from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskEnv
from moprl.world import load_world


def raw_steps_per_second(env: object, seconds: float = 2.0) -> float:
    """VecEnv steps/s with random actions (no policy, no learning)."""
    import numpy as np

    env.reset()  # type: ignore[attr-defined]
    n = env.num_envs  # type: ignore[attr-defined]
    acts = np.random.default_rng(0).integers(0, 4, (256, n))
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in acts:
            env.step(a)  # type: ignore[attr-defined]
        steps += 256 * n
    return steps / (time.perf_counter() - t0)


def batched_steps_per_second(world: object, steps: int, group: int) -> float:
    """Environment steps/s of the batched learner over ``group`` subtasks."""
    from moprl.learning.batched import train_batched

    subs = generate(world)[:group]  # type: ignore[arg-type]
    cfg = PpoConfig(learner="batched")
    t0 = time.perf_counter()
    train_batched(world, subs, steps, list(range(len(subs))), cfg)  # type: ignore[arg-type]
    rollouts = -(-steps // (cfg.n_envs * cfg.n_steps))
    return len(subs) * rollouts * cfg.n_envs * cfg.n_steps / (time.perf_counter() - t0)


def sb3_steps_per_second(world: object, sub: object, steps: int) -> float:
    """Environment steps/s of the default SB3 learner on one subtask."""
    from moprl.learning.ppo import train_policy

    cfg = PpoConfig()
    t0 = time.perf_counter()
    train_policy(world, sub, steps, 0, cfg)  # type: ignore[arg-type]
    rollouts = -(-steps // (cfg.n_envs * cfg.n_steps))
    return rollouts * cfg.n_envs * cfg.n_steps / (time.perf_counter() - t0)


def train_wall(world: str, subtasks: str, learner: str) -> tuple[float, list[float]]:
    """Wall time of one `moprl train` and its estimated successes."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "moprl.cli", "train", world,
                               "--subtasks", subtasks, "--out", f"{tmp}/run", "--json",
                               "--learner", learner, "--no-optimum"],
                              capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
    doc = json.loads(proc.stdout)
    return wall, [v["success"] for v in doc["statistics"].values()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5120, help="PPO steps per subtask")
    parser.add_argument("--group", type=int, default=10, help="subtasks per batched model")
    parser.add_argument("--skip-train", action="store_true", help="skip the `moprl train` runs")
    parser.add_argument("--nine", action="store_true", help="also train the nine-room set")
    parser.add_argument("--nine-sb3", action="store_true",
                        help="and the nine-room set with the SB3 learner (slow)")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    world = load_world("four-rooms")
    sub = next(s for s in generate(world) if s.name == "d1->p")
    cfg = PpoConfig()
    sb3 = sb3_steps_per_second(world, sub, args.steps)
    batched = batched_steps_per_second(world, args.steps, args.group)
    print("| learner, one core | env steps/s | x SB3 learner |")
    print("|---|---:|---:|")
    print(f"| SB3 PPO, one subtask (reference) | {sb3:,.0f} | 1.00 |")
    print(f"| batched PPO, {args.group} subtasks in one model | {batched:,.0f} | "
          f"{batched / sb3:.2f} |")
    raw_ours = raw_steps_per_second(SubtaskVecEnv(world, sub, cfg.n_envs, seed=0))
    raw_ref = raw_steps_per_second(
        DummyVecEnv([lambda: SubtaskEnv(world, sub) for _ in range(cfg.n_envs)]))
    print("\n| environments only, 16 episodes, random actions | steps/s | ratio |")
    print("|---|---:|---:|")
    print(f"| SB3 DummyVecEnv over SubtaskEnv (reference) | {raw_ref:,.0f} | 1.00 |")
    print(f"| moprl SubtaskVecEnv | {raw_ours:,.0f} | {raw_ours / raw_ref:.2f} |")
    if args.skip_train:
        return
    runs = [("four-rooms", "small", "sb3"), ("four-rooms", "small", "batched")]
    if args.nine:
        runs.append(("nine-rooms", "nine-rooms/all", "batched"))
    if args.nine_sb3:
        runs.append(("nine-rooms", "nine-rooms/all", "sb3"))
    print("\n| `moprl train`, all cores | learner | wall s | mean success | worst |")
    print("|---|---|---:|---:|---:|")
    for w, s, learner in runs:
        wall, succ = train_wall(w, s, learner)
        print(f"| {w} {s} | {learner} | {wall:.1f} | {sum(succ) / len(succ):.3f} | "
              f"{min(succ):.3f} |")


if __name__ == "__main__":
    main()
