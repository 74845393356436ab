"""Learning quality: learned subtask success against the exact optimum, over seeds.

For every subtask of a set and every seed, train exactly as ``moprl train`` does
(same per-subtask seed, budget, greedy/sampled choice on held-apart episodes,
600 estimation episodes) and report per subtask the mean and worst estimated
success over the seeds, the number of collapsed runs (success < 0.5) and the
exact optimum within the estimation cap (:mod:`moprl.subtasks.optimal`), then per
seed the mean and worst subtask, and the wall time. Both learner presets can be
compared (``--preset default thesis``), one after the other in the same run.

Run: ``python benchmarks/learning_quality.py [--world nine-rooms] [--seeds 0,1,2,3,4]
[--preset default thesis] [--steps N] [--workers 2]``. It is a benchmark, not a test.

``--target 0.99 0.995`` compares training to a target (``moprl train --target``) with
the fixed budget, side by side in one run: the fixed budget without and with the risk
shield, each target with the shield on as ``moprl train`` sets it (``--shield both``:
each also without; ``--shield on``: only with it). Per seed and setting: the training
steps spent (all subtasks, and per subtask), the mean and worst subtask estimate, the
subtasks that stopped at their cap, the training wall time, and the measured success of
each task's safest Pareto path (600 controller episodes, the conditioned model).
"""

from __future__ import annotations

# moprl first: importing it pins the numerics (moprl.numerics) before numpy and torch load
import moprl  # noqa: F401  isort: skip

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from moprl.defaults import PICK_EPISODES
from moprl.learning.train import default_steps, subtask_seed
from moprl.subtasks import builtin_set
from moprl.subtasks.optimal import TooLargeError, optimum
from moprl.world import load_world

SETS = {"four-rooms": "four-rooms/small", "nine-rooms": "nine-rooms/all"}


def _job(args: tuple[str, str, str, int, int, str]) -> tuple[str, int, float, bool]:
    world_name, set_name, name, seed, steps, preset = args
    import torch

    from moprl.learning.config import PpoConfig
    from moprl.learning.ppo import estimate, pick_mode, train_policy

    torch.set_num_threads(1)
    world = load_world(world_name)
    sub = next(s for s in builtin_set(set_name, world) if s.name == name)
    cfg = PpoConfig.preset(preset)
    sd = subtask_seed(seed, name)
    policy = train_policy(world, sub, steps, sd, cfg)
    greedy = cfg.pick_mode and pick_mode(policy, world, sub, PICK_EPISODES, sd + 2,
                                         cfg.max_steps)
    st = estimate(policy, world, sub, 600, sd + 1, max_steps=cfg.max_steps, deterministic=greedy)
    return name, seed, st.success, greedy


def _batched(world_name: str, set_name: str, seeds: list[int], steps: int, preset: str,
             workers: int, learner: str = "numpy") -> list[list[float]]:
    """Each seed as `moprl train --learner LEARNER` does it (into a scratch run; the
    numpy or the torch batched learner)."""
    import tempfile
    from dataclasses import replace

    from moprl.learning.config import PpoConfig
    from moprl.learning.train import train_run

    world = load_world(world_name)
    subs = builtin_set(set_name, world)
    cfg = replace(PpoConfig.preset(preset), learner=learner)
    rows = []
    for sd in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            summary = train_run(world, subs, f"{tmp}/run", steps, 600, workers, seed=sd,
                                config=cfg)
        rows.append([summary.statistics[s.name].success for s in subs])
    return rows


def run(world_name: str, seeds: list[int], steps: int, preset: str, workers: int,
        learner: str = "sb3") -> dict[str, Any]:
    world = load_world(world_name)
    set_name = SETS[world_name]
    subs = builtin_set(set_name, world)
    names = [s.name for s in subs]
    t0 = time.perf_counter()
    if learner in ("batched", "numpy"):
        table = np.array(_batched(world_name, set_name, seeds, steps, preset, workers,
                                  learner))
    else:
        jobs = [(world_name, set_name, n, sd, steps, preset) for sd in seeds for n in names]
        with ProcessPoolExecutor(workers) as ex:
            results = list(ex.map(_job, jobs))
        table = np.array([r[2] for r in results]).reshape(len(seeds), len(names))
    seconds = time.perf_counter() - t0
    optima: dict[str, float | None] = {}
    for s in subs:
        try:
            optima[s.name] = optimum(world, s, 100).success
        except TooLargeError:
            optima[s.name] = None
    return {"world": world_name, "preset": preset, "learner": learner, "steps": steps,
            "seeds": seeds,
            "seconds": round(seconds, 1), "names": names, "success": table.tolist(),
            "optimum": optima}


