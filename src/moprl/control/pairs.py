"""Consecutive subtasks estimated together: a subtask's success right after another.

A subtask's own estimate comes from fresh episodes: the agent at its start, the
obstacles spawned uniformly. In the controller a subtask starts where the one
before it ended, with the obstacles where that episode left them, and only when it
succeeded. When both subtasks work in a room with obstacles, that is not the same:
an agent that has just crossed a room safely tends to find the room's obstacle away
from the way back (measured on one four-room run: ``g->d4`` completes 0.977 of the
time right after ``d4->g``, 0.962 from a fresh start). A product of independent
estimates then misjudges long paths by a few hundredths, more than the measured
95% interval of 600 episodes allows.

So for every *dependent pair* (``e1``, ``e2``): ``e2`` starts where ``e1`` ends and
their areas share a room with obstacles, :func:`estimate_pairs` runs the two as a
two-subtask controller (:func:`moprl.control.controller.simulate`, the same
dynamics, caps and execution modes) from ``e1``'s start, :data:`PAIR_EPISODES`
times, and counts how often ``e2`` completes among the episodes in which ``e1`` did.
Subtasks of rooms that share no obstacles evolve independently of each other, so
for the other pairs the subtask's success from a fresh start stands; it is measured
here too, with as many episodes (:data:`FRESH`), since the 600 of its own estimate
leave it a standard error (about 0.008 at 0.96) that adds up over a long path to as
much as a 600-episode measurement's. The planner then works over the
model in which each edge knows its predecessor
(:func:`moprl.planning.hlm.conditioned`).

The counts are kept in the run directory (``pairs.json``, written atomically) with
the SHA-256 of the weights they were measured with and a SHA-256 over the counts
and those hashes together; they are measured again when a policy, the episode count
or the set of pairs changes, or when the file was edited or damaged (strict types,
``0 <= completed <= started <= episodes``, the digest). A run directory that cannot
be written keeps them in the user's cache.

The counts also hold the steps the second subtask took in the episodes it completed
(:attr:`PairCount.steps`). Over a domain's run, a subtask's cost is conditioned like
its success (:func:`pair_cost`, :func:`fresh_cost`): a domain's ``place`` starts can
be spread wider than the states the previous subtask hands over (measured on a
Minigrid key-and-door domain: planned 23.9 steps, measured 19.0), so the cost right
after the predecessor replaces the estimate's. On the grid a subtask starts on one
cell whatever came before, and its costs stay the subtasks' own estimates (they
match the controller's to within 3%).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import os
import zlib
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moprl.control.controller import load_path_policies, simulate, simulate_domain
from moprl.defaults import CONTROLLER_STEPS
from moprl.domains.base import Domain
from moprl.errors import MoprlError
from moprl.io import atomic_write_text, cache_dir, dumps_json, parse_json, read_input_bytes
from moprl.learning.config import require_learning
from moprl.learning.domain_run import DomainRun
from moprl.learning.store import Run, load_grid_run
from moprl.learning.train import forked_map, watch_parent, worker_count
from moprl.progress import OnProgress, counted
from moprl.subtasks.spec import Subtask, obstacle_rooms
from moprl.tasks.automaton import Dfa
from moprl.workers import worker_context
from moprl.world.spec import World

#: Controller episodes per dependent pair (the first subtask's successes are the
#: second's sample: about this many; four times a subtask's own estimate, so that
#: the estimate's own noise stays well below a 600-episode measurement's).
PAIR_EPISODES = 2400

#: The "first subtask" of a subtask measured on its own, from a fresh start.
FRESH = ""

_LOG = logging.getLogger("moprl")

#: The file in a run directory that keeps the pair counts.
PAIRS_FILE = "pairs.json"
#: The stage name of the pair measurement in progress reports (:mod:`moprl.progress`).
MEASURING = "measuring consecutive subtasks"

_FORMAT = "moprl-pairs"
_VERSION = 1


@dataclass(frozen=True)
class PairCount:
    """How a subtask did right after another.

    :param first: the first subtask's name.
    :param second: the second subtask's name (it starts at the first's goal).
    :param started: episodes in which the first completed (the second started).
    :param completed: episodes in which the second then completed too.
    :param steps: the steps the second took, summed over the episodes in which it
        completed; ``None`` in counts kept by a version that did not record them.
    """

    first: str
    second: str
    started: int
    completed: int
    steps: int | None = None

    @property
    def success(self) -> float:
        """The second's success right after the first (``nan`` when never started)."""
        return self.completed / self.started if self.started else float("nan")

    @property
    def cost(self) -> float | None:
        """The second's mean steps when it completes right after the first (``None``
        when it never completed or the steps were not recorded)."""
        if self.steps is None or not self.completed:
            return None
        return self.steps / self.completed

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"first": self.first, "second": self.second, "started": self.started,
                "completed": self.completed,
                **({"steps": self.steps} if self.steps is not None else {})}


