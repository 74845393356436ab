"""Mutation check: does the fast test suite catch deliberate bugs?

Each mutant is one plausible bug in a core module (a flipped comparison, a dropped
rule, a swapped order). The script copies ``src/`` and ``tests/`` to a temporary
directory, applies one mutant at a time there (the working tree is never touched),
runs the tests that cover that module (``-x``, per-test timeout) and counts the
mutant as *caught* when they fail. A mutant whose text no longer occurs in the code
is reported as stale (update the list when the code changes).

Run: ``python benchmarks/mutation_check.py [--only SUBSTRING] [--json FILE]``
(about 6 minutes of test time on 2 cores). The score is kept in the README's test section.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutant:
    """One deliberate bug: replace ``old`` by ``new`` in ``path`` (exactly once)."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


P = "src/moprl/"
MUTANTS = (
    Mutant("pareto: ties are not dominance", P + "planning/pareto.py",
           "    return a <= b + REL_TOL * max(abs(a), abs(b))", "    return a < b",
           ("tests/planning/test_pareto.py",)),
    Mutant("BOA*: labels pruned by the wrong objective", P + "planning/pareto.py",
           "            if mt != math.inf and ng2 >= mt - tol * max(ng2, mt):",
           "            if mt != math.inf and g1 + cost[e] >= mt:",
           ("tests/planning/test_pareto.py",)),
    Mutant("Martins: dominance check inverted", P + "planning/pareto.py",
           "            if j and not below(nw, ws[j - 1]):",
           "            if j and below(nw, ws[j - 1]):",
           ("tests/planning/test_pareto.py",)),
    Mutant("Martins: dominated labels kept", P + "planning/pareto.py",
           "                alive[tid[m]] = False\n", "                pass\n",
           ("tests/planning/test_pareto.py",)),
    Mutant("product: weakened rule (only immediate violations refused)",
           P + "planning/product.py",
           "ok = np.all((succ == q_all[:, None]) | dfa.accepting[succ], axis=1)",
           "ok = np.all(~dfa.rejecting[succ], axis=1)",
           ("tests/planning",)),
    Mutant("DFA: acceptance with any weak obligation", P + "tasks/automaton.py",
           "    return any(all(not (o & 1) for o in clause) for clause in state)",
           "    return any(any(not (o & 1) for o in clause) for clause in state)",
           ("tests/tasks",)),
    Mutant("DFA: weak next read as strong", P + "tasks/automaton.py",
           '        elif k == "Xw":\n            out = frozenset({frozenset({2 * kids[0]})})',
           '        elif k == "Xw":\n            out = frozenset({frozenset({2 * kids[0] + 1})})',
           ("tests/tasks",)),
    Mutant("parser: right-associative operators grouped to the left", P + "tasks/syntax.py",
           "if top > level or (top == level and not right):", "if top >= level:",
           ("tests/tasks",)),
    Mutant("core: the agent moves before the obstacles", P + "world/core.py",
           "        self.move_obstacles(active)\n        return self.move_agents(acts, active)",
           "        collided = self.move_agents(acts, active)\n"
           "        self.move_obstacles(active)\n        return collided",
           ("tests/world",)),
    Mutant("controller: leaving the area not detected", P + "control/controller.py",
           "        in_area = inside[cur, core.agent]", "        in_area = live | True",
           ("tests/control",)),
    Mutant("controller: subtask cap one step late", P + "control/controller.py",
           "(stage_steps >= caps[np.minimum(stage, last)])",
           "(stage_steps > caps[np.minimum(stage, last)])", ("tests/control",)),
    Mutant("Hoeffding: one-sided delta", P + "guarantees/bounds.py",
           "    return min(1.0, 2.0 * math.exp(-2.0 * n * eps * eps / (width * width)))",
           "    return min(1.0, math.exp(-2.0 * n * eps * eps / (width * width)))",
           ("tests/guarantees",)),
    Mutant("Clopper-Pearson: one-sided alpha", P + "guarantees/bounds.py",
           "float(beta.ppf(alpha / 2, k, n - k + 1))", "float(beta.ppf(alpha, k, n - k + 1))",
           ("tests/guarantees",)),
    Mutant("cost bound: k raised once too often", P + "control/report.py",
           "    b = float(k * a)", "    b = float((k + 1) * a)", ("tests/guarantees",)),
    Mutant("rewards: leaving the area rewarded like the goal", P + "subtasks/env.py",
           "        reward[left] = rw.leave", "        reward[left] = rw.goal",
           ("tests/subtasks",)),
    Mutant("rewards: failures shaped after all", P + "subtasks/env.py",
           "                shaped[collided | left] = 0.0",
           "                shaped[collided] = 0.0",
           ("tests/subtasks",)),
    Mutant("subtasks: excluded cells still letters before completion", P + "subtasks/spec.py",
           "if not world.is_wall((x, y)) and (x, y) not in self.exclude]",
           "if not world.is_wall((x, y))]", ("tests/subtasks",)),
    Mutant("subtasks: excluded cells still inside the area", P + "subtasks/env.py",
           "    for cell in avoid | subtask.exclude:", "    for cell in avoid:",
           ("tests/subtasks", "tests/control")),
    Mutant("subtasks: clashing labels not told apart by coordinates", P + "subtasks/spec.py",
           '                          else [base, coords, f"{coords}@{room}"])',
           "                          else [base])", ("tests/subtasks",)),
    Mutant("HLM: never-completed subtasks kept", P + "planning/hlm.py",
           "        if p == 0:\n            continue", "        if p < 0:\n            continue",
           ("tests/planning", "tests/learning/test_train.py")),
    Mutant("simulation chunks: all seeded alike", P + "control/controller.py",
           "    if k == 0:\n        return seed", "    if k >= 0:\n        return seed",
           ("tests/control",)),
    Mutant("run lock: shared instead of exclusive", P + "learning/store.py",
           "fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)",
           "fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)", ("tests/learning/test_train.py",)),
    Mutant("manifest: no backup copy", P + "learning/store.py",
           "    atomic_write_text(Path(run) / BACKUP, text)", "    pass",
           ("tests/learning/test_train.py",)),
    Mutant("workers: parent death ignored", P + "learning/train.py",
           "                time.sleep(PARENT_CHECK_SECONDS)\n        os._exit(1)",
           "                time.sleep(PARENT_CHECK_SECONDS)\n        return",
           ("tests/learning/test_train.py",)),
    Mutant("optimum: ties broken toward more steps", P + "subtasks/optimal.py",
           "TIE_TOLERANCE = 1e-9", "TIE_TOLERANCE = -1.0", ("tests/subtasks/test_optimal.py",)),
    # --- reliability, round two (issue 24): learner arithmetic, bounds at their edges,
    # the cost bound, the monitor, outputs, the lock, distrusted files, searches
    Mutant("GAE: episode boundary read one step early", P + "learning/batched.py",
           "nonterminal = 1.0 - (last_dones if step == t - 1 else starts[step + 1])",
           "nonterminal = 1.0 - (last_dones if step == t - 1 else starts[step])",
           ("tests/learning/test_batched.py",)),
    Mutant("GAE: lambda dropped", P + "learning/batched.py",
           "        gae = delta + gamma * lam * nonterminal * gae",
           "        gae = delta + gamma * nonterminal * gae", ("tests/learning/test_batched.py",)),
    Mutant("Clopper-Pearson: upper end pinned one success early", P + "guarantees/bounds.py",
           "    hi = 1.0 if k == n else", "    hi = 1.0 if k >= n - 1 else",
           ("tests/guarantees",)),
    Mutant("Clopper-Pearson: upper end with the lower end's beta", P + "guarantees/bounds.py",
           "float(beta.ppf(1 - alpha / 2, k + 1, n - k))",
           "float(beta.ppf(1 - alpha / 2, k + 1, n - k + 1))", ("tests/guarantees",)),
    Mutant("cost bound a: the letter of the cell left, not entered", P + "control/shortest.py",
           "            q2 = table[q][cols[int(ids[nxt[1], nxt[0]])]]",
           "            q2 = table[q][cols[int(ids[cell[1], cell[0]])]]",
           ("tests/control/test_shortest.py",)),
    Mutant("monitor: a verdict on the empty trace", P + "tasks/monitor.py",
           '        if self.steps == 0:\n            return "pending"\n', "",
           ("tests/tasks",)),
    Mutant("outputs: a user's file replaced without force", P + "io.py",
           "        if not force and not _written_by_us(target.path):",
           "        if False:", ("tests/test_io.py",)),
    Mutant("outputs: a symbolic link replaced, not followed", P + "io.py",
           "        real = Path(os.path.realpath(given))", "        real = given",
           ("tests/test_io.py",)),
    Mutant("run lock: follows a symbolic link", P + "learning/store.py",
           "os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK",
           "os.O_RDWR | os.O_CREAT | os.O_NONBLOCK", ("tests/learning/test_store.py",)),
    Mutant("weights: a link out of the run followed", P + "learning/store.py",
           '    if rel.is_absolute() or ".." in rel.parts or not target.is_relative_to(root) \\',
           '    if rel.is_absolute() or ".." in rel.parts \\', ("tests/test_cli_inputs.py",)),
    Mutant("pairs: the digest not checked", P + "control/pairs.py",
           'if ok and doc.get("digest") != _digest(',
           'if False and doc.get("digest") != _digest(',
           ("tests/control/test_pairs.py",)),
    Mutant("optimum cache: negative costs accepted", P + "learning/store.py",
           "and 0.0 <= c <= cap)", "and c <= cap)", ("tests/test_cli_inputs.py",)),
    Mutant("learner settings: ranges not checked", P + "learning/config.py",
           "    _check_ranges(out, where)\n", "", ("tests/test_cli_inputs.py",)),
    Mutant("graph search: sources that are not open cannot be left", P + "world/paths.py",
           "    may_leave = (open_ | sources).ravel()", "    may_leave = open_.ravel()",
           ("tests/world/test_paths.py",)),
    Mutant("letter table: letters numbered by key, not by first cell", P + "world/spec.py",
           'for k in np.argsort(first, kind="stable"):',
           "for k in range(keys.size):",
           ("tests/world/test_spec.py",)),
)


