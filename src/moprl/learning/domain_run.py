"""Run directories of a domain that is not a grid (torch-free).

A grid run's manifest carries its world, so it can be loaded from the directory
alone. Any other domain is Python code (an environment factory, a labelling
function), which a manifest cannot and must not carry: a domain run is loaded
*with* its domain (:func:`load_domain_run`), and refused when the domain's
fingerprint (:meth:`~moprl.domains.base.Domain.fingerprint`) differs from the one it
was trained on.

A run trained from the command line (or with ``source=``) also records where its
domain comes from (:class:`~moprl.domains.registry.DomainSource`), so
:func:`moprl.learning.load_run`
opens it from the directory alone: a built-in domain at once, a user's entry point
when the caller names it again (moprl imports no code because a file names it).

Layout: ``manifest.json`` (format ``moprl-domain-run``, version 1: the domain's
name and fingerprint, its source if known, the subtasks, the seed, the budget per
subtask, the estimation episodes, the learner settings, per-subtask statistics and
weights files with SHA-256), ``policies/<n>.safetensors`` (never pickle), ``.moprl.lock``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from moprl.domains.base import Domain, DomainError, SubtaskSpec, subtask_map
from moprl.domains.registry import DomainSource, make_domain
from moprl.errors import MoprlError
from moprl.io import atomic_write_text, dumps_json, parse_json, read_input_bytes
from moprl.learning.config import PpoConfig
from moprl.learning.store import RunError, SubtaskStats, WeightsRecord, parse_stats

FORMAT = "moprl-domain-run"
VERSION = 1
MANIFEST = "manifest.json"


@dataclass
class DomainRun:
    """A domain's trained subtask policies (a run directory, or training in progress).

    :param path: the run directory.
    :param domain: the domain it was trained on.
    :param seed: the run's seed.
    :param steps: training budget per subtask (environment steps).
    :param episodes: estimation episodes per subtask.
    :param config: the learner settings.
    :param statistics: per finished subtask, its estimate.
    :param weights: per finished subtask, its weights file and SHA-256.
    :param samples: per finished subtask, the environment steps its training and
        estimation took (DiRL's count of samples).
    :param seconds: per finished subtask, the wall time of its training and estimation.
    :param numerics: what the training processes computed with
        (:func:`moprl.numerics.state`); ``None`` for a run written before moprl
        recorded it.
    :param training: per subtask trained to a target (``config.target``), its record:
        rounds, steps, why it stopped (:class:`~moprl.learning.target.TrainingRecord`).
    :param completion: per subtask, how often each letter held when the estimate's
        episodes completed it (atoms joined by ``,``): what the planner takes as the
        completion letter of a subtask whose domain leaves it to measurement.
    :param source: where the domain comes from (a built-in name or an entry point and
        its arguments), when it was trained so; ``None`` for a domain built in Python
        and handed over.
    """

    path: Path
    domain: Domain
    seed: int
    steps: int
    episodes: int
    config: PpoConfig
    statistics: dict[str, SubtaskStats] = field(default_factory=dict)
    weights: dict[str, WeightsRecord] = field(default_factory=dict)
    samples: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    numerics: dict[str, Any] | None = None
    source: DomainSource | None = None
    training: dict[str, dict[str, Any]] = field(default_factory=dict)
    completion: dict[str, dict[str, int]] = field(default_factory=dict)

    def completion_letters(self) -> dict[str, frozenset[str]]:
        """Per subtask whose completion letter the domain leaves to measurement
        (its ``measured_labels``), the letter that held most often when the
        estimate's episodes completed it (ties: the first in sorted order)."""
        wanted = set(getattr(self.domain, "measured_labels", ()) or ())
        out = {}
        for name, counts in self.completion.items():
            if name in wanted and counts:
                top = max(sorted(counts), key=lambda k: counts[k])
                out[name] = frozenset(a for a in top.split(",") if a)
        return out

    @property
    def subtasks(self) -> Mapping[str, SubtaskSpec]:
        """The domain's subtasks by name."""
        return subtask_map(self.domain)

    def stats_pairs(self) -> dict[str, tuple[float, float]]:
        """Per subtask with an estimate: (success, cost); no success: (0, 0)."""
        return {n: (s.success, s.cost if s.cost is not None else 0.0)
                for n, s in self.statistics.items()}

    @property
    def world(self) -> None:
        """A domain's run has no grid map (:class:`~moprl.learning.runs.TrainedRun`)."""
        return None

    @property
    def conditioned_costs(self) -> bool:
        """A domain's subtask costs after a predecessor come from the pair measurement:
        a ``place`` start can differ from where the previous subtask hands over."""
        return True

    def training_settings(self) -> dict[str, Any]:
        """The training settings: steps per subtask, estimation episodes, seed."""
        return {"steps": self.steps, "episodes": self.episodes, "seed": self.seed}

    def learner_settings(self) -> dict[str, Any]:
        """The learner settings (``PpoConfig.to_json``)."""
        return self.config.to_json()

    def to_json(self) -> dict[str, Any]:
        """The manifest document."""
        return {"format": FORMAT, "version": VERSION, "domain": self.domain.name,
                "fingerprint": self.domain.fingerprint(), "seed": self.seed,
                "steps": self.steps, "episodes": self.episodes,
                "hyperparameters": self.config.to_json(),
                "subtasks": [s.to_json() for s in self.domain.subtasks],
                "statistics": {k: v.to_json() for k, v in self.statistics.items()},
                "weights": {k: v.to_json() for k, v in self.weights.items()},
                "samples": dict(self.samples), "seconds": dict(self.seconds),
                **({"numerics": self.numerics} if self.numerics is not None else {}),
                **({"source": self.source.to_json()} if self.source is not None else {}),
                **({"training": dict(self.training)} if self.training else {}),
                **({"completion": dict(self.completion)} if self.completion else {})}

    def save(self) -> None:
        """Write the manifest atomically."""
        self.path.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path / MANIFEST, dumps_json(self.to_json(), indent=1) + "\n")


