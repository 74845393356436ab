"""Planning scalability: the thesis's Table 5.6 tests and a large generated world.

For each of the ten tests (1-5 four rooms, small subtasks; 6-10 nine rooms, 68
subtasks) with seeded synthetic statistics: our DFA size, our product size, the
thesis's product size (its construction, with Spot, when installed), build time
(compile + product) and search time (median of ``--runs``), BOA* and Martins side
by side, and the number of Pareto paths. Then a 10 x 10-room world (about 1,000
subtasks) with a 64-state task: BOA*, Martins and (with ``--textbook``) Martins
without heuristic, side by side, fronts checked equal.

Run: ``python benchmarks/planning_scalability.py [--runs 50] [--textbook]``.
Targets: each Table 5.6 test, build + search <= 10 ms median; the large one <= 1 s
with BOA*, Martins <= 2 s.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from moprl.planning import build_product, hlm_from_world, plan, task_automaton
from moprl.planning.pareto import boa_star, martins
from moprl.subtasks import generate
from moprl.tasks import parse
from moprl.world import load_world
from moprl.world.generate import rooms_grid

TESTS = [
    (1, "four-rooms", "F g", "7x18"),
    (2, "four-rooms", "F (p & F g)", "13x36"),
    (3, "four-rooms", "F (g & F (p & F (g & F start)))", "25x72"),
    (4, "four-rooms", "F g & F start & F p & F d1 & F d2", "143x422"),
    (5, "four-rooms", "F g & F start & F p & F d1 & F d2 & F d3 & F d4", "449x1282"),
    (6, "nine-rooms", "F g & F p & G !R5", "46x128"),
    (7, "nine-rooms", "F y & F c & F p & F g", "227x796"),
    (8, "nine-rooms", "F (g & F (p & F (g & F start))) | (F y & (F (g & F y & (F p & (F c & "
                      "(F g & (F p & F start)))))))", "276x1033"),
    (9, "nine-rooms", "F y & F c & F p & F g & F d3", "452x1596"),
    (10, "nine-rooms", "F y & F c & F p & F g & F d3 & F d7", "885x3118"),
]


def synthetic_hlm(world_name: str, seed: int = 0) -> object:
    world = load_world(world_name)
    subs = generate(world)
    rng = np.random.default_rng(seed)
    stats = {s.name: (float(rng.uniform(0.75, 1.0)), float(rng.uniform(4.0, 14.0)))
             for s in subs}
    return hlm_from_world(world, subs, stats)


def timed(fn: object, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def thesis_size(test: int, world_name: str, formula: str) -> str:
    try:
        from moprl.planning.thesis import (
            thesis_four_rooms_small,
            thesis_nine_rooms,
            thesis_product_size,
        )

        subs = (thesis_four_rooms_small() if world_name == "four-rooms"
                else thesis_nine_rooms(load_world("nine-rooms")))
        v, e = thesis_product_size(subs, "1,1", formula)
        return f"{v}x{e}"
    except ImportError:
        return "(no spot)"
    except Exception as exc:  # report, do not abort the benchmark
        return f"error: {exc}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50, help="repetitions per measurement")
    parser.add_argument("--textbook", action="store_true",
                        help="also run Martins without heuristic on the large world (seconds)")
    args = parser.parse_args()
    hlms = {name: synthetic_hlm(name) for name in ("four-rooms", "nine-rooms")}
    print("| test | DFA | our product | thesis construction | thesis reported | build ms | "
          "BOA* ms | Martins ms | paths | total ms (BOA*) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for test, world_name, formula, reported in TESTS:
        hlm = hlms[world_name]
        f = parse(formula)
        build = timed(lambda h=hlm, g=f: build_product(h, task_automaton(g, h)), args.runs)
        product = build_product(hlm, task_automaton(f, hlm))
        t_boa = timed(lambda p=product: boa_star(p), args.runs)
        t_mar = timed(lambda p=product: martins(p), args.runs)
        result = plan(hlm, f)
        other = plan(hlm, f, "martins")
        if [(round(p.cost, 9), round(p.success, 9)) for p in result.paths] != [
                (round(p.cost, 9), round(p.success, 9)) for p in other.paths]:
            raise SystemExit(f"test {test}: BOA* and Martins disagree")
        print(f"| {test} | {result.dfa.num_states} | {product.size} | "
              f"{thesis_size(test, world_name, formula)} | {reported} | {build * 1e3:.2f} | "
              f"{t_boa * 1e3:.2f} | {t_mar * 1e3:.2f} | {len(result.paths)} | "
              f"{(build + t_boa) * 1e3:.2f} |")

    world = rooms_grid(10, 10, goals={"a": (2, 3), "b": (7, 1), "c": (5, 5), "d": (9, 9),
                                      "e": (0, 8), "f": (8, 4)})
    subs = generate(world)
    rng = np.random.default_rng(0)
    stats = {s.name: (float(rng.uniform(0.7, 1.0)), float(rng.uniform(3.0, 12.0)))
             for s in subs}
    hlm = hlm_from_world(world, subs, stats)
    task = "F a & F b & F c & F d & F e & F f"
    runs = max(1, min(args.runs, 5))
    t_total = timed(lambda: plan(hlm, task), runs)
    result = plan(hlm, task)
    line = (f"\nlarge: {world.num_rooms} rooms, {len(subs)} subtasks, task {task!r}: DFA "
            f"{result.dfa.num_states} states, product {result.product.size}, build "
            f"{result.build_seconds * 1e3:.0f} ms, BOA* {result.search_seconds * 1e3:.0f} ms, "
            f"{len(result.paths)} Pareto paths, total median {t_total * 1e3:.0f} ms "
            f"(target <= 1000 ms)")
    print(line)
    product = result.product
    ref = [(s.cost, s.neglogp) for s in boa_star(product)]
    rows = [("BOA*", lambda: boa_star(product)), ("Martins", lambda: martins(product))]
    if args.textbook:
        rows.append(("Martins, no heuristic", lambda: martins(product, heuristic=False)))
    base = 0.0
    for name, fn in rows:
        t = timed(fn, 1 if "no heuristic" in name else runs)
        got = [(s.cost, s.neglogp) for s in fn()]
        same = len(got) == len(ref) and all(
            abs(x - y) <= 1e-9 * max(1.0, abs(y))
            for a, b in zip(got, ref, strict=False) for x, y in zip(a, b, strict=True))
        if not same:
            raise SystemExit(f"large: {name} disagrees with BOA*")
        base = base or t
        print(f"large, {name}: search {t * 1e3:.0f} ms ({t / base:.2f} x BOA*), "
              f"{len(got)} paths, same front")


if __name__ == "__main__":
    main()
