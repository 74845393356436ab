"""PointMaze steps per second: Gymnasium-Robotics' environment against moprl's batch.

    python benchmarks/pointmaze_throughput.py [--steps 20000] [--balls 600]

The reference is ``gymnasium.make("PointMaze_Large-v3")`` stepped one step at a time
(what a user of the environment runs); moprl's is
:class:`moprl.domains.pointmaze.PointMazeEpisodes` with ``--balls`` balls stepped
together, the same random forces, the same model (the batch's has the contact
solver's warm start off: bit for bit the environment on that model, within 1e-8 of
the shipped one: tests/domains/test_pointmaze.py). Prints both rates and their ratio, one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="ball-steps per side")
    p.add_argument("--balls", type=int, default=600, help="balls in moprl's batch")
    args = p.parse_args()
    import gymnasium as gym

    from moprl.domains.pointmaze import MAZES, PointMazeDomain, require_robotics

    require_robotics()
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    rng = np.random.default_rng(0)
    env = gym.make("PointMaze_Large-v3", continuing_task=False)
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(args.steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
        if term or trunc:
            env.reset()
    ref = args.steps / (time.perf_counter() - t)
    domain = PointMazeDomain(MAZES["pointmaze-large"])
    eps = domain.episodes(args.balls, 0)
    eps.reset()
    active = np.ones(args.balls, dtype=bool)
    rounds = max(1, args.steps // args.balls)
    t = time.perf_counter()
    for _ in range(rounds):
        eps.step(rng.uniform(-1, 1, (args.balls, 2)), active)
    ours = rounds * args.balls / (time.perf_counter() - t)
    print(f"gymnasium env: {ref:,.0f} steps/s; moprl batch of {args.balls}: {ours:,.0f} "
          f"ball-steps/s; ratio {ours / ref:.1f}x")


if __name__ == "__main__":
    main()