def _read(p: Path, what: str = "run") -> Any:
    where = str(p / MANIFEST)
    try:
        return parse_json(read_input_bytes(p / MANIFEST, "run manifest"), where)
    except FileNotFoundError:
        raise RunError(f"{p}: no {what} here (no {MANIFEST})") from None
    except OSError as exc:
        raise RunError(f"{where}: cannot be read ({exc.strerror or exc})") from None


def _source(doc: Mapping[str, Any], where: str) -> DomainSource | None:
    if "source" not in doc:
        return None
    try:
        return DomainSource.from_json(doc["source"], where)
    except DomainError as e:
        raise RunError(str(e)) from None


def load_domain_run(domain: Domain, path: str | Path) -> DomainRun:
    """The run in ``path``, trained on ``domain``.

    :raises RunError: when there is no manifest, it is malformed, or it was trained
        on another domain (name or fingerprint differ).
    """
    p = Path(path)
    where = str(p / MANIFEST)
    doc = _read(p, "domain run")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise RunError(f"{where}: not a {FORMAT} manifest of version {VERSION}")
    if doc.get("domain") != domain.name or doc.get("fingerprint") != domain.fingerprint():
        raise RunError(f"{where}: trained on another domain ({doc.get('domain')!r}, or the "
                       "same name with other dynamics, regions or subtasks); train it "
                       "again for this one", hint="retrain")
    for key in ("seed", "steps", "episodes"):
        if isinstance(doc.get(key), bool) or not isinstance(doc.get(key), int):
            raise RunError(f"{where}: {key} must be an integer")
    raw_stats, raw_weights = doc.get("statistics"), doc.get("weights")
    if not isinstance(raw_stats, dict) or not isinstance(raw_weights, dict):
        raise RunError(f"{where}: statistics and weights must be objects")
    names = set(subtask_map(domain))
    stats = {k: parse_stats(k, v, where) for k, v in raw_stats.items() if k in names}
    weights = {}
    for k, rec in raw_weights.items():
        if k not in names:
            continue
        if not isinstance(rec, dict) or not isinstance(rec.get("file"), str) \
                or not isinstance(rec.get("sha256"), str):
            raise RunError(f"{where}: weights of {k!r} need a file and a sha256")
        weights[k] = WeightsRecord(rec["file"], rec["sha256"])
    config = PpoConfig.from_json(dict(doc.get("hyperparameters") or {}),
                                 f"{where}: hyperparameters")
    samples, seconds = doc.get("samples", {}), doc.get("seconds", {})
    if not isinstance(samples, dict) or not isinstance(seconds, dict) \
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                       for v in samples.values()) \
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and v >= 0
                       for v in seconds.values()):
        raise RunError(f"{where}: samples and seconds must map subtasks to numbers >= 0")
    numerics = doc.get("numerics")
    if numerics is not None and not isinstance(numerics, dict):
        raise RunError(f"{where}: numerics must be an object")
    training = doc.get("training", {})
    if not isinstance(training, dict) or not all(isinstance(v, dict) for v in training.values()):
        raise RunError(f"{where}: training must map subtasks to their records")
    completion = doc.get("completion", {})
    if not isinstance(completion, dict) or not all(
            isinstance(v, dict) and all(isinstance(k, str) and isinstance(n, int)
                                        and not isinstance(n, bool) and n >= 0
                                        for k, n in v.items())
            for v in completion.values()):
        raise RunError(f"{where}: completion must map subtasks to letter counts")
    atoms = set(domain.atoms)
    for counts in completion.values():
        for key in counts:
            if not {a for a in key.split(",") if a} <= atoms:
                raise RunError(f"{where}: completion letter {key!r} names unknown atoms")
    return DomainRun(p, domain, doc["seed"], doc["steps"], doc["episodes"], config,
                     stats, weights, {k: v for k, v in samples.items() if k in names},
                     {k: float(v) for k, v in seconds.items() if k in names}, numerics,
                     _source(doc, where), {k: v for k, v in training.items() if k in names},
                     {k: dict(v) for k, v in completion.items() if k in names})