def run(mutants: tuple[Mutant, ...], timeout: int) -> list[dict[str, object]]:
    results: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory(prefix="moprl-mutants-") as tmp:
        work = Path(tmp)
        for part in ("src", "tests"):
            shutil.copytree(ROOT / part, work / part,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        shutil.copy(ROOT / "pyproject.toml", work / "pyproject.toml")
        env = dict(os.environ, PYTHONPATH=str(work / "src"), MPLBACKEND="Agg")
        for m in mutants:
            target = work / m.path
            original = target.read_text()
            if original.count(m.old) != 1:
                results.append({"mutant": m.name, "status": "stale", "seconds": 0.0})
                print(f"stale    {m.name}", flush=True)
                continue
            target.write_text(original.replace(m.old, m.new))
            t0 = time.perf_counter()
            try:
                proc = subprocess.run(
                    [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                     "--timeout", str(timeout), *m.tests],
                    cwd=work, env=env, capture_output=True, text=True, check=False)
                status = "caught" if proc.returncode != 0 else "survived"
            finally:
                target.write_text(original)
            seconds = round(time.perf_counter() - t0, 1)
            results.append({"mutant": m.name, "status": status, "seconds": seconds})
            print(f"{status:<8} {m.name} ({seconds} s)", flush=True)
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="run the mutants whose name contains this")
    ap.add_argument("--timeout", type=int, default=120, help="per-test timeout (s)")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    chosen = tuple(m for m in MUTANTS if not args.only or args.only in m.name)
    results = run(chosen, args.timeout)
    live = [r for r in results if r["status"] != "stale"]
    caught = sum(r["status"] == "caught" for r in live)
    print(f"\ncaught {caught} of {len(live)} mutants"
          + (f" ({len(results) - len(live)} stale)" if len(live) < len(results) else ""))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
