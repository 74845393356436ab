"""``moprl train``: one PPO policy per subtask, in parallel, resumable.

Each subtask is an independent job (train, estimate, save weights) with its own
seed derived from the run seed and the subtask's name, so results do not depend
on how jobs are spread over workers. Jobs run in local worker processes (default:
one per core) or as Ray tasks (``backend="ray"``, results shipped back to this
process). After each finished job (a batched group) the manifest is rewritten
atomically, once; a rerun of the same command skips every
subtask whose statistics and (hash-verified) weights are stored.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import multiprocessing as mp
import os
import queue
import re
import select
import threading
import time
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from moprl import numerics
from moprl.defaults import DEFAULT_STEPS, EPISODES, PICK_EPISODES, THESIS_STEPS
from moprl.errors import MoprlError
from moprl.extras import require
from moprl.io import atomic_write_bytes, package_versions
from moprl.learning.config import BATCHED, TARGET_CAP, PpoConfig, require_learning
from moprl.learning.curves import write_curves, write_tensorboard
from moprl.learning.store import (
    BACKUP,
    LOCK,
    Manifest,
    Optima,
    RunError,
    SubtaskStats,
    WeightsRecord,
    compute_optima,
    greedy_wins,
    load_grid_run,
    lower_thread_priority,
    manifest_path,
    parse_stats,
    read_backup,
    read_manifest,
    run_lock,
    run_optima,
    sha256_file,
    stored_optima,
    verify_weights,
    weights_file,
    write_manifest,
)
from moprl.learning.target import (
    TrainingRecord,
    decide,
    staged_estimate,
    target_episodes,
    target_goal,
)
from moprl.subtasks.spec import Subtask, subtasks_from_records
from moprl.workers import start_local_workers, worker_context
from moprl.world.spec import World, loads_world

# Lazy imports: torch, safetensors, the learners (torch) and Ray are imported inside the
# workers and the Ray backend.


class Progress(Protocol):
    """Where a job reports progress: ``(subtask, steps, episodes, successes)``
    tuples (``episodes == -1``: the subtask is finished); a queue."""

    def put(self, item: tuple[str, int, int, int]) -> None: ...


#: Seed offset of each extension of a borderline estimate (training to a target).
EXTEND_SEED = 7919

#: Where learning curves go: CSV only, or CSV and TensorBoard.
LOGS = ("csv", "tensorboard")


def default_steps(world: World) -> int:
    """The thesis's budget for its worlds, :data:`DEFAULT_STEPS` otherwise."""
    return THESIS_STEPS.get(world.name, DEFAULT_STEPS)


def subtask_seed(seed: int, name: str) -> int:
    """A subtask's seed: independent of the order and placement of jobs."""
    return (seed * 1_000_003 + zlib.crc32(name.encode())) % (2**31 - 1)


@dataclass(frozen=True)
class Job:
    """Subtasks to train in one process (picklable, sent to workers): one subtask
    with the SB3 learner, a group with the batched one.

    :param world_toml: the world as TOML text.
    :param subtasks: the subtasks' specs as dicts.
    :param steps: training budget per subtask (environment steps).
    :param episodes: evaluation episodes.
    :param seeds: each subtask's seed.
    :param config: PPO hyper-parameters as a dict.
    :param out: the run directory.
    :param save: names of the subtasks whose results are wanted (a batched group
        retrained on resume keeps the results it already has).
    :param log: where learning curves go besides ``curves/<subtask>.csv``: ``"csv"``
        (nowhere else) or ``"tensorboard"`` (event files too;
        :mod:`moprl.learning.curves`).
    :param init: per subtask, the weights file (relative to ``out``) to continue from,
        or ``None`` for a fresh start (training to a target, rounds after the first).
    """

    world_toml: str
    subtasks: tuple[dict[str, Any], ...]
    steps: int
    episodes: int
    seeds: tuple[int, ...]
    config: dict[str, Any]
    out: str
    save: tuple[str, ...]
    log: str = "csv"
    init: tuple[str | None, ...] = ()


def run_job(job: Job, progress: Progress | None = None) -> list[dict[str, Any]]:
    """Train, estimate and save the job's subtasks; returns their manifest entries,
    each with the numerics this process computed them with (:mod:`moprl.numerics`)."""
    results = _run_job(job, progress)
    computed = numerics.state(torch_used=PpoConfig.from_json(job.config).learner != "numpy")
    for result in results:
        result["numerics"] = computed
    return results


