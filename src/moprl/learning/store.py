"""Run directories: the manifest and per-subtask artifacts (no torch needed to read).

A run directory holds ``manifest.json``::

    {"format": "moprl-run", "version": 1,
     "world": {"name": "four-rooms", "toml": "<the world file>"},
     "subtasks": [{"name": ..., "start": [x, y], "goal": [x, y], "area": [x, y, w, h]}, ...],
     "statistics": {"<subtask>": {"success": p, "cost": c, "cost_std": s,
                                  "episodes": n, "successes": k}, ...},
     "weights": {"<subtask>": {"file": "...", "sha256": "..."}, ...},
     "hyperparameters": {...}, "seeds": {...}, "versions": {...},
     "numerics": {"mode": "pinned", "level": "x86-64-v3", "cpu": {...}, ...}}

The world is stored as TOML text so a run is self-contained. The manifest is
written atomically, each time followed by an identical backup copy
(``manifest.backup.json``, also atomic): if the manifest is deleted or damaged,
``moprl train ... --force`` restores it from the backup (the weights are then
checked against their recorded hashes as usual). ``moprl train`` holds an
exclusive lock on ``.moprl.lock`` in the directory while it works.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import math
import os
import socket
import stat
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from moprl.defaults import MAX_STATES, SUBTASK_STEPS
from moprl.errors import MoprlError
from moprl.io import (
    atomic_write_text,
    cache_dir,
    dumps_json,
    file_digest,
    parse_json,
    read_input_bytes,
)
from moprl.learning.config import PpoConfig
from moprl.subtasks.spec import Subtask, subtasks_from_records
from moprl.world.spec import World, loads_world

if TYPE_CHECKING:
    from moprl.domains.grid import GridDomain

_LOG = logging.getLogger("moprl")

MANIFEST = "manifest.json"
BACKUP = "manifest.backup.json"
#: The lock file a training run holds in its run directory (other writers are refused).
LOCK = ".moprl.lock"
FORMAT = "moprl-run"
VERSION = 1


class RunError(MoprlError):
    """A run directory that cannot be used."""


@dataclass(frozen=True)
class SubtaskStats:
    """Estimated performance of one subtask's policy.

    :param success: estimated success probability (successes / episodes).
    :param cost: mean steps of the successful episodes (``None`` if none).
    :param cost_std: standard deviation of those steps (``None`` if none).
    :param episodes: number of evaluation episodes.
    :param successes: number of successful episodes.
    :param deterministic: whether the policy is executed greedily (argmax) rather
        than by sampling; the estimate and the controller use this mode.
    :param max_steps: the step cap of each estimation episode (the controller
        gives the subtask the same cap).
    """

    success: float
    cost: float | None
    cost_std: float | None = 0.0
    episodes: int = 0
    successes: int = 0
    deterministic: bool = False
    max_steps: int = SUBTASK_STEPS

    @staticmethod
    def from_episodes(success: NDArray[np.bool_], steps: NDArray[np.int64],
                      deterministic: bool, max_steps: int) -> SubtaskStats:
        """The estimate from per-episode outcomes: success rate, and the mean and
        standard deviation of the successful episodes' steps (``None`` without any)."""
        k = int(np.count_nonzero(success))
        costs = steps[success].astype(np.float64)
        return SubtaskStats(k / success.size, float(costs.mean()) if k else None,
                            float(costs.std()) if k else None, int(success.size), k,
                            bool(deterministic), int(max_steps))

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (a missing cost is ``null``)."""
        return {"success": self.success, "cost": self.cost, "cost_std": self.cost_std,
                "episodes": self.episodes, "successes": self.successes,
                "deterministic": self.deterministic, "max_steps": self.max_steps}


@dataclass
class Run:
    """A loaded run directory.

    :param path: the directory.
    :param world: the world it was trained in.
    :param subtasks: the subtask specs.
    :param statistics: per-subtask estimates (only for finished subtasks).
    :param manifest: the run's manifest, typed (``None`` for a run built in memory
        from statistics alone).
    """

    path: Path
    world: World
    subtasks: list[Subtask]
    statistics: dict[str, SubtaskStats] = field(default_factory=dict)
    manifest: Manifest | None = None

    def stats_pairs(self) -> dict[str, tuple[float, float]]:
        """name -> (success, cost) for planning (subtasks never completed: cost 0,
        success 0; planning leaves them out)."""
        out = {}
        for name, st in self.statistics.items():
            out[name] = (st.success, 0.0 if st.cost is None else st.cost)
        return out

    @cached_property
    def domain(self) -> GridDomain:
        """The world and its subtasks as a domain (:class:`~moprl.domains.grid.GridDomain`,
        each subtask capped at its estimate's steps)."""
        from moprl.domains.grid import GridDomain

        return GridDomain(self.world, self.subtasks,
                          {n: st.max_steps for n, st in self.statistics.items()})

    @property
    def conditioned_costs(self) -> bool:
        """The grid plans with each subtask's own (fresh) cost: a grid subtask starts
        on one cell, where its predecessor hands over."""
        return False

    def completion_letters(self) -> dict[str, frozenset[str]]:
        """None measured: the map gives every grid subtask's completion letter."""
        return {}

    @property
    def source(self) -> None:
        """A grid run carries its world: no domain source to rebuild it from."""
        return None

    def training_settings(self) -> dict[str, Any]:
        """The training settings the manifest records (steps, episodes, seed, ...)."""
        return dict(self.manifest.settings or {}) if self.manifest is not None else {}

    def learner_settings(self) -> dict[str, Any]:
        """The learner settings the manifest records (``PpoConfig.to_json``)."""
        return dict(self.manifest.hyperparameters or {}) if self.manifest is not None else {}


@dataclass(frozen=True)
class WeightsRecord:
    """Where a subtask's weights are and their SHA-256.

    :param file: path relative to the run directory.
    :param sha256: hex digest of the file.
    """

    file: str
    sha256: str

    def to_json(self) -> dict[str, str]:
        """JSON-ready dict."""
        return {"file": self.file, "sha256": self.sha256}


#: The manifest's keys in the order they are written (any others are kept after them).
_MANIFEST_KEYS = ("format", "version", "world", "subtasks", "statistics", "weights", "config",
                  "seeds", "hyperparameters", "versions", "timing", "optimum", "training",
                  "numerics")


@dataclass(frozen=True)
class Manifest:
    """A run's ``manifest.json`` (docs/design.md, "File formats"), typed; changed only
    by building a new one (``with_*``), written with :func:`write_manifest`.

    :param world_name: the world's name.
    :param world_toml: the world as TOML (the run's own copy).
    :param subtasks: the subtask specs as written (``Subtask.to_dict``).
    :param statistics: estimates of the finished subtasks.
    :param weights: the finished subtasks' weights files.
    :param settings: the training settings (steps, episodes, seed, PPO), as
        ``moprl train`` checks them on resume (``"config"`` in the file).
    :param seeds: the run's seed and each subtask's.
    :param hyperparameters: the learner settings (``PpoConfig.to_json``).
    :param versions: package versions that trained the run.
    :param timing: per subtask, seconds of training and estimation.
    :param optimum: the exact optima kept for the summary.
    :param training: per subtask trained to a target, its rounds, steps and why it
        stopped (:class:`moprl.learning.target.TrainingRecord`); ``None`` otherwise.
    :param numerics: what the training processes computed with
        (:func:`moprl.numerics.state`: mode, level, CPU, each library's kernels);
        ``None`` for a run written before moprl recorded it (0.1: native).
    :param extra: any other keys of the file, kept as they are.
    :param damaged_weights: subtasks whose weights entry was malformed and left out
        (only when read with ``strict=False``; never written).
    """

    world_name: str
    world_toml: str
    subtasks: tuple[Mapping[str, Any], ...]
    statistics: Mapping[str, SubtaskStats] = field(default_factory=dict)
    weights: Mapping[str, WeightsRecord] = field(default_factory=dict)
    settings: Mapping[str, Any] | None = None
    seeds: Mapping[str, Any] | None = None
    hyperparameters: Mapping[str, Any] | None = None
    versions: Mapping[str, str] | None = None
    timing: Mapping[str, Mapping[str, float]] | None = None
    optimum: Mapping[str, Any] | None = None
    training: Mapping[str, Any] | None = None
    numerics: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    damaged_weights: tuple[str, ...] = ()

    @staticmethod
    def new(world: World, subtasks: Sequence[Subtask]) -> Manifest:
        """A fresh manifest for a world and its subtasks (nothing trained yet)."""
        return Manifest(world.name, world.to_toml(), tuple(s.to_dict() for s in subtasks))

    @staticmethod
    def from_json(doc: Mapping[str, Any], where: str = MANIFEST,
                  strict: bool = True) -> Manifest:
        """Parse a manifest document (format and version already checked).

        :param strict: refuse a malformed weights entry; ``False``: leave it out and
            name it in :attr:`damaged_weights` (using that subtask's weights then
            fails, with a message, where it is used).
        :raises RunError: for a malformed world, subtask list, statistics or weights.
        """
        world = doc.get("world")
        if not isinstance(world, dict) or not isinstance(world.get("toml"), str):
            raise RunError(f"{where}: world must be an object with the world's TOML")
        subtasks = doc.get("subtasks")
        if not isinstance(subtasks, list) or not all(isinstance(r, dict) for r in subtasks):
            raise RunError(f"{where}: subtasks must be a list of subtask objects")
        raw_stats = doc.get("statistics", {})
        raw_weights = doc.get("weights", {})
        if not isinstance(raw_stats, dict) or not isinstance(raw_weights, dict):
            raise RunError(f"{where}: statistics and weights must be objects")
        weights = {}
        damaged = []
        for name, rec in raw_weights.items():
            if not isinstance(rec, dict) or not isinstance(rec.get("file"), str) \
                    or not isinstance(rec.get("sha256"), str):
                if strict:
                    raise RunError(f"{where}: weights of {name!r} need a file and a sha256")
                damaged.append(str(name))
                continue
            weights[name] = WeightsRecord(rec["file"], rec["sha256"])

        def table(key: str) -> Mapping[str, Any] | None:
            value = doc.get(key)
            if value is not None and not isinstance(value, dict):
                raise RunError(f"{where}: {key} must be an object")
            return value

        return Manifest(str(world.get("name", "")), world["toml"], tuple(subtasks),
                        {k: parse_stats(k, v, where) for k, v in raw_stats.items()}, weights,
                        table("config"), table("seeds"), table("hyperparameters"),
                        table("versions"), table("timing"), table("optimum"),
                        table("training"), table("numerics"),
                        {k: v for k, v in doc.items() if k not in _MANIFEST_KEYS},
                        tuple(damaged))

    def to_json(self) -> dict[str, Any]:
        """The document :func:`write_manifest` writes."""
        out: dict[str, Any] = {
            "format": FORMAT, "version": VERSION,
            "world": {"name": self.world_name, "toml": self.world_toml},
            "subtasks": [dict(r) for r in self.subtasks],
            "statistics": {k: v.to_json() for k, v in self.statistics.items()},
            "weights": {k: v.to_json() for k, v in self.weights.items()}}
        for key, value in (("config", self.settings), ("seeds", self.seeds),
                           ("hyperparameters", self.hyperparameters),
                           ("versions", self.versions), ("timing", self.timing),
                           ("optimum", self.optimum), ("training", self.training),
                           ("numerics", self.numerics)):
            if value is not None:
                out[key] = _plain(value)
        out.update(self.extra)
        return out

    def with_settings(self, settings: Mapping[str, Any], seeds: Mapping[str, Any],
                      hyperparameters: Mapping[str, Any], versions: Mapping[str, str],
                      ) -> Manifest:
        """This manifest with the settings of the training about to run."""
        return replace(self, settings=settings, seeds=seeds,
                       hyperparameters=hyperparameters, versions=versions)

    def with_result(self, name: str, statistics: SubtaskStats, weights: WeightsRecord,
                    seconds: Mapping[str, float]) -> Manifest:
        """This manifest with one more finished subtask."""
        return replace(self, statistics={**self.statistics, name: statistics},
                       weights={**self.weights, name: weights},
                       timing={**(self.timing or {}), name: seconds})

    def without(self, name: str) -> Manifest:
        """This manifest with subtask ``name``'s results dropped (to retrain it)."""
        return replace(self, statistics={k: v for k, v in self.statistics.items() if k != name},
                       weights={k: v for k, v in self.weights.items() if k != name})

    def with_training(self, name: str, record: Mapping[str, Any]) -> Manifest:
        """This manifest with subtask ``name``'s training-to-a-target record."""
        return replace(self, training={**(self.training or {}), name: dict(record)})

    def with_numerics(self, numerics: Mapping[str, Any] | None) -> Manifest:
        """This manifest with the numerics its training processes computed with."""
        return replace(self, numerics=numerics)

    def with_optimum(self, optimum: Mapping[str, Any]) -> Manifest:
        """This manifest with the exact optima kept for the summary."""
        return replace(self, optimum=optimum)


def _plain(value: Any) -> Any:
    """Mappings and sequences as plain dicts and lists (for JSON)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def default_run_dir(world: World, subtasks: str | None, seed: int) -> Path:
    """Where ``moprl train`` puts a run without ``--out``:
    ``runs/<world>-<set>-seed<seed>`` (``<set>``: the subtask set's or file's last
    name part without suffix, ``all`` for the generated set)."""
    tag = Path(subtasks).stem.split("/")[-1] if subtasks else "all"
    return Path("runs") / f"{world.name}-{tag}-seed{seed}"


def load_manifest(run: str | Path) -> Manifest:
    """Read, check and parse a run's manifest (see :func:`read_manifest`)."""
    return Manifest.from_json(read_manifest(run), str(manifest_path(run)))


def manifest_path(run: str | Path) -> Path:
    """Path of a run's manifest."""
    return Path(run) / MANIFEST


def write_manifest(run: str | Path, manifest: Manifest | dict[str, Any]) -> None:
    """Write ``manifest.json`` atomically, then its backup copy (atomically too)."""
    doc = manifest.to_json() if isinstance(manifest, Manifest) else manifest
    text = dumps_json(doc, indent=2) + "\n"
    atomic_write_text(manifest_path(run), text)
    atomic_write_text(Path(run) / BACKUP, text)


@contextmanager
def run_lock(run: str | Path) -> Iterator[None]:
    """Hold the run directory's exclusive lock (``fcntl.flock`` on :data:`LOCK`,
    released when the holder ends, even on ``kill -9``).

    The lock file is opened without following a symbolic link (``O_NOFOLLOW``) and
    must be a regular file of at most 4 KiB (what moprl writes there): anything else
    is refused and left as it is, so the lock can never truncate a file elsewhere.

    :raises RunError: when another process holds it (the message says which), or
        the lock file is a link or not a lock file of moprl's.
    """
    path = Path(run) / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        if exc.errno == 40 or path.is_symlink():  # ELOOP: the lock is a symbolic link
            raise RunError(f"{path} is a symbolic link; moprl will not write through it. "
                           "Remove it (it is only a lock) and rerun") from None
        raise RunError(f"{path}: cannot open the run's lock: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_size > 4096 or st.st_nlink > 1:
        os.close(fd)
        raise RunError(f"{path} is not a lock file of moprl's (a special file, a hard link "
                       "or a large file); it was left as it is. Remove it and rerun")
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
            raise RunError(f"{run} is in use by {holder or 'another moprl process'}; wait for "
                           "it to finish (or stop it), or use another run directory",
                           hint="out") from None
        os.ftruncate(fd, 0)
        started = time.strftime("%Y-%m-%d %H:%M:%S")
        os.pwrite(fd, f"moprl train (pid {os.getpid()} on {socket.gethostname()}, started "
                      f"{started})\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def lock_holder(run: str | Path) -> str | None:
    """Who holds the run directory's lock (``moprl train (pid ... on ..., started
    ...)``), or ``None`` when nobody does (or there is no lock file moprl could read)."""
    path = Path(run) / LOCK
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "another process"
        except OSError:
            return None
        return None
    finally:
        os.close(fd)


def _backup_hint(run: str | Path) -> str:
    backup = Path(run) / BACKUP
    if not backup.is_file():
        return ""
    try:
        _parse_manifest(backup)
    except RunError:
        return ""
    return (f"; a backup copy is in {backup}: training again with force restores it "
            "(weights are checked against their recorded hashes)")


def read_manifest(run: str | Path) -> dict[str, Any]:
    """Read and check a run's manifest (the message names a usable backup)."""
    path = manifest_path(run)
    if not Path(run).is_dir():
        raise RunError(f"{run}: not a run directory (train one with 'moprl train')")
    if not path.is_file():
        backup = _backup_hint(run)
        raise RunError(f"{run}: no {MANIFEST}" + (backup or " (train one with 'moprl train')"),
                       hint="restore" if backup else None)
    try:
        return _parse_manifest(path)
    except RunError as exc:
        backup = _backup_hint(run)
        raise RunError(str(exc) + backup, hint="restore" if backup else None) from None


def read_backup(run: str | Path) -> dict[str, Any] | None:
    """The run's valid backup manifest, or ``None``."""
    backup = Path(run) / BACKUP
    if not backup.is_file():
        return None
    try:
        return _parse_manifest(backup)
    except RunError:
        return None


def _parse_manifest(path: Path) -> dict[str, Any]:
    try:
        data = read_input_bytes(path, "manifest")
    except OSError as exc:
        raise RunError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except MoprlError as exc:
        raise RunError(str(exc)) from None
    doc = parse_json(data, str(path), RunError)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise RunError(f"{path}: not a moprl run manifest (format != {FORMAT!r})")
    if doc.get("version") != VERSION:
        raise RunError(f"{path}: manifest version {doc.get('version')!r} is not supported "
                       f"(expected {VERSION})")
    return doc


def parse_stats(name: str, rec: Any, where: str) -> SubtaskStats:
    """A subtask's statistics from their JSON form (checked; old forms get defaults)."""
    if not isinstance(rec, dict):
        raise RunError(f"{where}: statistics of {name!r} must be an object")
    try:
        success = float(rec["success"])
        cost = None if rec.get("cost") is None else float(rec["cost"])
        std = None if rec.get("cost_std") is None else float(rec["cost_std"])
        episodes = int(rec.get("episodes", 0))
        successes = int(rec.get("successes", round(success * episodes)))
        deterministic = rec.get("deterministic", False)
        max_steps = int(rec.get("max_steps", SUBTASK_STEPS))
        if not isinstance(deterministic, bool) or max_steps < 1:
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise RunError(f"{where}: statistics of {name!r} need numeric success and cost, a "
                       "boolean deterministic and a positive max_steps") from None
    if not 0.0 <= success <= 1.0:
        raise RunError(f"{where}: success of {name!r} is outside [0, 1]")
    if any(v is not None and not (math.isfinite(v) and v >= 0) for v in (cost, std)):
        raise RunError(f"{where}: cost and cost_std of {name!r} must be finite and >= 0")
    return SubtaskStats(success, cost, std, episodes, successes, deterministic, max_steps)


def load_grid_run(run: str | Path) -> Run:
    """Load a grid run directory's world, subtasks and statistics
    (:func:`moprl.learning.runs.load_run` opens any run)."""
    doc = read_manifest(run)
    where = str(manifest_path(run))
    world_doc = doc.get("world")
    if not isinstance(world_doc, dict) or not isinstance(world_doc.get("toml"), str):
        raise RunError(f"{where}: missing world.toml")
    world = loads_world(world_doc["toml"], f"{where} (world)")
    records = doc.get("subtasks")
    if not isinstance(records, list):
        raise RunError(f"{where}: missing subtasks")
    subtasks = subtasks_from_records(records, world, where)
    names = {s.name for s in subtasks}
    raw = doc.get("statistics", {})
    if not isinstance(raw, dict):
        raise RunError(f"{where}: statistics must be an object")
    stats = {}
    for name, rec in raw.items():
        if name not in names:
            raise RunError(f"{where}: statistics for unknown subtask {name!r}")
        stats[name] = parse_stats(name, rec, where)
    check_settings(doc, where)
    # a damaged weights entry: left out; the subtasks that need it say so
    return Run(Path(run), world, subtasks, stats, Manifest.from_json(doc, where, strict=False))


#: The training settings of a manifest (``"config"``) and their types.
_SETTINGS: dict[str, type] = {"steps": int, "episodes": int, "seed": int, "ppo": dict}


def check_settings(doc: Mapping[str, Any], where: str) -> None:
    """Check a manifest's training settings and learner settings (types and ranges,
    :meth:`~moprl.learning.config.PpoConfig.from_json`), so that an edited manifest
    fails here with a message instead of deep inside a later step.

    :raises RunError: naming the file and the setting.
    """
    settings = doc.get("config")
    if settings is not None:
        if not isinstance(settings, dict):
            raise RunError(f"{where}: config must be an object")
        for key, value in settings.items():
            kind = _SETTINGS.get(key)
            if kind is None:  # kept as it is (compared on resume)
                continue
            if isinstance(value, bool) or not isinstance(value, kind) \
                    or (isinstance(value, int) and value < 0):
                what = "a whole number >= 0" if kind is int else "an object"
                raise RunError(f"{where}: config.{key} must be {what}, not {value!r}")
    hyper = doc.get("hyperparameters")
    if hyper is not None:
        try:
            PpoConfig.from_json(hyper, f"{where}: hyperparameters")
        except MoprlError as exc:
            raise RunError(str(exc)) from None


def new_manifest(world: World, subtasks: Sequence[Subtask]) -> dict[str, Any]:
    """A fresh manifest document for a world and its subtasks (no statistics yet)."""
    return Manifest.new(world, subtasks).to_json()


# ------------------------------------------------------------------ weights
def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file (:func:`moprl.io.file_digest`)."""
    return file_digest(path)[1]


#: Largest weights file moprl reads (the default network's is about 40 KB).
MAX_WEIGHTS_BYTES = 256 * 1024 * 1024


def _inside_run(run: str | Path, file: str, name: str) -> Path:
    """The weights path ``file`` of the manifest, which must lie inside the run
    directory once symbolic links are resolved; checked before anything is opened.

    :raises RunError: for an absolute path, ``..`` or a link leading out of the run.
    """
    root = Path(run).resolve()
    rel = Path(file)
    target = (root / rel).resolve()
    if rel.is_absolute() or ".." in rel.parts or not target.is_relative_to(root) \
            or target == root:
        raise RunError(f"{manifest_path(run)}: the weights of subtask {name!r} are recorded "
                       f"as {file!r}, which is not inside the run directory; moprl only "
                       "reads weights from the run itself (nothing was opened)")
    return Path(run) / rel


def weights_file(name: str) -> str:
    """File name of a subtask's weights (safe for any subtask name)."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:60]
    return f"policies/{safe}-{hashlib.sha1(name.encode()).hexdigest()[:8]}.safetensors"


def verify_weights(run: str | Path, name: str,
                   manifest: Manifest | dict[str, Any] | None) -> Path:
    """The weights path of subtask ``name`` after checking its recorded hash.

    :raises RunError: if the file is missing or its SHA-256 differs from the
        manifest's (corrupted or tampered: it is never loaded).
    """
    if manifest is None:
        entry: Any = None
    elif isinstance(manifest, Manifest):
        record = manifest.weights.get(name)
        entry = None if record is None else record.to_json()
    else:
        table = manifest.get("weights", {})
        entry = table.get(name) if isinstance(table, dict) else None
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str) \
            or not isinstance(entry.get("sha256"), str):
        raise RunError(f"{run}: no weights recorded for subtask {name!r}")
    path = _inside_run(run, entry["file"], name)
    try:
        st = os.stat(path)
    except OSError:
        st = None
    if st is None or not stat.S_ISREG(st.st_mode):
        raise RunError(f"{path}: weights of subtask {name!r} are missing; retrain it",
                       hint="retrain")
    if st.st_size > MAX_WEIGHTS_BYTES:
        raise RunError(f"{path}: weights of subtask {name!r} are {st.st_size:,} bytes, "
                       f"more than the {MAX_WEIGHTS_BYTES:,} bytes a policy file may have; "
                       "they were not read; retrain it", hint="retrain")
    digest = sha256_file(path)
    if digest != entry["sha256"]:
        raise RunError(f"{path}: weights of subtask {name!r} do not match their recorded "
                       "SHA-256 (corrupted or changed); they were not loaded; retrain it",
                       hint="retrain")
    return path


#: Bump when the optimum's computation changes what it returns (invalidates caches).
OPTIMUM_CACHE_VERSION = 1


def optimum_cache_dir() -> Path | None:
    """Where :func:`compute_optima` keeps optima across runs: the ``optima/`` folder
    of :func:`moprl.io.cache_dir` (``None`` without a cache)."""
    root = cache_dir()
    return None if root is None else root / "optima"


def _optimum_key(world: World, subtask: Subtask, cap: int, max_states: int) -> str:
    doc = {"version": OPTIMUM_CACHE_VERSION, "world": world.to_toml(),
           "subtask": subtask.to_dict(), "cap": cap, "max_states": max_states}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class OptimumRecord:
    """A subtask's exact optimum as runs and the cache keep it.

    :param success: the best success probability within the cap.
    :param cost: expected steps of a success-optimal policy's successes (``None``
        when nothing succeeds).
    """

    success: float
    cost: float | None

    def to_json(self) -> dict[str, float | None]:
        """``{"success": p, "cost": c}``."""
        return {"success": self.success, "cost": self.cost}

    @staticmethod
    def from_json(doc: Any, cap: int) -> OptimumRecord | None:
        """The record, or ``None`` when ``doc`` is not a valid one (:func:`valid_optimum`)."""
        if not isinstance(doc, dict) or not valid_optimum(doc, cap):
            return None
        return OptimumRecord(float(doc["success"]),
                             None if doc["cost"] is None else float(doc["cost"]))


#: Per subtask: its optimum, or ``None`` where its state space is too large.
Optima = dict[str, OptimumRecord | None]


def valid_optimum(opt: Any, cap: int) -> bool:
    """Whether ``opt`` is an optimum record as :func:`compute_optima` makes them:
    ``{"success": p, "cost": c}`` with ``0 <= p <= 1`` and ``c`` the expected steps
    (``0 <= c <= cap``, or ``None`` when nothing succeeds)."""
    if not isinstance(opt, dict) or set(opt) != {"success", "cost"}:
        return False
    p, c = opt["success"], opt["cost"]
    if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
        return False
    return c is None or (not isinstance(c, bool) and isinstance(c, int | float)
                         and 0.0 <= c <= cap)


def _read_cached(path: Path, cap: int) -> tuple[bool, OptimumRecord | None]:
    """``(True, optimum)`` for a valid cache entry (the optimum may be ``None``:
    too large), ``(False, None)`` when it is absent; a damaged or implausible entry
    (see :func:`valid_optimum`) is noted on the ``moprl`` logger and counts as
    absent, so it is computed again and rewritten."""
    if not path.is_file():
        return False, None
    try:
        doc = parse_json(read_input_bytes(path, "cache entry", 64 * 1024), str(path))
    except (OSError, MoprlError) as exc:
        _LOG.warning("ignored the damaged optimum cache entry %s (%s); computing it again",
                     path, exc)
        return False, None
    opt = doc.get("optimum", False) if isinstance(doc, dict) else False
    if opt is None:
        return True, None
    record = OptimumRecord.from_json(opt, cap)
    if record is not None:
        return True, record
    _LOG.warning("ignored the optimum cache entry %s (not a valid optimum); computing it "
                 "again", path)
    return False, None


def lower_thread_priority() -> None:
    """Run the calling thread at the lowest scheduling priority (nice 19; Linux
    schedules threads separately), so it takes only the CPU that other work leaves
    idle. Nothing happens where that is not possible."""
    with suppress(AttributeError, OSError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)


def compute_optima(world: World, subtasks: Sequence[Subtask], cap: int,
                   cache: Path | Literal["default"] | None = "default",
                   threads: int = 1, idle: bool = False) -> Optima:
    """The exact optimum (success, cost) of each subtask within ``cap`` steps (see
    :mod:`moprl.subtasks.optimal`), ``None`` where its state space is too large.

    An optimum depends only on the world, the subtask and the cap (not on any seed
    or policy), so each is kept in a cache folder (:func:`optimum_cache_dir` by
    default; ``None``: none) under the hash of exactly those, as JSON. An entry that
    cannot be read is computed again and rewritten; writes are atomic.

    :param threads: subtasks solved at once (numpy and scipy release the GIL for
        most of the work; two threads are about 1.35x faster than one on two cores).
    :param idle: solve at the lowest scheduling priority (:func:`lower_thread_priority`).
    """
    from moprl.subtasks.optimal import TooLargeError, optimum  # scipy: only when solving

    folder = optimum_cache_dir() if cache == "default" else cache

    def one(s: Subtask) -> OptimumRecord | None:
        path = None if folder is None else \
            folder / f"{_optimum_key(world, s, cap, MAX_STATES)}.json"
        found, kept = (False, None) if path is None else _read_cached(path, cap)
        if found:
            return kept
        try:
            opt = optimum(world, s, cap)
            result: OptimumRecord | None = OptimumRecord(opt.success, opt.cost)
        except TooLargeError:
            result = None
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_text(path, dumps_json(
                    {"subtask": s.name,
                     "optimum": None if result is None else result.to_json()}) + "\n")
            except OSError:  # an unwritable cache only costs time
                pass
        return result

    with ThreadPoolExecutor(max(1, threads),
                            initializer=lower_thread_priority if idle else None) as pool:
        results = list(pool.map(one, subtasks))
    return {s.name: r for s, r in zip(subtasks, results, strict=True)}


def stored_optima(doc: dict[str, Any], names: set[str], cap: int) -> Optima | None:
    """The optima a manifest keeps, if they are for these subtasks and this cap (and
    every one is valid)."""
    kept = doc.get("optimum")
    if isinstance(kept, dict) and kept.get("max_steps") == cap \
            and isinstance(kept.get("subtasks"), dict) and set(kept["subtasks"]) == names \
            and all(v is None or valid_optimum(v, cap) for v in kept["subtasks"].values()):
        return {k: None if v is None else OptimumRecord.from_json(v, cap)
                for k, v in kept["subtasks"].items()}
    return None


def optima_json(optima: Optima) -> dict[str, dict[str, float | None] | None]:
    """The optima as the manifest and ``--json`` write them."""
    return {k: None if v is None else v.to_json() for k, v in optima.items()}


def run_optima(run: str | Path, computed: Optima | None = None) -> Optima:
    """The exact optimum of every subtask of a run at its estimation cap (see
    :func:`compute_optima`). Computed once and kept in the manifest under
    ``"optimum"`` (recomputed if the cap changed).

    :param run: the run directory.
    :param computed: the optima at the run's cap when already computed (e.g. while
        the run trained); computed here otherwise.
    """
    loaded = load_grid_run(run)
    doc = read_manifest(run)
    cap = int(doc.get("hyperparameters", {}).get("max_steps", SUBTASK_STEPS))
    names = {s.name for s in loaded.subtasks}
    kept = stored_optima(doc, names, cap)
    if kept is not None:
        return kept
    out = computed if computed is not None and set(computed) == names \
        else compute_optima(loaded.world, loaded.subtasks, cap)
    latest = load_manifest(run)  # the latest copy, changed only by this key
    write_manifest(run, latest.with_optimum({"max_steps": cap, "subtasks": optima_json(out)}))
    return out


def greedy_wins(greedy: SubtaskStats, sampled: SubtaskStats) -> bool:
    """Whether greedy execution beats sampling for a policy (``pick_mode``'s rule,
    :func:`moprl.learning.ppo.pick_mode`): greedy when its success is higher, or equal
    at a lower mean cost."""
    if greedy.success != sampled.success:
        return greedy.success > sampled.success
    return greedy.cost is not None and sampled.cost is not None and greedy.cost < sampled.cost
