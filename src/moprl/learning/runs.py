"""Every trained run behind one type: :class:`TrainedRun` and :func:`load_run` (torch-free).

A run is a directory of trained subtask policies with their estimates. A grid
world's run (:class:`~moprl.learning.store.Run`) carries its world in its manifest;
any other domain's (:class:`~moprl.learning.domain_run.DomainRun`) the source its
domain is rebuilt from. Both are a :class:`TrainedRun`: its domain, its estimates,
its map if it has one. What the planner and the controller do with a run (measure
its pairs, build its model, simulate a path) is :mod:`moprl.control.runs`', one
function each, which picks the grid's batched implementation
(:class:`~moprl.world.core.WorldBatch`, worker processes) for a grid run and the
:class:`~moprl.domains.base.Domain` protocol's for any other: :mod:`moprl.pipeline`,
the report and the command line never ask which kind of run they hold. A run with
a map (``world`` not ``None``) can also be drawn and animated.

:func:`load_run` opens any run directory, the 0.1 grid runs included.
"""

from __future__ import annotations

from collections.abc import Sized
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from moprl.domains.base import Domain
from moprl.learning.domain_run import is_domain_run, open_domain_run
from moprl.learning.store import RunError, SubtaskStats, load_grid_run

if TYPE_CHECKING:
    from moprl.domains.registry import DomainSource
    from moprl.world.spec import World

__all__ = ["TrainedRun", "load_run"]


class TrainedRun(Protocol):
    """What every trained run offers (a grid's :class:`~moprl.learning.store.Run`,
    any domain's :class:`~moprl.learning.domain_run.DomainRun`).

    :ivar path: the run directory.
    :ivar statistics: per finished subtask, its estimate (success, mean cost in
        steps, episodes, greedy or sampled, step cap).
    """

    path: Path
    statistics: dict[str, SubtaskStats]

    @property
    def domain(self) -> Domain:
        """The domain the run was trained on (a grid's is a
        :class:`~moprl.domains.grid.GridDomain` view of its world)."""
        ...

    @property
    def world(self) -> World | None:
        """The grid world when the run has a map (drawing, animations, the
        obstacle-free shortest cost); ``None`` for any other domain."""
        ...

    @property
    def subtasks(self) -> Sized:
        """The run's subtasks (a grid's specs in order, a domain's by name)."""
        ...

    @property
    def conditioned_costs(self) -> bool:
        """Whether the planner takes a subtask's cost after its predecessor from the
        pair measurement (as it takes its success), not from its fresh estimate."""
        ...

    def stats_pairs(self) -> dict[str, tuple[float, float]]:
        """Per subtask with an estimate: (success, mean cost); never completed: (0, 0)."""
        ...

    def completion_letters(self) -> dict[str, frozenset[str]]:
        """Per subtask whose completion letter was measured, that letter (the grid's
        are known from its map: none)."""
        ...

    @property
    def source(self) -> DomainSource | None:
        """Where the domain comes from (a built-in name or an entry point and its
        arguments); ``None`` for a grid run (it carries its world) or a domain handed
        over in Python."""
        ...

    def training_settings(self) -> dict[str, Any]:
        """The training settings as recorded (steps per subtask, episodes, seed, ...)."""
        ...

    def learner_settings(self) -> dict[str, Any]:
        """The learner settings as recorded (``PpoConfig.to_json``)."""
        ...


def load_run(path: str | Path, domain: str | None = None) -> TrainedRun:
    """Any run directory: a grid's (:func:`~moprl.learning.store.load_grid_run`, the
    0.1 format included) or a domain's, whose domain is rebuilt from the source it
    records (:func:`~moprl.learning.domain_run.load_domain_run`).

    :param path: the run directory.
    :param domain: the entry point ``package.module:factory`` of a run trained on a
        user's domain: such a run is opened only when it is named here (moprl imports
        no code because a file names it; the arguments are the run's); a built-in
        domain or a grid run needs nothing.
    :raises RunError: when there is no run, its manifest is malformed, it records no
        source (a domain built in Python: open it with ``load_domain_run(domain,
        path)``), it names an entry point other than ``domain``, or its domain cannot
        be built or differs from the one it was trained on.
    """
    p = Path(path)
    if is_domain_run(p):
        return open_domain_run(p, domain)
    if domain is not None:
        raise RunError(f"{p}: a grid run; a domain entry point opens only a domain's run")
    return load_grid_run(p)