def _run_job(job: Job, progress: Progress | None) -> list[dict[str, Any]]:
    config = PpoConfig.from_json(job.config)
    if config.learner != "numpy":  # the numpy learner's process never imports torch
        import torch

        torch.set_num_threads(1)
        numerics.configure_torch()
    world = loads_world(job.world_toml, "<run world>")
    subtasks = subtasks_from_records(list(job.subtasks), world, "<job>")
    if config.learner in BATCHED:
        return _run_batched(job, world, subtasks, config, progress)
    from moprl.learning.ppo import estimate, pick_mode, train_policy

    (subtask,) = subtasks
    seed = job.seeds[0]

    def report(steps: int, episodes: int, successes: int) -> None:
        if progress is not None:
            progress.put((subtask.name, steps, episodes, successes))

    t0 = time.perf_counter()
    curve: list[dict[str, float]] = []
    policy = train_policy(world, subtask, job.steps, seed, config, report, curve=curve,
                          init=_init_states(job)[0])
    t1 = time.perf_counter()
    greedy = config.pick_mode and pick_mode(policy, world, subtask, PICK_EPISODES,
                                            seed + 2, config.max_steps)
    (stats,) = staged_estimate(
        lambda n, stage, _: [estimate(policy, world, subtask, n,
                                      seed + 1 + EXTEND_SEED * stage,
                                      max_steps=config.max_steps, deterministic=greedy)],
        1, job.episodes, config.target)
    t2 = time.perf_counter()
    return [_save(job, subtask, policy.state_dict(), stats, t1 - t0, t2 - t1, progress, curve)]


def _run_batched(job: Job, world: World, subtasks: Sequence[Subtask], config: PpoConfig,
                 progress: Progress | None) -> list[dict[str, Any]]:
    """:func:`run_job` for a group: one stacked model trained and estimated at once
    (the mode choice and the estimate as :func:`run_job`'s SB3 path makes them,
    with the same seeds), by :mod:`moprl.learning.batched` or, for the numpy
    learner, :mod:`moprl.learning.numpy_batched`."""
    if config.learner == "numpy":
        from moprl.learning.numpy_batched import estimate_stacked, export_state, train_stacked
    else:
        from moprl.learning.batched import (  # type: ignore[assignment]
            estimate_stacked,
            export_state,
            train_stacked,
        )

    def report(name: str, steps: int, episodes: int, successes: int) -> None:
        if progress is not None and name in job.save:
            progress.put((name, steps, episodes, successes))

    k = len(subtasks)
    t0 = time.perf_counter()
    curves: list[list[dict[str, float]]] = [[] for _ in subtasks]
    model = train_stacked(world, subtasks, job.steps, job.seeds, config, report, curves,
                          init=_init_states(job, numpy=config.learner == "numpy"))
    t1 = time.perf_counter()
    if config.pick_mode:
        pick = [sd + 2 for sd in job.seeds]
        greedy = estimate_stacked(model, world, subtasks, PICK_EPISODES, pick, [True] * k,
                                  config)
        sampled = estimate_stacked(model, world, subtasks, PICK_EPISODES, pick, [False] * k,
                                   config)
        modes = [greedy_wins(g, s) for g, s in zip(greedy, sampled, strict=True)]
    else:
        modes = [False] * k
    stats = staged_estimate(
        lambda n, stage, which: estimate_stacked(
            model, world, [subtasks[i] for i in which], n,
            [job.seeds[i] + 1 + EXTEND_SEED * stage for i in which],
            [modes[i] for i in which], config, slices=which),
        k, job.episodes, config.target)
    t2 = time.perf_counter()
    return [_save(job, sub, export_state(model, i, world, sub), stats[i], (t1 - t0) / k,
                  (t2 - t1) / k, progress, curves[i])
            for i, sub in enumerate(subtasks) if sub.name in job.save]


def _init_states(job: Job, numpy: bool = False) -> list[Any]:
    """The state dicts a job continues from (``None`` for a fresh start), read from
    inside its run directory (the main process verified their hashes): torch tensors,
    or numpy arrays with ``numpy``."""
    if numpy:
        from safetensors.numpy import load_file
    else:
        from safetensors.torch import load_file  # type: ignore[assignment]

    if not job.init:
        return [None] * len(job.subtasks)
    return [None if rel is None else load_file(str(Path(job.out) / rel)) for rel in job.init]


def _save(job: Job, subtask: Subtask, state: dict[str, Any], stats: SubtaskStats,
          train_seconds: float, estimate_seconds: float, progress: Progress | None,
          curve: Sequence[dict[str, float]] = (),
          ) -> dict[str, Any]:
    """Write a subtask's learning curve and weights (safetensors, atomically): its
    manifest entry."""
    write_curves(job.out, subtask.name, curve)
    if job.log == "tensorboard":
        write_tensorboard(job.out, subtask.name, curve)

    rel = weights_file(subtask.name)
    path = Path(job.out) / rel
    if all(isinstance(v, np.ndarray) for v in state.values()):  # the numpy learner's
        from safetensors.numpy import save as save_numpy

        data = save_numpy({k: np.ascontiguousarray(v) for k, v in state.items()},
                          metadata={"subtask": subtask.name})
    else:
        from safetensors.torch import save

        data = save({k: v.detach().clone().contiguous() for k, v in state.items()},
                    metadata={"subtask": subtask.name})
    atomic_write_bytes(path, data)
    if progress is not None:
        progress.put((subtask.name, job.steps, -1, -1))
    return {"name": subtask.name, "statistics": stats.to_json(),
            "weights": {"file": rel, "sha256": sha256_file(path)},
            "seconds": {"train": round(train_seconds, 3),
                        "estimate": round(estimate_seconds, 3)}}