def report(res: dict[str, Any]) -> None:
    table = np.array(res["success"])
    names, seeds = res["names"], res["seeds"]
    print(f"\n## {res['world']}, preset {res['preset']}, learner {res.get('learner', 'sb3')}, "
          f"{res['steps']} steps per subtask, "
          f"seeds {','.join(map(str, seeds))}: {res['seconds']:.0f} s on the machine\n")
    print("| subtask | mean | worst | collapsed (< 0.5) | optimum |")
    print("|---|---:|---:|---:|---:|")
    for j, n in enumerate(names):
        opt = res["optimum"][n]
        print(f"| {n} | {table[:, j].mean():.3f} | {table[:, j].min():.3f} | "
              f"{int((table[:, j] < 0.5).sum())} | {'-' if opt is None else f'{opt:.3f}'} |")
    print("\n| seed | mean subtask | worst subtask |")
    print("|---:|---:|---:|")
    for i, sd in enumerate(seeds):
        print(f"| {sd} | {table[i].mean():.3f} | {table[i].min():.3f} |")
    print(f"\nall runs: mean {table.mean():.3f}, worst {table.min():.3f}, "
          f"collapsed {int((table < 0.5).sum())} of {table.size}")


def target_run(world_name: str, seeds: list[int], steps: int,
               settings: list[tuple[float | None, bool | None]],
               workers: int) -> list[dict[str, Any]]:
    """Train each seed in each setting, ``(target or None for the fixed budget, shield
    or None for the default)`` (scratch runs, the settings resolved as ``moprl train``
    resolves them), then simulate every task's safest path."""
    import tempfile

    from moprl.defaults import FOUR_ROOM_TASKS, NINE_ROOM_TASKS
    from moprl.learning import load_manifest, load_run
    from moprl.learning.config import PpoConfig
    from moprl.learning.train import train
    from moprl.pipeline import evaluate, plan_task, run_model

    world = load_world(world_name)
    subs = builtin_set(SETS[world_name], world)
    tasks = FOUR_ROOM_TASKS if world_name == "four-rooms" else NINE_ROOM_TASKS
    rows = []
    for sd in seeds:
        for target, shield in settings:
            given: dict[str, Any] = {} if target is None else {"target": target}
            if shield is not None:
                given["shield"] = shield
            cfg = PpoConfig.resolve(overrides=given)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                res = train(world, subs, f"{tmp}/run", steps=steps, episodes=600,
                            workers=workers, seed=sd, config=cfg)
                seconds = time.perf_counter() - t0
                training = load_manifest(f"{tmp}/run").training or {}
                spent = ([int(r["steps"]) for r in training.values()] if target is not None
                         else [steps] * len(subs))
                run = load_run(f"{tmp}/run")
                model = run_model(run)
                measured = {}
                for task in tasks:
                    plan = plan_task(run, task, model)
                    ev = evaluate(run, plan, pick="safest", episodes=600, seed=0)
                    measured[task] = ev.report.measured.success
            succ = [st.success for st in res.summary.statistics.values()]
            rows.append({"seed": sd, "target": target, "shield": cfg.shield,
                         "steps": sum(spent),
                         "max_steps": max(spent), "mean": float(np.mean(succ)),
                         "worst": float(np.min(succ)),
                         "capped": sum(1 for r in training.values() if r["stopped"] == "cap"),
                         "seconds": round(seconds, 1), "tasks": measured})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def target_report(rows: list[dict[str, Any]], steps: int, n_subtasks: int) -> None:
    thesis = steps * n_subtasks
    print("\n| seed | target | shield | steps (x thesis) | most per subtask | mean | worst | "
          "at cap | train s | tasks (safest path, measured) |")
    print("|---:|---|---|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        tasks = " / ".join(f"{v:.3f}" for v in r["tasks"].values())
        print(f"| {r['seed']} | {r['target'] or 'fixed'} | {'on' if r['shield'] else 'off'} "
              f"| {r['steps']:,} "
              f"({r['steps'] / thesis:.1f}x) | {r['max_steps']:,} | {r['mean']:.4f} | "
              f"{r['worst']:.4f} | {r['capped']} | {r['seconds']:.0f} | {tasks} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", choices=sorted(SETS), default="four-rooms")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--steps", type=int, help="per subtask (default: the thesis's budget)")
    ap.add_argument("--preset", nargs="+", default=["default"], choices=["default", "thesis"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--learner", choices=["sb3", "batched", "numpy"], default="numpy",
                    help="the default's numpy learner, 0.2's torch one (batched) or SB3's")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    ap.add_argument("--target", type=float, nargs="+", metavar="P",
                    help="compare training to these targets with the fixed budget")
    ap.add_argument("--shield", choices=["auto", "both", "on"], default="auto",
                    help="with --target: the fixed budget without and with the risk shield "
                         "and each target as moprl train sets it (auto: the shield on); "
                         "both: each target also without the shield; on: every setting "
                         "with the shield only")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    steps = args.steps or default_steps(load_world(args.world))
    if args.target:
        settings: list[tuple[float | None, bool | None]] = [(None, True)]
        if args.shield != "on":
            settings.insert(0, (None, False))
        for t in args.target:
            settings += [(t, False), (t, True)] if args.shield == "both" else [(t, None)]
        rows = target_run(args.world, seeds, steps, settings, args.workers)
        target_report(rows, steps, len(builtin_set(SETS[args.world], load_world(args.world))))
        if args.json:
            with open(args.json, "w", encoding="utf-8") as fh:
                json.dump(rows, fh, indent=1)
        return
    out = [run(args.world, seeds, steps, p, args.workers, args.learner) for p in args.preset]
    for res in out:
        report(res)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
