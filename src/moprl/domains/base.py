"""The domain interface: what the method needs from an environment, and nothing more.

A *domain* is an environment the method can work in (the grid worlds, a wrapped
Gymnasium environment, a user's own simulator). Everything above it (learning and
estimation of subtask policies, consecutive-pair measurement, the high-level model,
the controller with its task monitor, the PAC bounds, the experiments) reaches the
environment only through the two protocols of this module:

- :class:`Domain`: the static description: the atoms its letters are made of, the
  subtasks (:class:`SubtaskSpec`), the observation and action spaces of a subtask
  policy, and a factory of episode batches;
- :class:`Episodes`: ``n`` episodes stepped together with numpy arrays: reset
  (at the domain's initial state or at a subtask's start), step with one action per
  episode (only the active ones move), the letter of each episode's current state,
  what a subtask's policy observes, whether each episode is in a subtask's goal
  region and inside its operation area.

A subtask (:class:`SubtaskSpec`) runs from its start region to its goal region
inside its operation area: it succeeds when the goal is reached, fails when the
episode fails (the domain says so: the grid's collision), when the agent leaves the
area, or at the step cap. Its *completion letter* is what holds when it completes,
its *letters before completion* are what may hold on the way: the product rule of
the planner needs both (``docs/design.md``, "The product rule").

Units: a step is one call of :meth:`Episodes.step`; costs are steps. Letters are
bit masks over :attr:`Domain.atoms` (bit ``i`` = atom ``i``), at most 63 atoms.
``docs/domains.md`` is the guide to writing a domain.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.errors import MoprlError

#: A letter: the set of atoms true in a state.
Letter = frozenset[str]

#: Most atoms a domain may have (letters are 64-bit masks).
MAX_ATOMS = 63


class DomainError(MoprlError):
    """A domain or one of its subtasks is not usable as described."""


@dataclass(frozen=True)
class SubtaskSpec:
    """One subtask of a domain, as the method sees it.

    :param name: unique name (the policy's and the plan's).
    :param start: the vertex of the high-level model it starts from (a region's
        name); the domain knows how to put an episode there.
    :param goal: the vertex it ends at (a region's name): reaching that region
        completes the subtask.
    :param labels: the completion letter: the atoms true when it completes.
    :param possible: the atoms that may be true before completion (every subset of
        them may occur), unless ``before`` lists the letters exactly.
    :param before: the exact letters that may occur before completion, or ``None``.
    :param max_steps: the step cap of one execution (the estimate's cap, and the
        controller's cap for this subtask).
    :param area: the name of the operation area (leaving it fails), for messages
        and plots; ``None`` when the subtask may go anywhere.
    """

    name: str
    start: str
    goal: str
    labels: Letter
    possible: Letter = frozenset()
    before: tuple[Letter, ...] | None = None
    max_steps: int = 100
    area: str | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise DomainError("a subtask needs a name")
        if self.max_steps < 1:
            raise DomainError(f"subtask {self.name!r}: max_steps must be at least 1")

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready description (atom lists sorted: the same in every process)."""
        return {"name": self.name, "start": self.start, "goal": self.goal,
                "labels": sorted(self.labels), "possible": sorted(self.possible),
                "before": None if self.before is None
                else sorted(sorted(lt) for lt in self.before),
                "max_steps": self.max_steps, "area": self.area}


@runtime_checkable
class Episodes(Protocol):
    """``n`` episodes of a domain, stepped together (numpy arrays of shape ``(n,)``).

    Episodes that are not *active* in a :meth:`step` do not change. A domain may
    keep any state it likes; the method reads it only through these methods.
    """

    @property
    def n(self) -> int: ...

    def reset(self, at: SubtaskSpec | None = None,
              indices: NDArray[np.int64] | None = None) -> None:
        """Start new episodes (all, or those in ``indices``): at the domain's initial
        state (``at=None``) or at the start of subtask ``at`` (its start region, with
        the rest of the state drawn as the domain does)."""
        ...

    def step(self, actions: NDArray[Any], active: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Apply one action per episode to the active ones; returns, per episode,
        whether it *failed* in this step (the grid: a collision; always ``False``
        for an inactive episode). Time and step counting are the caller's."""
        ...

    def letters(self) -> NDArray[np.uint64]:
        """The letter of each episode's current state: a bit mask over
        :attr:`Domain.atoms` (or, for episodes with a ``letter_of(code) -> Letter``
        method, a code it decodes: any number of atoms)."""
        ...

    def observe(self, subtask: SubtaskSpec, idx: NDArray[np.int64]) -> NDArray[Any]:
        """What ``subtask``'s policy sees in episodes ``idx``: an array of shape
        ``(len(idx), *Domain.observation_space(subtask).shape)``."""
        ...

    def reached(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """Per episode: the current state is in ``subtask``'s goal region."""
        ...

    def inside(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """Per episode: the current state is inside ``subtask``'s operation area."""
        ...

    def snapshot(self, i: int) -> Any:
        """A picture of episode ``i``'s state for animations and traces (any
        JSON-ready value; the grid: the agent's cell and the obstacles' cells)."""
        ...


@runtime_checkable
class Domain(Protocol):
    """An environment the method can work in.

    :attr name: the domain's name (runs and reports carry it).
    :attr atoms: the atoms its letters are made of, in bit order.
    :attr subtasks: the subtasks a run learns.
    :attr start: the high-level model's start vertex (where the controller starts).
    :attr start_letter: the letter of the initial state (a trace's first).
    :attr letters: every letter a state can have, when the domain knows them
        (the task's automaton is then built over exactly those), else ``None``
        (every subset of the task's atoms).
    """

    @property
    def name(self) -> str: ...

    @property
    def atoms(self) -> tuple[str, ...]: ...

    @property
    def subtasks(self) -> tuple[SubtaskSpec, ...]: ...

    @property
    def start(self) -> str: ...

    @property
    def start_letter(self) -> Letter: ...

    @property
    def letters(self) -> tuple[Letter, ...] | None: ...

    def episodes(self, n: int, seed: int) -> Episodes:
        """A batch of ``n`` episodes, its randomness fixed by ``seed``."""
        ...

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """The Gymnasium space of one observation of ``subtask``'s policy (a ``Box``;
        :meth:`Episodes.observe` returns a batch of its elements)."""
        ...

    def action_space(self, subtask: SubtaskSpec) -> Any:
        """The Gymnasium action space of ``subtask``'s policy (``Discrete`` or
        ``Box``)."""
        ...

    def fingerprint(self) -> str:
        """A string that changes whenever the domain's dynamics, regions or subtasks
        change (a run trained on one domain is refused on another)."""
        ...


@dataclass(frozen=True)
class Capabilities:
    """What a domain offers beyond the protocol (each optional).

    :param exact_optimum: the best success any policy reaches can be computed (a
        finite, known model: the grid).
    :param shortest_cost: an obstacle-free shortest cost of a task can be computed
        (the lower end of the cost bound; otherwise the bound uses ``[0, cap]``).
    :param render: it can draw itself.
    """

    exact_optimum: bool = False
    shortest_cost: bool = False
    render: bool = False


def capabilities(domain: Domain) -> Capabilities:
    """A domain's :class:`Capabilities` (its ``capabilities`` attribute, else none)."""
    caps = getattr(domain, "capabilities", None)
    return caps if isinstance(caps, Capabilities) else Capabilities()


def check_atoms(atoms: Sequence[str]) -> tuple[str, ...]:
    """``atoms`` as a tuple, checked: distinct non-empty names, at most :data:`MAX_ATOMS`
    (a single string is refused: ``"goal"`` would be four atoms)."""
    if isinstance(atoms, str | bytes):
        raise DomainError(f"atoms must be a sequence of names, not the string {atoms!r} "
                          f"(for one atom: [{atoms!r}])")
    out = tuple(atoms)
    if len(out) > MAX_ATOMS:
        raise DomainError(f"a domain has at most {MAX_ATOMS} atoms, this one {len(out)}")
    if len(set(out)) != len(out) or not all(isinstance(a, str) and a for a in out):
        raise DomainError("a domain's atoms must be distinct non-empty names")
    return out


def letter_mask(atoms: Sequence[str], letter: Iterable[str]) -> int:
    """The bit mask of ``letter`` over ``atoms`` (atoms not in ``atoms`` are refused)."""
    bit = {a: i for i, a in enumerate(atoms)}
    m = 0
    for a in letter:
        if a not in bit:
            raise DomainError(f"atom {a!r} is not one of the domain's atoms")
        m |= 1 << bit[a]
    return m


def mask_letter(atoms: Sequence[str], mask: int) -> Letter:
    """The letter of a bit mask over ``atoms``."""
    return frozenset(a for i, a in enumerate(atoms) if mask >> i & 1)


@dataclass
class LetterColumns:
    """Per-step map from a domain's letter masks to the columns of a task's DFA
    (each distinct mask converted once).

    :param atoms: the domain's atoms (the masks' bit order).
    :param column: the DFA's column of a letter.
    :param decode: the letter of a code, for episodes whose ``letters()`` are codes
        (their ``letter_of``); default: codes are bit masks over ``atoms``.
    """

    atoms: tuple[str, ...]
    column: Any
    decode: Callable[[int], Letter] | None = None
    _cache: dict[int, int] = field(default_factory=dict)

    def __call__(self, masks: NDArray[np.uint64]) -> NDArray[np.int64]:
        """The DFA column of each mask."""
        u, inv = np.unique(masks, return_inverse=True)
        cols = np.empty(u.size, dtype=np.int64)
        for j, m in enumerate(u.tolist()):
            c = self._cache.get(m)
            if c is None:
                letter = (mask_letter(self.atoms, m) if self.decode is None
                          else self.decode(m))
                c = self._cache[m] = int(self.column(letter))
            cols[j] = c
        out: NDArray[np.int64] = cols[inv.ravel()]
        return out


def subtask_map(domain: Domain) -> Mapping[str, SubtaskSpec]:
    """The domain's subtasks by name (names must be unique)."""
    out: dict[str, SubtaskSpec] = {}
    for s in domain.subtasks:
        if s.name in out:
            raise DomainError(f"two subtasks are named {s.name!r}")
        out[s.name] = s
    return out
