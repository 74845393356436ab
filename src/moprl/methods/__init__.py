"""Methods: ways to turn a world, tasks and a training budget into controllers.

Every method of the comparison (MOPRL with small or big subtasks, DiRL-style,
SPECTRL-style, flat PPO) implements :class:`Method`: :meth:`Method.train` spends a
budget of environment steps on a world and gives a :class:`Trained`, whose
:meth:`Trained.report` runs the controller for a task and returns its
:class:`~moprl.control.report.PathReport` (``None`` when the method finds no
controller for the task). ``moprl reproduce`` is a loop over :data:`METHODS`; a
new method plugs in here without touching the experiments. A method trains on a
grid world or on any domain (:mod:`moprl.domains`): MOPRL runs on every domain;
the baselines need a grid world (their regions and product policies read the map)
and say so for any other domain.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from moprl.control.report import PathReport
from moprl.domains.base import Domain
from moprl.learning.config import PpoConfig
from moprl.methods.baselines import DirlStyle, ProductPolicy
from moprl.methods.common import grid_world
from moprl.methods.moprl import Moprl
from moprl.world.spec import World

__all__ = ["METHODS", "Method", "Trained", "get", "grid_world", "record"]


class Trained(Protocol):
    """What a method learned: it can run a task as a controller."""

    def report(self, task: str, episodes: int, seed: int) -> PathReport | None:
        """Simulate the controller for ``task`` for ``episodes`` episodes.

        :param seed: the experiment's seed (each method derives its simulation seed
            from it as it always has).
        :return: the report, or ``None`` when no controller satisfies the task.
        """
        ...


class Method(Protocol):
    """A way to solve tasks from a training budget."""

    @property
    def name(self) -> str:
        """The name in records and reports (``"moprl-small"``, ``"dirl"``, ...)."""
        ...

    @property
    def per_task(self) -> bool:
        """Whether a training serves one task only (the baselines: their policies
        depend on the task), or every task of the world (MOPRL)."""
        ...

    @property
    def estimates(self) -> bool:
        """Whether its reports carry a planned estimate worth comparing with the
        measurement (MOPRL's plan)."""
        ...

    def train(self, world: World | Domain, tasks: Sequence[str], steps: int, seed: int, *,
              episodes: int, out: Path, workers: int, config: PpoConfig | None) -> Trained:
        """Train with ``steps`` environment steps per task.

        :param world: a grid world, or any domain (:mod:`moprl.domains`); a method
            that needs what a domain lacks raises :class:`~moprl.errors.MoprlError`
            saying what (:func:`grid_world`).
        :param tasks: the tasks the training serves (one when :attr:`per_task`).
        :param episodes: the controller episodes the experiment will simulate (a
            method sizes its own estimates by it).
        :param out: a folder the method may keep its training in.
        :param workers: worker processes it may use.
        :param config: learner settings (default: the default preset's).
        """
        ...


def record(method: Method, task: str, seed: int, steps: int,
           report: PathReport | None) -> dict[str, Any]:
    """One comparison record: measured success and cost of the controller, its path,
    and for methods with an estimate the plan's estimate and the measured interval."""
    rec: dict[str, Any] = {"method": method.name, "task": task, "seed": seed,
                           "success": 0.0 if report is None else report.measured.success,
                           "cost": None if report is None else report.measured.cost,
                           "train_steps": steps,
                           "path": [] if report is None else list(report.path)}
    if report is not None and method.estimates:
        doc = report.to_json()
        rec["estimated"] = doc["estimated"]
        rec["clopper_pearson"] = doc["clopper_pearson"]
    return rec


def get(name: str, tag: str = "") -> Method:
    """The method called ``name`` (see :data:`METHODS`).

    :param tag: for methods that keep their training in a folder, a suffix of its
        name (e.g. a learning curve's budget), so that trainings do not collide.
    """
    table: dict[str, Method] = {"moprl-small": Moprl("moprl-small", "four-rooms/small", tag),
                                "moprl-big": Moprl("moprl-big", "four-rooms/big", tag),
                                "dirl": DirlStyle(), "spectrl": ProductPolicy("spectrl"),
                                "flat": ProductPolicy("flat")}
    if name not in table:
        raise KeyError(f"unknown method {name!r} (known: {', '.join(METHODS)})")
    return table[name]


#: The methods of the thesis's comparison, in the order of its tables.
METHODS = ("moprl-small", "moprl-big", "dirl", "spectrl", "flat")