def make_jobs(world: World, subtasks: Sequence[Subtask], pending: Sequence[Subtask], *,
              steps: int, episodes: int, seed: int, config: PpoConfig, out: Path,
              log: str = "csv", init: Mapping[str, str] | None = None,
              seeds: Mapping[str, int] | None = None, workers: int = 1) -> list[Job]:
    """The jobs for the pending subtasks: one each with the SB3 learner; with the
    batched one, groups of one crop shape of at most ``config.group`` subtasks, as
    many as keep ``workers`` busy to the end (a multiple of them where there is
    enough work), largest first. A batched policy is bitwise the same whatever its
    batch mates (each slice has its own seed and its own gradient), so the grouping
    changes no number: not the number of workers, not what an interrupted run had
    finished (``subtasks``, the whole set, is only the order)."""
    toml, cfg = world.to_toml(), config.to_json()
    wanted = {s.name for s in pending}
    starts = dict(init or {})
    own = dict(seeds or {})

    def sd(s: Subtask) -> int:
        return own.get(s.name, subtask_seed(seed, s.name))

    def inits(part: Sequence[Subtask]) -> tuple[str | None, ...]:
        return tuple(starts.get(s.name) for s in part) if starts else ()

    if config.learner not in BATCHED:
        return [Job(toml, (s.to_dict(),), steps, episodes, (sd(s),), cfg,
                    str(out), (s.name,), log, inits([s])) for s in pending]
    by_shape: dict[tuple[int, int], list[Subtask]] = {}
    for s in subtasks:
        if s.name in wanted:
            by_shape.setdefault((s.area[2], s.area[3]), []).append(s)
    parts = balanced_parts([len(v) for v in by_shape.values()], config.group, workers)
    jobs = []
    for group, n_parts in zip(by_shape.values(), parts, strict=True):
        for chunk in np.array_split(np.arange(len(group)), n_parts):
            part = [group[int(i)] for i in chunk]
            jobs.append(Job(toml, tuple(s.to_dict() for s in part), steps, episodes,
                            tuple(sd(s) for s in part), cfg, str(out),
                            tuple(s.name for s in part), log, inits(part)))
    return sorted(jobs, key=lambda j: -len(j.subtasks))  # the longest first


def balanced_parts(sizes: Sequence[int], most: int, workers: int) -> list[int]:
    """How many groups to cut each of ``sizes`` subtasks into: at most ``most`` per
    group, and in all a multiple of ``workers`` (splitting the largest groups
    further) while every group keeps at least two subtasks, so that no worker
    idles while another trains its last group."""
    parts = [max(1, math.ceil(n / most)) for n in sizes]
    workers = max(1, workers)
    while sum(parts) % workers:
        best = max(range(len(sizes)), key=lambda i: sizes[i] / parts[i])
        if sizes[best] / (parts[best] + 1) < 2:
            break
        parts[best] += 1
    return parts


def _versions() -> dict[str, str]:
    return package_versions(("moprl", "numpy", "gymnasium", "stable-baselines3", "torch",
                             "safetensors"), missing="not installed")


@dataclass
class TrainSummary:
    """What a call of :func:`train_run` did."""

    out: Path
    trained: list[str]
    skipped: list[str]
    statistics: dict[str, SubtaskStats]
    seconds: float


#: Learner settings that change no result (a run trained with another value resumes).
PERFORMANCE_SETTINGS = ("group",)