def dependent_pairs(world: World, subtasks: Sequence[Subtask],
                    usable: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """Every (first, second) such that the second starts at the first's goal and
    their areas share a room with obstacles, in the subtasks' order.

    :param usable: only subtasks with these names (default: all).
    """
    keep = set(usable) if usable is not None else {s.name for s in subtasks}
    subs = [s for s in subtasks if s.name in keep]
    rooms = {s.name: set(obstacle_rooms(world, s)) for s in subs}
    return [(a.name, b.name) for a in subs for b in subs
            if a.goal == b.start and rooms[a.name] & rooms[b.name]]


def pair_seed(seed: int, first: str, second: str) -> int:
    """The simulation seed of a pair: independent of which other pairs exist."""
    return (seed * 1_000_003 + zlib.crc32(f"{first}\0{second}".encode())) % (2**31 - 1)


def estimate_pairs(run: Run, pairs: Sequence[tuple[str, str]],
                   episodes: int = PAIR_EPISODES, seed: int = 0,
                   max_steps: int = CONTROLLER_STEPS, *,
                   on_progress: OnProgress | None = None,
                   workers: int | None = 1) -> list[PairCount]:
    """Run each pair as a two-subtask controller from the first's start.

    :param run: the trained run (its policies are loaded, hash-verified).
    :param pairs: (first, second) subtask names; the second must start at the
        first's goal; first :data:`FRESH`: the second alone, from its start.
    :param episodes: controller episodes per pair.
    :param seed: base seed (each pair's own: :func:`pair_seed`).
    :param max_steps: the controller's overall cap (each subtask also has the cap
        it was estimated with, as in the controller).
    :param on_progress: ``(what, done, total)`` as pairs are measured
        (:mod:`moprl.progress`; in parallel, after each finished chunk).
    :param workers: worker processes (``None``: one per core). The pairs are split
        into chunks measured in the training's worker processes (forked from a server
        that has imported torch once); each pair has its own seed, so the counts are
        the same for any number of workers.
    :raises ValueError: on a pair that does not chain.
    """
    subs = {s.name: s for s in run.subtasks}
    for first, second in pairs:
        if first != FRESH and subs[first].goal != subs[second].start:
            raise ValueError(f"{second!r} does not start at the goal of {first!r}")
    n_workers = worker_count(workers)
    if n_workers == 1 or len(pairs) < PARALLEL_PAIRS:
        return [c for pair in counted(pairs, MEASURING, len(pairs), on_progress)
                for c in _measure(run, [pair], episodes, seed, max_steps)]
    size = max(1, math.ceil(len(pairs) / (n_workers * CHUNKS_PER_WORKER)))
    chunks = [list(pairs[i:i + size]) for i in range(0, len(pairs), size)]
    results: dict[int, list[PairCount]] = {}
    done = 0
    if on_progress is not None:
        on_progress(MEASURING, 0, len(pairs))
    with ProcessPoolExecutor(max_workers=min(n_workers, len(chunks)),
                             mp_context=worker_context(), initializer=_init_pair_worker,
                             initargs=(os.getpid(), str(run.path))) as pool:
        futures = {pool.submit(_measure_chunk, chunk, episodes, seed, max_steps): i
                   for i, chunk in enumerate(chunks)}
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            done += len(chunks[i])
            if on_progress is not None:
                on_progress(MEASURING, done, len(pairs))
    return [c for i in range(len(chunks)) for c in results[i]]


#: Fewer pairs than this are measured in this process (a worker pool's start-up is
#: about 2 s).
PARALLEL_PAIRS = 64
#: Chunks per worker: small enough to balance the workers, large enough that each
#: chunk's round trip is negligible.
CHUNKS_PER_WORKER = 8

#: The run a pair-measuring worker process measures (set by its initializer).
_WORKER_RUN: list[Run] = []


def _init_pair_worker(parent: int, path: str) -> None:
    watch_parent(parent)  # ends with the process that started the pool, even on kill -9
    _WORKER_RUN[:] = [load_grid_run(path)]  # weights hash-checked again as they load


def _measure_chunk(pairs: Sequence[tuple[str, str]], episodes: int, seed: int,
                   max_steps: int) -> list[PairCount]:
    return _measure(_WORKER_RUN[0], pairs, episodes, seed, max_steps)


def _measure(run: Run, pairs: Sequence[tuple[str, str]], episodes: int, seed: int,
             max_steps: int) -> list[PairCount]:
    """The counts of ``pairs`` measured in this process, one simulation each."""
    subs = {s.name: s for s in run.subtasks}
    dfa = _never_deciding()
    out = []
    for first, second in pairs:
        b = subs[second]
        path = [b] if first == FRESH else [subs[first], b]
        s = pair_seed(seed, first, second)
        policies = load_path_policies(run, path, s)
        caps = [run.statistics[p.name].max_steps if p.name in run.statistics else None
                for p in path]
        sim = simulate(run.world, path, policies, dfa, episodes, s, max_steps=max_steps,
                       subtask_caps=caps, start=path[0].start)
        started, completed = sim.stage_rates(len(path))[-1]
        out.append(PairCount(first, second, started, completed,
                             sim.last_stage_steps(len(path))))
    return out


def _never_deciding() -> Dfa:
    """A DFA that neither accepts nor rejects on any letter of a world (it reads one
    atom no world has), so a simulated path runs until its subtasks end."""
    return Dfa(("\0never",), (0, 1), np.array([[0, 1], [1, 1]], dtype=np.int64), 0,
               np.array([False, True]))


def _weights(run: Run, names: set[str]) -> dict[str, str]:
    """The SHA-256 of each named subtask's weights (``""`` where none is recorded)."""
    weights = {} if run.manifest is None else run.manifest.weights
    return {n: weights[n].sha256 if n in weights else "" for n in sorted(names)}


def _digest(episodes: int, seed: int, weights: Mapping[str, str],
            pairs: Sequence[Mapping[str, Any]], rule: str | None = None) -> str:
    """SHA-256 over the counts together with what they were measured with (the
    weights' hashes, the episodes, the seed and the measuring rule): an edited count
    no longer matches."""
    doc: dict[str, Any] = {"episodes": episodes, "seed": seed, "weights": dict(weights),
                           "pairs": list(pairs)}
    if rule is not None:
        doc["rule"] = rule
    return hashlib.sha256(dumps_json(doc, sort_keys=True).encode()).hexdigest()


def _is_count(value: Any, high: int) -> bool:
    return not isinstance(value, bool) and isinstance(value, int) and 0 <= value <= high


def _read(path: Path, episodes: int, seed: int, wanted: list[tuple[str, str]],
          weights: Mapping[str, str], max_steps: int = 10**9,
          need_steps: bool = False, rule: str | None = None) -> list[PairCount] | None:
    """The kept counts, when they were measured for exactly this request (under the
    measuring ``rule``, ``None`` for the grid's) and are
    intact (strict types and ranges, ``0 <= completed <= started <= episodes``,
    ``0 <= steps <= completed x max_steps``, the digest over counts and weights);
    ``None`` otherwise (a damaged or edited file is noted on the ``moprl`` logger), and
    with ``need_steps`` also when they lack the steps (kept by moprl 0.2.0 or before)."""
    if not path.is_file():
        return None
    try:
        doc = parse_json(read_input_bytes(path, "pairs file"), str(path))
    except (OSError, MoprlError) as exc:
        _LOG.warning("%s cannot be used (%s); measuring the pairs again", path, exc)
        return None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT \
            or doc.get("version") != _VERSION or doc.get("episodes") != episodes \
            or doc.get("seed") != seed or doc.get("weights") != dict(weights) \
            or doc.get("rule") != rule:
        return None  # measured for other policies or settings: measured again
    raw = doc.get("pairs")
    records: list[Any] = raw if isinstance(raw, list) else []
    out = []
    ok = isinstance(raw, list)
    for rec in records:
        keys = set(rec) if isinstance(rec, dict) else set()
        if keys - {"steps"} != {"first", "second", "started", "completed"}:
            ok = False
            break
        first, second = rec["first"], rec["second"]
        started, completed = rec["started"], rec["completed"]
        steps = rec.get("steps")
        if not (isinstance(first, str) and isinstance(second, str)
                and _is_count(started, episodes) and _is_count(completed, started)
                and (steps is None or _is_count(steps, completed * max_steps))):
            ok = False
            break
        out.append(PairCount(first, second, started, completed, steps))
    if ok and doc.get("digest") != _digest(episodes, seed, weights, records, rule):
        ok = False
    if not ok:
        _LOG.warning("%s does not hold the counts it was written with (edited or damaged); "
                     "measuring the pairs again", path)
        return None
    if [(c.first, c.second) for c in out] != wanted:
        return None
    if need_steps and any(c.steps is None for c in out):
        return None  # kept before the steps were recorded: measured again
    return out


def _cache_file(run: Run, episodes: int, seed: int, wanted: list[tuple[str, str]],
                weights: Mapping[str, str]) -> Path | None:
    """Where the counts of a run that cannot be written are kept: the user's cache,
    under the hash of everything they depend on (``None`` without a cache)."""
    root = cache_dir()
    if root is None:
        return None
    key = {"version": _VERSION, "world": run.world.to_toml(),
           "subtasks": [s.to_dict() for s in run.subtasks], "weights": dict(weights),
           "episodes": episodes, "seed": seed, "wanted": [list(p) for p in wanted]}
    digest = hashlib.sha256(dumps_json(key, sort_keys=True).encode()).hexdigest()
    return root / "pairs" / f"{digest}.json"


def pair_counts(run: Run, episodes: int = PAIR_EPISODES, *,
                on_progress: OnProgress | None = None,
                workers: int | None = None) -> list[PairCount]:
    """The counts of every usable subtask of ``run`` from a fresh start and of every
    dependent pair: read from the run directory when measured with these weights
    and episodes, otherwise measured (:func:`estimate_pairs`) and kept there. A run
    directory that cannot be written keeps them in the user's cache instead
    (:func:`moprl.io.cache_dir`), so they are measured once, not on every plan.
    Empty when the run has no policies (statistics only). ``on_progress`` hears of
    each pair measured (nothing when the counts are read back); ``workers`` processes
    measure them (``None``: one per core; :func:`estimate_pairs`)."""
    usable = [s.name for s in run.subtasks
              if s.name in run.statistics and run.statistics[s.name].success > 0]
    wanted = [(FRESH, n) for n in usable] + dependent_pairs(run.world, run.subtasks, usable)
    if not wanted:
        return []
    weights = _weights(run, {n for pair in wanted for n in pair if n != FRESH})
    if not all(weights.values()):  # statistics without policies: nothing to run
        if run.manifest is not None and (run.manifest.damaged_weights or run.manifest.weights):
            damaged = ", ".join(n for n, h in weights.items() if not h)
            _LOG.warning("%s: no usable weights entry for %s; planning with the training "
                         "estimates alone (the thesis's model)", run.path, damaged)
        return []
    settings = None if run.manifest is None else run.manifest.settings
    seed = int(settings.get("seed", 0) or 0) if settings is not None else 0
    return _kept(Path(run.path) / PAIRS_FILE, _cache_file(run, episodes, seed, wanted, weights),
                 episodes, seed, wanted, weights,
                 lambda: estimate_pairs(run, wanted, episodes, seed, on_progress=on_progress,
                                        workers=workers))


def _kept(path: Path, cached: Path | None, episodes: int, seed: int,
          wanted: list[tuple[str, str]], weights: Mapping[str, str],
          measure: Callable[[], list[PairCount]], *, max_steps: int = 10**9,
          need_steps: bool = False, rule: str | None = None) -> list[PairCount]:
    """The counts kept in ``path`` (or ``cached``) when intact and measured for this
    request (with the steps, when ``need_steps``; under ``rule``); otherwise
    ``measure()``, kept in ``path`` (``cached`` when ``path`` cannot be written)."""
    for source in (path, cached):
        kept = None if source is None else _read(source, episodes, seed, wanted, weights,
                                                 max_steps, need_steps, rule)
        if kept is not None:
            return kept
    counts = measure()
    records = [c.to_json() for c in counts]
    doc: dict[str, Any] = {"format": _FORMAT, "version": _VERSION, "episodes": episodes,
                           "seed": seed, "weights": dict(weights), "pairs": records,
                           "digest": _digest(episodes, seed, weights, records, rule)}
    if rule is not None:
        doc["rule"] = rule
    text = dumps_json(doc, indent=1) + "\n"
    try:
        atomic_write_text(path, text)
    except OSError:
        if cached is None:
            _LOG.warning("%s cannot be written and there is no cache (MOPRL_CACHE_DIR is "
                         "empty): the pairs will be measured again on every plan", path)
        else:
            with contextlib.suppress(OSError):
                atomic_write_text(cached, text)
                _LOG.warning("%s cannot be written: the pair counts are kept in %s",
                             path, cached)
    return counts


def domain_dependent_pairs(domain: Domain, usable: Sequence[str]) -> list[tuple[str, str]]:
    """Every (first, second) of usable subtasks of ``domain`` such that the second
    starts where the first ends (its goal vertex), unless the domain declares the
    two independent (an optional ``independent(first, second) -> bool``)."""
    keep = set(usable)
    subs = [s for s in domain.subtasks if s.name in keep]
    independent = getattr(domain, "independent", None)
    return [(a.name, b.name) for a in subs for b in subs
            if a.goal == b.start and not (independent is not None and independent(a, b))]


#: How a domain's pairs are measured (kept in ``pairs.json``; counts measured by
#: another rule are measured again): the first subtask of a pair starts where a real
#: predecessor hands over (:func:`lead_ins`), each episode capped at the sum of its
#: subtasks' caps.
DOMAIN_RULE = "lead-in"


def lead_ins(pairs: Sequence[tuple[str, str]], first: str) -> list[str]:
    """The subtasks that lead into ``first`` in a pair measurement: every ``w`` with
    (``w``, ``first``) among the dependent ``pairs``, in their order.

    A domain's ``place`` puts the agent in a region with a state drawn for the whole
    region (PointMaze: any velocity up to the ball's top speed, in any direction),
    wider than what a subtask that ends there hands over. Where the second subtask of
    a pair depends on how the first ended, starting the first from such a placement
    measures the second from states the controller never meets: on one PointMaze run
    ``a->r3c4`` completed 1,174 of 1,200 times after ``r3c1->a`` started from a
    placement, 1,195 of 1,200 after ``start->r3c1, r3c1->a``, and 598 of 600 in the
    controller. So a pair's episodes run a predecessor first (spread over the
    predecessors in turn) and count the second's completions after the first's; a
    first subtask with no dependent predecessor (the start's, or one whose predecessors
    the domain declares independent of it) starts from its placement, since whatever
    comes before it leaves it as a fresh start does.
    """
    return list(dict.fromkeys(w for w, x in pairs if x == first))


def domain_pair_counts(run: DomainRun, episodes: int = PAIR_EPISODES, *, fresh: bool = True,
                       on_steps: Callable[[int], None] | None = None,
                       on_progress: OnProgress | None = None,
                       workers: int | None = 1) -> list[PairCount]:
    """:func:`pair_counts` for a domain run: every usable subtask from a fresh start
    and every chained pair (:func:`domain_dependent_pairs`), measured with the run's
    policies by the controller (:func:`~moprl.control.controller.simulate_domain`)
    and kept in the run directory (``pairs.json``, the same format, under
    :data:`DOMAIN_RULE`).

    A pair (``x``, ``y``) whose ``x`` has predecessors among the chained pairs
    (:func:`lead_ins`) runs ``w, x, y`` from ``w``'s start, the episodes spread over
    the predecessors ``w`` in turn, and counts ``y``'s completions among the episodes
    in which ``x`` completed; otherwise ``x, y`` from ``x``'s start. A measurement
    whose first subtask starts at the domain's start vertex starts from the domain's
    initial state, as the controller does (the fresh one of such a subtask too); every
    episode is capped at the sum of its subtasks' caps.

    :param fresh: also measure each subtask alone from a fresh start (``False``: its
        training estimate stands, except for the subtasks that start at the domain's
        start vertex: their estimates come from placements there, a path's first
        subtask from the domain's initial state, so they are measured from it).
    :param on_steps: called with the environment steps of each measurement made, the
        lead-ins' included (nothing when the counts are read back from ``pairs.json``).
    :param workers: processes measuring side by side (``None``: one per core), forked
        from this one; every simulation has its own seed, so the counts do not depend
        on it.
    """
    subs = run.subtasks
    usable = [n for n in subs if n in run.statistics and run.statistics[n].success > 0
              and n in run.weights]
    chained = domain_dependent_pairs(run.domain, usable)
    alone = [n for n in usable if fresh or subs[n].start == run.domain.start]
    wanted = [(FRESH, n) for n in alone] + chained
    if not wanted:
        return []
    leads = {first: lead_ins(chained, first) for first, _ in chained}
    weights = {n: run.weights[n].sha256 for n in sorted(
        {n for pair in wanted for n in pair if n != FRESH}
        | {w for ws in leads.values() for w in ws})}
    def jobs(first: str, second: str) -> list[tuple[tuple[str, ...], int, int]]:
        """The simulations of one count: (path, episodes, seed) each."""
        if first == FRESH:
            return [((second,), episodes, pair_seed(run.seed, first, second))]
        ws = leads[first]
        if not ws:
            return [((first, second), episodes, pair_seed(run.seed, first, second))]
        return [((w, first, second), n, pair_seed(run.seed, f"{w}\0{first}", second))
                for i, w in enumerate(ws)
                if (n := episodes // len(ws) + (i < episodes % len(ws)))]

    def measure() -> list[PairCount]:
        require_learning("measuring consecutive subtasks with the run's policies")
        per_pair = [jobs(first, second) for first, second in wanted]
        flat = [job for js in per_pair for job in js]
        _DOMAIN_RUN[:] = [run]  # what the forked workers measure with
        try:
            results = iter(forked_map(_simulate_domain_job, flat, worker_count(workers)))
            out = []
            for (first, second), js in counted(list(zip(wanted, per_pair, strict=True)),
                                               MEASURING, len(wanted), on_progress):
                started = completed = steps = 0
                for _ in js:
                    st, done, last, total = next(results)
                    started, completed, steps = started + st, completed + done, steps + last
                    if on_steps is not None:
                        on_steps(total)
                out.append(PairCount(first, second, started, completed, steps))
            return out
        finally:
            _DOMAIN_RUN.clear()

    return _kept(run.path / PAIRS_FILE, None, episodes, run.seed, wanted, weights, measure,
                 max_steps=max(subs[n].max_steps for n in usable), need_steps=True,
                 rule=DOMAIN_RULE)


#: The domain run the pair simulations measure with (set around a measurement, read by
#: the forked workers).
_DOMAIN_RUN: list[DomainRun] = []


def _simulate_domain_job(job: tuple[tuple[str, ...], int, int]) -> tuple[int, int, int, int]:
    """One simulation of a domain's pair measurement: ``(path, episodes, seed)`` ->
    (episodes that started its last subtask, that completed it, the last subtask's
    steps in those, all environment steps)."""
    from moprl.learning.domain import load_policies

    run = _DOMAIN_RUN[0]
    names, n, s = job
    path = [run.subtasks[p] for p in names]
    policies = load_policies(run, list(names), s)
    caps = [p.max_steps for p in path]
    # a path from the controller's start vertex starts as the controller does
    placed = path[0].start != run.domain.start
    sim = simulate_domain(run.domain, path, policies, _never_deciding(), n, s,
                          subtask_caps=caps, max_steps=sum(caps), from_first=placed)
    started, completed = sim.stage_rates(len(path))[-1]
    return started, completed, sim.last_stage_steps(len(path)), int(sim.steps.sum())


def pair_success(counts: Sequence[PairCount]) -> dict[tuple[str, str], float]:
    """(first, second) -> the second's success right after the first (pairs whose
    first never completed are left out: nothing is known about them)."""
    return {(c.first, c.second): c.success for c in counts
            if c.started > 0 and c.first != FRESH}


def fresh_success(counts: Sequence[PairCount]) -> dict[str, float]:
    """subtask -> its success from a fresh start, as measured with the pairs."""
    return {c.second: c.success for c in counts if c.first == FRESH and c.started > 0}


def pair_cost(counts: Sequence[PairCount]) -> dict[tuple[str, str], float]:
    """(first, second) -> the second's mean steps when it completes right after the
    first (pairs in which it never completed, or kept without steps, are left out)."""
    out = {}
    for c in counts:
        cost = c.cost
        if c.first != FRESH and cost is not None:
            out[(c.first, c.second)] = cost
    return out


def fresh_cost(counts: Sequence[PairCount]) -> dict[str, float]:
    """subtask -> its mean steps from a fresh start, as measured with the pairs."""
    out = {}
    for c in counts:
        cost = c.cost
        if c.first == FRESH and cost is not None:
            out[c.second] = cost
    return out
