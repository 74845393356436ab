"""Learning: subtask policies with PPO, their estimation, and run directories.

The names below import no torch: settings (:class:`PpoConfig`), run directories
(:func:`load_run` opens any run: a grid's :class:`Run` or a domain's
:class:`DomainRun`, both a :class:`TrainedRun`; :class:`Manifest`) and training, which
starts its torch workers in other processes (:func:`train_run`; ``moprl train``'s
:func:`moprl.learning.train.train` adds the exact optima). The
modules that do import torch are imported by name: :mod:`moprl.learning.ppo` (the
stable-baselines3 learner and estimation), :mod:`moprl.learning.batched` (the stacked
learner), :mod:`moprl.learning.domain` (PPO over any domain: ``train_domain``,
``load_policies``), :mod:`moprl.learning.export` (a policy as a plain torch module or an
SB3 ``PPO`` object) and :mod:`moprl.learning.vecenv`.
"""

from moprl.learning.config import PpoConfig, load_config, require_learning
from moprl.learning.domain_run import DomainRun, load_domain_run
from moprl.learning.runs import TrainedRun, load_run
from moprl.learning.store import (
    Manifest,
    Run,
    RunError,
    SubtaskStats,
    WeightsRecord,
    default_run_dir,
    load_grid_run,
    load_manifest,
    verify_weights,
)
from moprl.learning.train import TrainResult, TrainSummary, default_steps, train_run

__all__ = [
    "DomainRun",
    "Manifest",
    "PpoConfig",
    "Run",
    "RunError",
    "SubtaskStats",
    "TrainResult",
    "TrainSummary",
    "TrainedRun",
    "WeightsRecord",
    "default_run_dir",
    "default_steps",
    "load_config",
    "load_domain_run",
    "load_grid_run",
    "load_manifest",
    "load_run",
    "require_learning",
    "train_run",
    "verify_weights",
]