def is_domain_run(path: str | Path) -> bool:
    """Whether ``path`` holds a domain run's manifest (else a grid run's, or nothing)."""
    try:
        doc = _read(Path(path))
    except MoprlError:
        return False
    return isinstance(doc, dict) and doc.get("format") == FORMAT


def open_run(path: str | Path, domain: str | None = None) -> Any:
    """Any run directory (the name of 0.2.0): :func:`moprl.learning.runs.load_run`."""
    from moprl.learning.runs import load_run

    return load_run(path, domain)


def open_domain_run(path: str | Path, domain: str | None = None) -> DomainRun:
    """The domain run in ``path``, its domain rebuilt from the source it records
    (:func:`moprl.learning.runs.load_run` opens any run).

    :param domain: the entry point ``package.module:factory`` of a run trained on a
        user's domain: such a run is opened only when it is named here (the
        arguments are the run's); a built-in domain needs nothing.
    :raises RunError: when the run records no source (trained from Python: open it
        with :func:`load_domain_run`), names an entry point other than ``domain``, or
        its domain cannot be built or differs from the one it was trained on.
    """
    p = Path(path)
    where = str(p / MANIFEST)
    doc = _read(p)
    source = _source(doc, where)
    if source is None:
        raise RunError(f"{where}: the run of a domain built in Python ({doc.get('domain')!r}); "
                       "it records no source to rebuild it from: open it with "
                       "moprl.learning.domain_run.load_domain_run(domain, path)")
    if not source.builtin and domain != source.spec:
        raise RunError(f"{where}: trained on the domain {source.spec}; moprl imports no code "
                       f"because a file names it: name the entry point {source.spec} "
                       "(--domain on the command line) to open the run")
    if source.builtin and domain is not None and domain != source.spec:
        raise RunError(f"{where}: trained on the built-in domain {source.spec}, not {domain}")
    try:
        built = make_domain(source)
    except DomainError as e:
        raise RunError(f"{where}: {e}") from None
    return load_domain_run(built, p)