def _results_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The settings without :data:`PERFORMANCE_SETTINGS`."""
    out = dict(settings)
    if isinstance(out.get("ppo"), Mapping):
        out["ppo"] = {k: v for k, v in out["ppo"].items() if k not in PERFORMANCE_SETTINGS}
    return out


def _check_compatible(out: Path, manifest: Manifest, world: World,
                      subtasks: Sequence[Subtask], config: dict[str, Any]) -> None:
    old = _results_settings(manifest.settings or {})
    config = _results_settings(config)
    if manifest.world_toml != world.to_toml():
        raise MoprlError(f"{out} holds a run of another world; use another run directory",
                         hint="out")
    if [dict(r) for r in manifest.subtasks] != [s.to_dict() for s in subtasks]:
        raise MoprlError(f"{out} holds a run with other subtasks; use another run directory",
                         hint="out")
    if old and old != config:
        diff = []
        for k in sorted(set(old) | set(config)):
            was, now = old.get(k), config.get(k)
            if was == now:
                continue
            if k == "ppo":  # every field, a missing one as the run that lacks it used
                was, now = _full_config(was), _full_config(now)
            if isinstance(was, Mapping) and isinstance(now, Mapping):  # name the fields
                diff += [f"{k}.{f}: {_setting(was.get(f))} there, {_setting(now.get(f))} "
                         "here" for f in sorted(set(was) | set(now)) if was.get(f) != now.get(f)]
            else:
                diff.append(k)
        raise MoprlError(f"{out} was trained with other settings ({'; '.join(diff)}); rerun "
                         "with the same settings to resume, or use another run directory",
                         hint="out")


def _full_config(doc: Any) -> Any:
    """A manifest's learner settings with every field (as :meth:`PpoConfig.from_json`
    reads them), or as they are if they do not read."""
    try:
        full = asdict(PpoConfig.from_json(doc))
    except MoprlError:
        return doc
    return {k: v for k, v in full.items() if k not in PERFORMANCE_SETTINGS}


def _setting(value: Any) -> str:
    """A setting as a message shows it (``unset`` for a missing one)."""
    if value is None:
        return "unset"
    return json.dumps(value) if not isinstance(value, str) else value


def train_run(world: World, subtasks: Sequence[Subtask], out: str | Path, steps: int,
              episodes: int = EPISODES, workers: int | None = None, *,
              backend: str = "local", seed: int = 0, force: bool = False,
              config: PpoConfig | None = None,
              on_progress: Callable[[str, int, int, int], None] | None = None,
              ray_address: str | None = None, log: str = "csv",
              optima: Callable[[], Mapping[str, Any]] | None = None) -> TrainSummary:
    """Train every pending subtask into run directory ``out``.

    :param world: the world.
    :param subtasks: the subtasks.
    :param out: the run directory (created; resumed if it holds the same run).
    :param steps: training steps per subtask.
    :param episodes: evaluation episodes per subtask.
    :param workers: parallel worker processes (default: number of cores).
    :param backend: ``"local"`` (worker processes) or ``"ray"``.
    :param seed: the run's seed.
    :param force: retrain subtasks whose weights are missing or fail their hash.
    :param config: a :class:`~moprl.learning.ppo.PpoConfig` (default hyper-parameters).
    :param on_progress: called with (subtask, steps, episodes, successes) updates;
        ``episodes == -1`` marks a finished subtask.
    :param ray_address: a Ray cluster address (default: a local ``ray.init()``).
    :param log: learning curves: ``"csv"`` (``curves/<subtask>.csv``, always written)
        or ``"tensorboard"`` (TensorBoard event files too; :mod:`moprl.learning.curves`).
    :param optima: with ``config.target``: gives the subtasks' exact optima (name ->
        record with ``success``, or ``None``), asked once when the first decision needs
        them; a subtask whose optimum is below the target stops at the optimum minus
        the slack (:mod:`moprl.learning.target`).
    """
    cfg = config if config is not None else PpoConfig()
    if steps < 0 or episodes < 1:
        raise MoprlError("steps must be >= 0 and episodes >= 1")
    if log not in LOGS:
        raise MoprlError(f"log must be one of {', '.join(LOGS)}, not {log!r}")
    if log == "tensorboard":
        require("tensorboard", "log='tensorboard'")
    require_learning("training")
    check_backend(backend, ray_address)  # before anything is written
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise MoprlError(f"{out} is a file, not a run directory; use another one", hint="out")
    with contextlib.ExitStack() as stack:
        if backend == "ray":  # connected before the run directory is made
            stack.enter_context(_ray_session(ray_address))
        out.mkdir(parents=True, exist_ok=True)
        # a finished run can still be used where it cannot be written (or locked)
        read_only = not os.access(out, os.W_OK)
        if not read_only:
            try:
                stack.enter_context(run_lock(out))
            except OSError as exc:
                if exc.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
                    raise
                read_only = True
        return _train_locked(world, subtasks, out, steps, episodes=episodes, workers=workers,
                             backend=backend, seed=seed, force=force, cfg=cfg,
                             on_progress=on_progress, ray_address=ray_address,
                             read_only=read_only, log=log, optima=optima)


def _train_locked(world: World, subtasks: Sequence[Subtask], out: Path, steps: int, *,
                  episodes: int, workers: int | None, backend: str, seed: int, force: bool,
                  cfg: PpoConfig, on_progress: Callable[[str, int, int, int], None] | None,
                  ray_address: str | None, read_only: bool = False,
                  log: str = "csv",
                  optima: Callable[[], Mapping[str, Any]] | None = None) -> TrainSummary:
    """:func:`train_run` while holding the run directory's lock (or, for a
    directory this process cannot write, only if nothing is left to do)."""
    settings = {"steps": steps, "episodes": episodes, "seed": seed, "ppo": cfg.to_json()}
    restored = False
    where = str(manifest_path(out))
    if manifest_path(out).is_file() or read_backup(out) is not None:
        try:
            manifest = Manifest.from_json(read_manifest(out), where)
        except RunError:
            backup = read_backup(out)
            if not force or backup is None:
                raise
            # restored from the backup copy (written below)
            manifest = Manifest.from_json(backup, str(out / BACKUP))
            restored = True
        _check_compatible(out, manifest, world, subtasks, settings)
    elif any(p.name != LOCK for p in out.iterdir()):
        raise MoprlError(f"{out} exists and is not a moprl run; use another run directory",
                         hint="out")
    else:
        manifest = Manifest.new(world, subtasks)
    manifest = manifest.with_settings(
        settings, {"run": seed, "subtasks": {s.name: subtask_seed(seed, s.name)
                                             for s in subtasks}},
        cfg.to_json(), _versions())
    records = ({n: TrainingRecord.from_json(v) for n, v in (manifest.training or {}).items()}
               if cfg.target is not None else {})
    pending, skipped, going_on = [], [], []
    for s in subtasks:
        if s.name in manifest.statistics:
            try:
                verify_weights(out, s.name, manifest)
                rec = records.get(s.name)
                if rec is not None and rec.stopped is None:
                    going_on.append(s)  # an interrupted training to a target: on it goes
                else:
                    skipped.append(s.name)
                continue
            except MoprlError:
                if not force:
                    raise
            manifest = manifest.without(s.name)
            records.pop(s.name, None)
        pending.append(s)
    here = numerics.state()  # raises for an unknown MOPRL_NUMERICS (exit 2)
    conflict = numerics.resume_conflict(manifest.numerics, here)
    if (pending or going_on) and manifest.statistics and conflict:
        raise MoprlError(f"{out} was trained with {conflict}, or use another run directory",
                         hint="out")
    seen = [manifest.numerics] if manifest.numerics and manifest.statistics else []
    if read_only:
        if pending or going_on or restored:
            raise RunError(f"{out} is not writable and {len(pending) + len(going_on)} "
                           "subtask(s) still need training; make it writable or use another "
                           "run directory", hint="out")
    elif pending or restored or manifest.to_json() != read_manifest_or_none(out):
        write_manifest(out, manifest)
    t0 = time.perf_counter()
    target = cfg.target
    est_episodes = episodes if target is None else target_episodes(target, episodes)
    cap = cfg.target_steps or TARGET_CAP * steps
    known: dict[str, Any] | None = None  # the optima, asked for once when first needed

    def optimum_of(name: str) -> float | None:
        nonlocal known
        if optima is None:
            return None
        if known is None:
            known = dict(optima() or {})
        rec = known.get(name)
        return None if rec is None else float(rec.success)

    def record_one(result: dict[str, Any]) -> None:
        nonlocal manifest
        name = result["name"]
        stats = parse_stats(name, result["statistics"], "<job result>")
        weights = WeightsRecord(result["weights"]["file"], result["weights"]["sha256"])
        if target is None:
            manifest = manifest.with_result(name, stats, weights, result["seconds"])
            return
        goal, reason = target_goal(target, optimum_of(name))
        rec, best = decide(records.get(name, TrainingRecord()), stats, steps, goal, reason, cap)
        records[name] = rec
        main, kept = out / weights.file, out / (weights.file + ".best")
        if best:  # this round's weights and estimate stand (a copy for later rounds)
            atomic_write_bytes(kept, main.read_bytes())
            manifest = manifest.with_result(name, stats, weights, result["seconds"])
        else:      # back to the best round's weights (the manifest keeps its estimate)
            atomic_write_bytes(main, kept.read_bytes())
        if rec.stopped is not None:
            kept.unlink(missing_ok=True)
        manifest = manifest.with_training(name, rec.to_json())

    def record(results: Sequence[dict[str, Any]]) -> None:
        """A finished job's subtasks: into the manifest, written once per job (a
        1,000-subtask manifest is 0.4 MB)."""
        nonlocal manifest
        for result in results:
            record_one(result)
            if isinstance(result.get("numerics"), dict):
                seen.append(result["numerics"])
        if results:
            manifest = manifest.with_numerics(numerics.merge(seen))
            write_manifest(out, manifest)

    busy = worker_count(workers)  # the workers to keep busy to the end
    jobs = make_jobs(world, subtasks, pending, steps=steps, episodes=est_episodes, seed=seed,
                     config=cfg, out=out, log=log, workers=busy)
    trained = [s.name for s in pending]
    while True:
        if going_on:  # later rounds: from the best weights, or afresh, each its own seed
            for s in going_on:
                main = out / weights_file(s.name)
                kept = out / (weights_file(s.name) + ".best")
                if not kept.exists():  # resumed: the manifest's weights are the best
                    atomic_write_bytes(kept, main.read_bytes())
            jobs += make_jobs(
                world, going_on, going_on, steps=steps, episodes=est_episodes, seed=seed,
                config=cfg, out=out, log=log, workers=busy,
                init={s.name: weights_file(s.name) for s in going_on
                      if not records[s.name].fresh},
                seeds={s.name: subtask_seed(seed, f"{s.name}/round{records[s.name].rounds + 1}")
                       for s in going_on})
            trained += [s.name for s in going_on if s.name not in trained]
        if not jobs:
            break
        _run_jobs(jobs, record, backend, workers, ray_address, on_progress)
        jobs = []
        going_on = [s for s in subtasks if target is not None and s.name in records
                    and records[s.name].stopped is None]
        if not going_on:
            break
    stats = load_grid_run(out).statistics
    return TrainSummary(out, trained, skipped, stats, time.perf_counter() - t0)


def worker_count(workers: int | None) -> int:
    """The worker processes to use: ``workers``, or one per core (``None`` or 0)."""
    return max(1, workers or os.cpu_count() or 1)


def _run_jobs(jobs: Sequence[Job], record: Callable[[list[dict[str, Any]]], None],
              backend: str, workers: int | None, ray_address: str | None,
              on_progress: Callable[[str, int, int, int], None] | None) -> None:
    """Run the jobs on the backend; each finished job's results (one per subtask it
    saves) go to ``record`` at once (in this process)."""
    n_workers = worker_count(workers)
    if backend == "ray":
        _run_ray(list(jobs), record, ray_address, on_progress)
    elif backend != "local":
        raise MoprlError(f"unknown backend {backend!r} (local or ray)")
    elif n_workers == 1 or len(jobs) <= 1:
        q: queue.SimpleQueue[tuple[str, int, int, int]] = queue.SimpleQueue()
        for job in jobs:
            results = run_job(job, q)
            _drain(q, on_progress)
            record(results)
    else:
        _run_local(list(jobs), record, n_workers, on_progress)


def read_manifest_or_none(out: Path) -> dict[str, Any] | None:
    """The stored manifest, or ``None`` when missing or unreadable."""
    try:
        return read_manifest(out)
    except RunError:
        return None


def _drain(q: Any, on_progress: Callable[[str, int, int, int], None] | None) -> None:
    while True:
        try:
            item = q.get_nowait()
        except queue.Empty:
            return
        if on_progress is not None:
            on_progress(*item)


#: Seconds between a worker's checks that the process that started it still lives.
PARENT_CHECK_SECONDS = 0.5


def watch_parent(parent: int) -> None:
    """Worker initializer: a daemon thread ends this process (``os._exit``) as soon
    as the process ``parent`` (the one that started the pool; not necessarily this
    process's parent, which is the fork server when there is one) has ended, even by
    ``kill -9``, so no orphan keeps training or writing weights the manifest never
    records. It waits on a Linux pidfd where there is one, otherwise it checks every
    :data:`PARENT_CHECK_SECONDS`."""
    try:
        pidfd = os.pidfd_open(parent)
    except ProcessLookupError:  # already gone
        os._exit(1)
    except (AttributeError, OSError):
        pidfd = -1

    def watch() -> None:
        if pidfd >= 0:  # readable once the process has ended
            select.select([pidfd], [], [])
        elif os.getppid() == parent:
            while os.getppid() == parent:
                time.sleep(PARENT_CHECK_SECONDS)
        else:
            while True:
                try:
                    os.kill(parent, 0)
                except ProcessLookupError:
                    break
                except PermissionError:  # alive, someone else's: cannot be ours
                    break
                time.sleep(PARENT_CHECK_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="moprl-parent-watch", daemon=True).start()


#: The progress queue of a local worker process (set by :func:`_init_worker`).
_PROGRESS: Any = None


def _init_worker(parent: int, progress: Any) -> None:
    """Local worker initializer: watch the parent, keep the progress queue."""
    global _PROGRESS
    watch_parent(parent)
    _PROGRESS = progress


def _run_queued(job: Job) -> list[dict[str, Any]]:
    """:func:`run_job` reporting to this worker's progress queue."""
    return run_job(job, _PROGRESS)


def forked_map(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> Iterator[Any]:
    """``fn`` over ``jobs``, in order, in up to ``workers`` forked processes (here when
    ``workers <= 1`` or there is one job); results are yielded as they come, in
    order. Forked, not spawned: the children inherit what the caller built (a
    domain's MuJoCo model, a module-level handle) instead of rebuilding it. Callers
    fork before they start threads of their own."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(fn, jobs)
        return
    ctx = mp.get_context("fork")
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx) as pool:
        yield from pool.map(fn, jobs)


def _needs_torch(jobs: Sequence[Job]) -> bool:
    """Whether any of the jobs trains with a learner that needs torch."""
    return any(PpoConfig.from_json(j.config).learner != "numpy" for j in jobs)


def _run_local(jobs: list[Job], record: Callable[[list[dict[str, Any]]], None], n_workers: int,
               on_progress: Callable[[str, int, int, int], None] | None) -> None:
    ctx = worker_context(torch=_needs_torch(jobs))
    parent = os.getpid()
    q = ctx.Queue()  # handed to each worker when it starts (no manager process)
    with ProcessPoolExecutor(max_workers=min(n_workers, len(jobs)), mp_context=ctx,
                             initializer=_init_worker, initargs=(parent, q)) as ex:
        futures: set[Future[list[dict[str, Any]]]] = {ex.submit(_run_queued, j) for j in jobs}
        try:
            while futures:
                done, futures = wait(futures, timeout=0.2, return_when=FIRST_COMPLETED)
                _drain(q, on_progress)
                for f in done:
                    record(f.result())
            _drain(q, on_progress)
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _run_ray(jobs: list[Job], record: Callable[[list[dict[str, Any]]], None],
             address: str | None,
             on_progress: Callable[[str, int, int, int], None] | None) -> None:
    """The jobs as Ray tasks (one CPU each). Results are shipped, not shared: a task
    gets the files it continues from with the job, trains in a scratch folder on its
    node and returns the files it wrote; this process writes them into the run
    directory (atomically) and records them, so a cluster needs no shared file
    system and a node that dies loses only its unfinished jobs (Ray retries them
    elsewhere, or a rerun does)."""
    try:
        import ray
    except ImportError:
        raise MoprlError("the ray backend needs Ray: pip install 'moprl[ray]'") from None
    with _ray_session(address):
        _ship_to_ray(ray, jobs, record, on_progress)


@contextlib.contextmanager
def _ray_session(address: str | None) -> Iterator[None]:
    """Ray connected (``ray.init(address)``, unless it already is) for the block, and
    shut down after it when this started it."""
    import ray

    if ray.is_initialized():
        yield
        return
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 ignore_reinit_error=True)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise MoprlError(f"cannot connect to the Ray cluster at {address or 'a local instance'}"
                         f" ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
                         ) from None
    try:
        yield
    finally:
        ray.shutdown()


def _ship_to_ray(ray: Any, jobs: list[Job], record: Callable[[list[dict[str, Any]]], None],
                 on_progress: Callable[[str, int, int, int], None] | None) -> None:
    out = Path(jobs[0].out) if jobs else Path()
    # the numerics travel with each task (a node's workers have their own environment)
    remote = ray.remote(num_cpus=1, runtime_env={
        "env_vars": numerics.worker_environment()})(run_shipped)
    pending = {remote.remote(j, shipped_inputs(j)): j for j in jobs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
        for ref in done:
            job = pending.pop(ref)
            results, files = ray.get(ref)
            write_shipped(out, files)
            if on_progress is not None:
                for result in results:
                    on_progress(result["name"], job.steps, -1, -1)
            record(results)


#: Seconds to wait for a Ray cluster's address to answer before giving up.
RAY_CONNECT_SECONDS = 5.0
_HOST_PORT = re.compile(r"(?:ray://)?(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*"
                        r"[A-Za-z0-9])?):([0-9]{1,5})\Z")


def check_backend(backend: str, ray_address: str | None) -> None:
    """Refuse an unknown backend, a missing Ray, or a Ray address that is malformed or
    does not answer (:func:`check_ray_address`): before any work starts."""
    if backend not in ("local", "ray"):
        raise MoprlError(f"unknown backend {backend!r} (local or ray)")
    if backend == "ray":
        require("ray", "backend='ray'")
        check_ray_address(ray_address)


def check_ray_address(address: str | None) -> None:
    """Refuse a Ray address that is malformed or does not answer within
    :data:`RAY_CONNECT_SECONDS` (``None`` and ``"auto"``: a local instance or the one
    ``RAY_ADDRESS`` names, left to Ray).

    :raises MoprlError: naming the address and what is wrong with it.
    """
    if address is None or address == "auto":
        return
    match = _HOST_PORT.match(address)
    port = int(match.group(2)) if match else 0
    if match is None or not 0 < port < 65536:
        raise MoprlError(f"ray_address must be HOST:PORT (the head node's GCS address, as "
                         f"`ray start --head` prints it), ray://HOST:PORT or auto, not "
                         f"{address!r}")
    host = match.group(1).strip("[]")
    import socket

    try:
        socket.create_connection((host, port), timeout=RAY_CONNECT_SECONDS).close()
    except OSError as exc:
        why = (f"no answer within {RAY_CONNECT_SECONDS:g} s" if isinstance(exc, TimeoutError)
               else (exc.strerror or str(exc)))
        raise MoprlError(f"cannot reach the Ray cluster at {address} ({why}); start it "
                         "with `ray start --head` there, or check the address") from None


def shipped_inputs(job: Job) -> dict[str, bytes]:
    """The files a job continues from (its ``init`` weights), relative path -> bytes."""
    return {rel: (Path(job.out) / rel).read_bytes() for rel in job.init if rel is not None}


def run_shipped(job: Job, inputs: Mapping[str, bytes],
                ) -> tuple[list[dict[str, Any]], dict[str, bytes]]:
    """:func:`run_job` in a scratch folder of this node (a Ray task): the ``inputs``
    written there first; returns the results and every file the job wrote (relative
    path -> bytes)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="moprl-job-") as tmp:
        root = Path(tmp)
        for rel, data in inputs.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(data)
        results = run_job(replace(job, out=tmp))
        files = {p.relative_to(root).as_posix(): p.read_bytes()
                 for p in sorted(root.rglob("*")) if p.is_file()
                 and p.relative_to(root).as_posix() not in inputs}
    return results, files


def write_shipped(out: Path, files: Mapping[str, bytes]) -> None:
    """Write a shipped job's files into run directory ``out`` (atomically each);
    a path that would leave the directory is refused."""
    root = out.resolve()
    for rel, data in files.items():
        path = (out / rel).resolve()
        if rel.startswith("/") or root not in path.parents:
            raise MoprlError(f"a Ray task returned the file {rel!r} outside the run directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)


class Background:
    """``fn(*args)`` in a daemon thread (its numpy work overlaps the caller's
    waiting); :meth:`result` joins it and returns its value or raises its error.

    :param fn: the function.
    :param args: its arguments.
    :param idle: run the thread at the lowest scheduling priority
        (:func:`~moprl.learning.store.lower_thread_priority`), so it takes only the
        cores that training workers leave idle.
    """

    def __init__(self, fn: Callable[..., Any], *args: Any, idle: bool = False) -> None:
        self._out: list[Any] = []
        self._error: list[BaseException] = []

        def run() -> None:
            if idle:
                lower_thread_priority()
            try:
                self._out.append(fn(*args))
            except BaseException as exc:  # re-raised in the caller's thread
                self._error.append(exc)

        self._thread = threading.Thread(target=run, name="moprl-background", daemon=True)
        self._thread.start()

    def result(self) -> Any:
        """Wait for the thread; its return value (or its exception, raised here)."""
        self._thread.join()
        if self._error:
            raise self._error[0]
        return self._out[0]


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did: the training's summary and the exact optima.

    :param summary: the :class:`TrainSummary`.
    :param optima: subtask -> the exact optimum at the run's estimation cap
        (``None``: too large); empty when not asked for.
    """

    summary: TrainSummary
    optima: Optima


def train(world: World, subtasks: Sequence[Subtask], out: str | Path, *, steps: int,
          episodes: int = EPISODES, workers: int | None = None, backend: str = "local",
          seed: int = 0, force: bool = False, config: PpoConfig | None = None,
          optimum: bool = True, on_progress: Callable[[str, int, int, int], None] | None = None,
          ray_address: str | None = None, log: str = "csv") -> TrainResult:
    """``moprl train``: :func:`train_run`, with each subtask's exact optimum beside it.

    The optima do not depend on training, so unless the run keeps them already they
    are computed from the start by two idle-priority threads
    (:func:`~moprl.learning.store.compute_optima`, cached across runs) that take the
    cores the workers leave (their start-up, the last group's tail), and then kept
    in the manifest (:func:`~moprl.learning.store.run_optima`). For a new run (or
    with ``force``) the local workers' fork server starts first, so its imports
    overlap the rest of the set-up. Parameters as :func:`train_run`.

    :param optimum: compute (or read) the optima; ``False``: none.
    """
    cfg = config if config is not None else PpoConfig()
    require_learning("training")
    check_backend(backend, ray_address)  # before the optima start in the background
    job = None
    if optimum and not _keeps_optima(out, subtasks, cfg.max_steps):
        job = Background(partial(compute_optima, threads=min(2, os.cpu_count() or 1),
                                 idle=True), world, subtasks, cfg.max_steps)
    if backend == "local" and (force or not manifest_path(Path(out)).exists()):
        start_local_workers(torch=cfg.learner != "numpy")  # imports overlap what follows
    summary = train_run(world, subtasks, out, steps, episodes, workers, backend=backend,
                        seed=seed, force=force, config=cfg, on_progress=on_progress,
                        ray_address=ray_address, log=log,
                        optima=_optima_source(out, subtasks, cfg, optimum, job))
    optima = run_optima(summary.out, None if job is None else job.result()) if optimum else {}
    return TrainResult(summary, optima)


def _optima_source(out: str | Path, subtasks: Sequence[Subtask], cfg: PpoConfig,
                   optimum: bool, job: Background | None,
                   ) -> Callable[[], Mapping[str, Any]] | None:
    """Where training to a target finds the optima: the background computation, or
    the ones the run keeps; none without a target or with ``optimum=False``."""
    if cfg.target is None or not optimum:
        return None
    if job is not None:
        return job.result
    names = {s.name for s in subtasks}
    return lambda: stored_optima(read_manifest(Path(out)), names, cfg.max_steps) or {}


def _keeps_optima(out: str | Path, subtasks: Sequence[Subtask], cap: int) -> bool:
    """Whether the run directory ``out`` already keeps these subtasks' optima."""
    try:
        doc = read_manifest(Path(out))
    except (RunError, OSError):
        return False
    return stored_optima(doc, {s.name for s in subtasks}, cap) is not None
