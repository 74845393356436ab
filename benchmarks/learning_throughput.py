"""Learning throughput: our batched VecEnv vs SB3's DummyVecEnv, and a full training run.

1. PPO environment steps per second on one subtask with the same hyper-parameters,
   (a) on :class:`moprl.learning.vecenv.SubtaskVecEnv` (one numpy step for all
   episodes) and (b) on SB3's ``DummyVecEnv`` over the Gymnasium
   :class:`moprl.subtasks.env.SubtaskEnv` (a Python loop over episodes).
2. Wall time of ``moprl train four-rooms --subtasks small`` at the thesis's budget
   (5,000 steps per subtask, 600 evaluation episodes each), all cores, and the mean
   estimated success of the 20 subtasks.

Run: ``python benchmarks/learning_throughput.py [--steps 20000] [--skip-train]``.
Target: the training run <= 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from moprl.learning.ppo import OneHotCrop, PpoConfig
from moprl.learning.vecenv import SubtaskVecEnv
from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskEnv
from moprl.world import load_world


def ppo_steps_per_second(env: object, steps: int, cfg: PpoConfig) -> float:
    model = PPO("MlpPolicy", env, n_steps=cfg.n_steps, batch_size=cfg.batch_size,  # type: ignore[arg-type]
                n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                seed=0, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(cfg.net_arch),
                               "features_extractor_class": OneHotCrop,
                               "features_extractor_kwargs": {"radius": cfg.window}})
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - t0)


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="PPO steps per measurement")
    parser.add_argument("--skip-train", action="store_true", help="skip the full training run")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    world = load_world("four-rooms")
    sub = next(s for s in generate(world) if s.name == "d1->p")
    cfg = PpoConfig()
    ours = ppo_steps_per_second(SubtaskVecEnv(world, sub, cfg.n_envs, seed=0), args.steps, cfg)
    dummy = DummyVecEnv([lambda: SubtaskEnv(world, sub) for _ in range(cfg.n_envs)])
    ref = ppo_steps_per_second(dummy, args.steps, cfg)
    raw_ours = raw_steps_per_second(SubtaskVecEnv(world, sub, cfg.n_envs, seed=0))
    raw_ref = raw_steps_per_second(
        DummyVecEnv([lambda: SubtaskEnv(world, sub) for _ in range(cfg.n_envs)]))
    print("| subtask d1->p, 16 envs | env steps/s | ratio |")
    print("|---|---:|---:|")
    print(f"| PPO, SB3 DummyVecEnv over SubtaskEnv (reference) | {ref:,.0f} | 1.00 |")
    print(f"| PPO, moprl SubtaskVecEnv (batched core) | {ours:,.0f} | {ours / ref:.2f} |")
    print(f"| random actions, DummyVecEnv (reference) | {raw_ref:,.0f} | 1.00 |")
    print(f"| random actions, SubtaskVecEnv | {raw_ours:,.0f} | {raw_ours / raw_ref:.2f} |")
    if args.skip_train:
        return
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "moprl.cli", "train", "four-rooms",
                               "--subtasks", "small", "--out", f"{tmp}/run", "--json"],
                              capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
    doc = json.loads(proc.stdout)
    succ = [v["success"] for v in doc["statistics"].values()]
    print(f"\nmoprl train four-rooms --subtasks small (5,000 steps x 20, 600 episodes each): "
          f"{wall:.1f} s wall (target <= 60 s); mean estimated success "
          f"{sum(succ) / len(succ):.3f}, min {min(succ):.3f}, max {max(succ):.3f}")


if __name__ == "__main__":
    main()
