"""What the planner and the controller do with a trained run, for every kind of run.

Three functions, each one name for every run (:class:`~moprl.learning.runs.TrainedRun`)
and each picking the implementation for the run it is given
(:func:`functools.singledispatch`): a grid run's uses the grid's batched world
(:class:`~moprl.world.core.WorldBatch`; its pairs measured by worker processes), any
other domain's run the :class:`~moprl.domains.base.Domain` protocol.

- :func:`measure_pairs`: the counts of every usable subtask from a fresh start and
  of every dependent pair (:mod:`moprl.control.pairs`; kept in the run directory).
- :func:`base_model`: the high-level model with given per-subtask (success, cost).
- :func:`simulate_run_path`: a Pareto path run as a controller over the run's policies.

They live here, not on the run classes, because a run is data (:mod:`moprl.learning`,
torch-free, below the controller); a new kind of run registers its own three.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import singledispatch

from moprl.control.controller import Simulation, simulate_domain_path, simulate_path
from moprl.control.pairs import PairCount, domain_pair_counts, pair_counts
from moprl.learning.domain_run import DomainRun
from moprl.learning.runs import TrainedRun
from moprl.learning.store import Run
from moprl.planning import Hlm, ParetoPath, Plan, hlm_from_domain, hlm_from_world
from moprl.progress import OnProgress
from moprl.tasks.automaton import Dfa

__all__ = ["base_model", "measure_pairs", "simulate_run_path"]


def _unknown(run: object) -> TypeError:
    return TypeError(f"not a moprl run: {type(run).__name__} (moprl.learning.load_run "
                     "opens a run directory)")


@singledispatch
def measure_pairs(run: TrainedRun, episodes: int, *, fresh: bool = True,
                  on_steps: Callable[[int], None] | None = None,
                  on_progress: OnProgress | None = None,
                  workers: int | None = None) -> list[PairCount]:
    """The counts of every usable subtask of ``run`` from a fresh start and of every
    dependent pair, measured once with its policies and kept in the run directory;
    empty when the run has no policies.

    :param episodes: controller episodes per pair.
    :param fresh: also measure each subtask from a fresh start (the grid always does).
    :param on_steps: called with the environment steps of each measurement made (a
        domain's run; the grid's counts none).
    :param on_progress: ``(what, done, total)`` per pair measured.
    :param workers: processes measuring the pairs (``None``: one per core).
    """
    raise _unknown(run)


@measure_pairs.register
def _(run: Run, episodes: int, *, fresh: bool = True,
      on_steps: Callable[[int], None] | None = None, on_progress: OnProgress | None = None,
      workers: int | None = None) -> list[PairCount]:
    return pair_counts(run, episodes, on_progress=on_progress, workers=workers)


@measure_pairs.register
def _(run: DomainRun, episodes: int, *, fresh: bool = True,
      on_steps: Callable[[int], None] | None = None, on_progress: OnProgress | None = None,
      workers: int | None = None) -> list[PairCount]:
    return domain_pair_counts(run, episodes, fresh=fresh, on_steps=on_steps,
                              on_progress=on_progress, workers=workers)


@singledispatch
def base_model(run: TrainedRun, stats: Mapping[str, tuple[float, float]]) -> Hlm:
    """The high-level model of ``run`` with ``stats`` (per subtask: success, cost) on
    its edges: a grid's from its world (:func:`~moprl.planning.hlm.hlm_from_world`),
    a domain's from the domain with its measured completion letters
    (:func:`~moprl.planning.hlm.hlm_from_domain`)."""
    raise _unknown(run)


@base_model.register
def _(run: Run, stats: Mapping[str, tuple[float, float]]) -> Hlm:
    return hlm_from_world(run.world, run.subtasks, stats)


@base_model.register
def _(run: DomainRun, stats: Mapping[str, tuple[float, float]]) -> Hlm:
    return hlm_from_domain(run.domain, stats, run.completion_letters())


@singledispatch
def simulate_run_path(run: TrainedRun, result: Plan, path: ParetoPath, episodes: int,
                      seed: int, *, deterministic: bool, max_steps: int, record: bool,
                      dfa: Dfa | None = None) -> tuple[Simulation, Dfa]:
    """Run ``path`` of ``result`` as a controller over ``run``'s policies (each in the
    mode it was estimated with unless ``deterministic``, capped at its estimate's
    steps): the simulation and the task's DFA over the run's letters (``dfa`` when
    given, compiled otherwise)."""
    raise _unknown(run)


@simulate_run_path.register
def _(run: Run, result: Plan, path: ParetoPath, episodes: int, seed: int, *,
      deterministic: bool, max_steps: int, record: bool,
      dfa: Dfa | None = None) -> tuple[Simulation, Dfa]:
    return simulate_path(run, result, path, episodes, seed, deterministic=deterministic,
                         max_steps=max_steps, record=record, dfa=dfa)


@simulate_run_path.register
def _(run: DomainRun, result: Plan, path: ParetoPath, episodes: int, seed: int, *,
      deterministic: bool, max_steps: int, record: bool,
      dfa: Dfa | None = None) -> tuple[Simulation, Dfa]:
    return simulate_domain_path(run, result, path, episodes, seed,
                                deterministic=deterministic, max_steps=max_steps,
                                record=record, dfa=dfa)
