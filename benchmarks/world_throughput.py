"""World-core throughput, side by side with Minigrid in one run.

Measures environment steps per second (random actions, episodes reset on
collision/truncation) of:

- moprl's batched core (:class:`moprl.world.WorldBatch`) with N = 1, 64, 256,
- moprl's single Gymnasium env (``moprl/FourRooms-v0``),
- Gymnasium's vector envs of 64 worlds: ``gymnasium.make_vec(..., vectorization_mode=
  "vector_entrypoint")`` (moprl's :class:`~moprl.world.vector.GridWorldVectorEnv` over
  ``WorldBatch``) against ``"sync"`` (64 single envs in a ``SyncVectorEnv``), autoreset,
- Minigrid's ``MiniGrid-Dynamic-Obstacles-16x16-v0`` (reference; ``pip install minigrid``).

Run: ``python benchmarks/world_throughput.py [--seconds 2]``. Targets:
batched N=64 >= 100x Minigrid, single env >= 10x.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from moprl.world import WorldBatch, load_world
from moprl.world.env import GridWorldEnv


def bench_batch(n: int, seconds: float) -> float:
    world = load_world("four-rooms")
    batch = WorldBatch(world, n, seed=0)
    batch.reset()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, (1024, n))
    steps, t0 = 0, time.perf_counter()
    i = 0
    while time.perf_counter() - t0 < seconds:
        for _ in range(64):
            collided = batch.step(actions[i % 1024])
            done = collided | (batch.steps >= 100)
            if done.any():
                batch.reset(indices=done)
            i += 1
        steps += 64 * n
    return steps / (time.perf_counter() - t0)


def bench_gym(make: object, seconds: float) -> float:
    env = make()  # type: ignore[operator]
    env.reset(seed=0)
    # actions drawn in advance for both (Minigrid: 0 left, 1 right, 2 forward)
    actions = np.random.default_rng(0).integers(0, 3 if minigrid_env(env) else 4, 4096).tolist()
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for i in range(256):
            _, _, term, trunc, _ = env.step(actions[(steps + i) % 4096])
            if term or trunc:
                env.reset()
        steps += 256
    return steps / (time.perf_counter() - t0)


def bench_vector(mode: str, n: int, seconds: float) -> float:
    import gymnasium as gym

    import moprl  # noqa: F401  (registers the ids)

    env = gym.make_vec("moprl/FourRooms-Goal-v0", num_envs=n, vectorization_mode=mode,
                       max_steps=100)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 4, (256, n))
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for i in range(32):
            env.step(actions[(steps // n + i) % 256])
        steps += 32 * n
    return steps / (time.perf_counter() - t0)


def minigrid_env(env: object) -> bool:
    return "minigrid" in type(getattr(env, "unwrapped", env)).__module__


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    args = parser.parse_args()
    rows: list[tuple[str, float]] = []
    try:
        import gymnasium as gym
        import minigrid  # noqa: F401

        ref = bench_gym(lambda: gym.make("MiniGrid-Dynamic-Obstacles-16x16-v0"), args.seconds)
        rows.append(("Minigrid Dynamic-Obstacles-16x16 (reference)", ref))
    except ImportError:
        ref = float("nan")
        print("minigrid not installed: pip install minigrid (ratios shown as nan)")
    rows.append(("moprl GridWorldEnv four-rooms (single)",
                 bench_gym(lambda: GridWorldEnv("four-rooms", max_steps=100), args.seconds)))
    for n in (1, 64, 256):
        rows.append((f"moprl WorldBatch four-rooms N={n}", bench_batch(n, args.seconds)))
    for mode in ("sync", "vector_entry_point"):
        rows.append((f"gym.make_vec {mode} N=64", bench_vector(mode, 64, args.seconds)))
    print(f"| {'environment':<46} | {'steps/s':>12} | {'x Minigrid':>10} |")
    print(f"|{'-' * 48}|{'-' * 14}|{'-' * 12}|")
    for name, sps in rows:
        print(f"| {name:<46} | {sps:>12,.0f} | {sps / ref:>10.1f} |")


if __name__ == "__main__":
    main()
