"""Any Gymnasium environment as a domain: :class:`GymDomain`.

The user brings an environment factory and says what the method cannot know:

- a **labelling function** ``label(state) -> atoms``: the atoms true in a state
  (``state`` is a :class:`GymState`: the environment, its last observation and
  info; a labelling function of ``(obs, info)`` is ``lambda s: f(s.obs, s.info)``);
- **named regions**, predicates ``region(state) -> bool``: the places subtasks start
  from and go to, and their operation areas;
- the **subtasks** (:class:`GymSubtask`: start region, goal region, optional area),
  or none: then one subtask per ordered pair of regions the agent can be put in;
- optionally how a policy **observes** a state (default: the observation, flattened),
  which **actions** it may use (a subset of a ``Discrete`` space), how to **place**
  an episode in a region (needed for subtasks that start anywhere but at the
  environment's reset), and which states are **failures** (lava, a crash).

Episodes are ``n`` copies of the environment, each reset with its own seed (or the
fixed ``reset_seed``: a fixed layout) drawn from the batch's seeded Generator, and
stepped one by one for the active episodes (an environment with a batched form of
its own should implement :class:`~moprl.domains.base.Episodes` directly; see
``docs/domains.md``). When an environment terminates or truncates by its own rules,
its episode can go no further: it succeeds if that state completes the subtask (or
the task), and any later step of it is a failure.

Vertex ``start`` (default name ``"start"``) is the state after the environment's
reset; a subtask that starts there needs no ``place``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from moprl.domains.base import (
    Capabilities,
    DomainError,
    Letter,
    SubtaskSpec,
    check_atoms,
    letter_mask,
)


@dataclass(frozen=True)
class GymState:
    """One episode's current state, as the user's functions see it.

    :param env: the environment (``env.unwrapped`` holds its internals).
    :param obs: its last observation.
    :param info: its last info dict.
    """

    env: gym.Env[Any, Any]
    obs: Any
    info: dict[str, Any] = field(default_factory=dict)


Predicate = Callable[[GymState], bool]
Place = Callable[[gym.Env[Any, Any], str, np.random.Generator], tuple[Any, dict[str, Any]]]


@dataclass(frozen=True)
class GymSubtask:
    """A subtask of a :class:`GymDomain`, as the user lists it.

    :param start: the region it starts in (the domain's start vertex: after reset).
    :param goal: the region that completes it.
    :param area: the region it must stay in (``None``: anywhere).
    :param name: its name (default ``"<start>-><goal>"``).
    :param labels: the completion letter. Default: measured, the letter the labelling
        function gives most often where the estimate's episodes complete the subtask
        (a run records the counts; the planner uses it); before the subtask is
        trained, the goal's name if it is an atom.
    :param possible: the atoms that may hold before completion (default: every atom,
        the safe choice; name fewer to let the planner use it under avoid parts).
    :param max_steps: its step cap.
    """

    start: str
    goal: str
    area: str | None = None
    name: str | None = None
    labels: Iterable[str] | None = None
    possible: Iterable[str] | None = None
    max_steps: int = 100


def _flattener(space: spaces.Space[Any]) -> Callable[[GymState], NDArray[np.float32]]:
    """The default ``observe``: the observation as a flat float array; a ``Dict`` or
    ``Tuple`` observation through ``gymnasium.spaces.flatten`` (one-hot for its
    discrete parts), in the space's own order."""
    if isinstance(space, spaces.Dict | spaces.Tuple):
        def flat(state: GymState) -> NDArray[np.float32]:
            return np.asarray(spaces.flatten(space, state.obs), dtype=np.float32)
    else:
        def flat(state: GymState) -> NDArray[np.float32]:
            return np.asarray(state.obs, dtype=np.float32).ravel()
    return flat


def _callable(value: Any, what: str, optional: bool = True) -> None:
    if (value is not None or not optional) and not callable(value):
        raise DomainError(f"{what} must be a function, not {type(value).__name__}")


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def _names(value: Any, what: str) -> frozenset[str]:
    """A collection of atom names (a single string is refused: it is not a set of
    atoms but their characters)."""
    if isinstance(value, str | bytes):
        raise DomainError(f"{what} is the string {value!r}; give a collection of atoms "
                          f"such as {{{value!r}}}")
    try:
        return frozenset(value)
    except TypeError:
        raise DomainError(f"{what} must be a collection of atoms, not "
                          f"{type(value).__name__}") from None


class GymDomain:
    """A Gymnasium environment with a labelling function and named regions.

    :param make_env: builds one environment (called once per parallel episode).
    :param label: the atoms true in a state.
    :param atoms: every atom ``label`` can return.
    :param regions: region name -> membership predicate.
    :param subtasks: the subtasks (default: one per ordered pair of distinct regions,
        from the start and from every region when ``place`` is given; regions named in
        ``areas`` are never a generated subtask's start or goal).
    :param observe: a policy's observation of a state (a float array; default: the
        environment's observation, flattened; a ``Dict`` or ``Tuple`` observation by
        ``gymnasium.spaces.flatten``).
    :param actions: the actions a policy may use, for a ``Discrete`` action space
        (policy action ``i`` is environment action ``actions[i]``); default all.
    :param place: puts a freshly reset environment in a region (returns its
        observation and info); needed for subtasks that do not start at the start.
    :param failure: states that fail an episode (default: none).
    :param reset_seed: seed of every reset (a fixed layout); ``None``: each reset
        gets its own seed from the batch's Generator.
    :param start: the name of the start vertex (the state after reset).
    :param name: the domain's name.
    :param snapshot: a JSON-ready picture of a state (for traces; default ``None``).
    :param distance: an estimate of the steps from a state to a subtask's goal
        (for potential-based reward shaping during training; default none).
    :param version: a string you change when the environment changes in a way the
        fingerprint cannot see (it covers the names, settings and the functions' code).
    :param areas: regions that are only operation areas (a room a subtask must stay
        in, not a place to go to): left out of the generated subtasks.

    Everything is checked here, with a message naming the argument: the functions are
    callable, ``atoms`` and ``label``'s result are collections of atom names (not a
    string), ``make_env()`` returns an environment, at the first reset every region
    answers a bool and ``observe`` a finite array, and ``regions``/``subtasks`` are
    not empty.
    """

    capabilities = Capabilities()

    def __init__(self, make_env: Callable[[], gym.Env[Any, Any]], *,
                 label: Callable[[GymState], Iterable[str]], atoms: Sequence[str],
                 regions: Mapping[str, Predicate],
                 subtasks: Sequence[GymSubtask] | None = None,
                 observe: Callable[[GymState], NDArray[Any]] | None = None,
                 actions: Sequence[int] | None = None, place: Place | None = None,
                 failure: Predicate | None = None, reset_seed: int | None = None,
                 start: str = "start", name: str = "gym",
                 snapshot: Callable[[GymState], Any] | None = None,
                 distance: Callable[[GymState, SubtaskSpec], float] | None = None,
                 version: str = "", areas: Iterable[str] = ()) -> None:
        _callable(make_env, "make_env", optional=False)
        _callable(label, "label", optional=False)
        for what, fn in (("observe", observe), ("place", place), ("failure", failure),
                         ("snapshot", snapshot), ("distance", distance)):
            _callable(fn, what)
        if not isinstance(regions, Mapping):
            raise DomainError("regions must map region names to predicates, not "
                              f"{type(regions).__name__}")
        if not regions:
            raise DomainError("regions is empty: subtasks go from region to region, so a "
                              "domain needs at least one (a goal)")
        for key, pred in regions.items():
            if not isinstance(key, str) or not key:
                raise DomainError(f"region names must be non-empty strings, not {key!r}")
            _callable(pred, f"region {key!r}", optional=False)
        if subtasks is not None and (isinstance(subtasks, str | GymSubtask)
                                     or len(subtasks) == 0):
            raise DomainError("subtasks must be a non-empty list of GymSubtask (or None: "
                              "one per ordered pair of regions)")
        self.make_env = make_env
        self.label = label
        self.atoms = check_atoms(atoms)
        self.regions = dict(regions)
        self.areas = _names(areas, "areas")
        unknown = sorted(self.areas - set(self.regions))
        if unknown:
            raise DomainError(f"areas {unknown} are not regions (regions: "
                              f"{', '.join(self.regions)})")
        if start in self.regions:
            raise DomainError(f"{start!r} names the start vertex; no region may have it")
        self.place = place
        self.failure = failure
        self.reset_seed = reset_seed
        self.start = start
        self.name = name
        self.snapshot_fn = snapshot
        self.distance_fn = distance
        self.version = version
        self.letters: tuple[Letter, ...] | None = None
        probe = make_env()
        if not isinstance(probe, gym.Env):
            raise DomainError(f"make_env() returned {type(probe).__name__}, not a "
                              "gymnasium.Env")
        try:
            self.observe_fn = observe or _flattener(probe.observation_space)
            obs, info = probe.reset(seed=reset_seed if reset_seed is not None else 0)
            state = GymState(probe, obs, dict(info))
            self.start_letter: Letter = self._letter(state)
            for key, pred in self.regions.items():
                answer = pred(state)
                if not _is_bool(answer):
                    raise DomainError(f"region {key!r} answered {type(answer).__name__} at "
                                      "the first reset; a region is a predicate: return a "
                                      "bool")
            try:
                example = np.asarray(self.observe_fn(state), dtype=np.float32)
            except (TypeError, ValueError) as e:
                raise DomainError(f"observe could not make a float array of the first "
                                  f"observation ({type(obs).__name__}: {e}); pass "
                                  "observe= to say what a policy sees") from None
            if not np.isfinite(example).all():
                raise DomainError("observe gave NaN or infinite values at the first reset; "
                                  "a policy's observation must be finite")
            space = probe.action_space
        finally:
            probe.close()
        self._obs_space = spaces.Box(-np.inf, np.inf, example.shape, dtype=np.float32)
        if actions is not None:
            if isinstance(actions, str | bytes) or not isinstance(actions, Sequence):
                raise DomainError(f"actions must be a list of environment actions, not "
                                  f"{actions!r}")
            if not isinstance(space, spaces.Discrete):
                raise DomainError("actions= restricts a Discrete action space; this "
                                  f"environment's is {type(space).__name__}")
            bad = [a for a in actions if not space.contains(int(a))]
            if bad or not actions:
                raise DomainError(f"actions {bad or '[]'} are not actions of the environment")
            self._actions: NDArray[np.int64] | None = np.asarray(actions, dtype=np.int64)
            self._action_space: spaces.Space[Any] = spaces.Discrete(len(actions))
        elif isinstance(space, spaces.Discrete):
            # a policy's actions are 0..n-1; a space that starts elsewhere is mapped
            start_at = int(space.start)
            self._actions = (None if start_at == 0 else
                             np.arange(start_at, start_at + int(space.n), dtype=np.int64))
            self._action_space = spaces.Discrete(int(space.n))
        elif isinstance(space, spaces.Box):
            self._actions = None
            self._action_space = space
        else:
            raise DomainError(f"a {type(space).__name__} action space is not supported "
                              "(Discrete or Box)")
        listed = subtasks if subtasks is not None else self._generated()
        for given in listed:
            if not isinstance(given, GymSubtask):
                raise DomainError(f"subtasks must be GymSubtask objects, not "
                                  f"{type(given).__name__}")
        self.subtasks = tuple(self._spec(s) for s in listed)
        #: The subtasks whose completion letter is measured (``labels`` not given).
        self.measured_labels = frozenset(spec.name for spec, given in
                                         zip(self.subtasks, listed, strict=True)
                                         if given.labels is None)
        seen: set[str] = set()
        for spec in self.subtasks:
            if spec.name in seen:
                raise DomainError(f"two subtasks are named {spec.name!r}; give one of them "
                                  "another name with GymSubtask(name=...)")
            seen.add(spec.name)
        if not self.subtasks:
            raise DomainError("no subtask: every region is only an area (areas=)")

    # ------------------------------------------------------------- subtasks
    def _generated(self) -> list[GymSubtask]:
        places = [r for r in self.regions if r not in self.areas]
        starts = [self.start] + (places if self.place is not None else [])
        return [GymSubtask(a, b) for a in starts for b in places if a != b]

    def _spec(self, s: GymSubtask) -> SubtaskSpec:
        name = s.name or f"{s.start}->{s.goal}"
        for what, region in (("goal", s.goal), ("area", s.area)):
            if region is not None and region not in self.regions:
                raise DomainError(f"subtask {name!r}: {what} {region!r} is not a region "
                                  f"(regions: {', '.join(self.regions) or 'none'})")
        if s.start != self.start and s.start not in self.regions:
            raise DomainError(f"subtask {name!r}: start {s.start!r} is neither the start "
                              "vertex nor a region")
        if s.start != self.start and self.place is None:
            raise DomainError(f"subtask {name!r} starts in region {s.start!r}: the domain "
                              "needs a place= function to put an episode there")
        labels = (_names(s.labels, f"subtask {name!r}: labels") if s.labels is not None
                  else frozenset({s.goal}) & frozenset(self.atoms))
        possible = (_names(s.possible, f"subtask {name!r}: possible") if s.possible is not None
                    else frozenset(self.atoms))
        for atom in labels | possible:
            letter_mask(self.atoms, {atom})  # an unknown atom is refused
        return SubtaskSpec(name, s.start, s.goal, labels, possible, None, int(s.max_steps),
                           s.area)

    # ------------------------------------------------------------ interface
    def _letter(self, state: GymState) -> Letter:
        return _names(self.label(state), "label(state)")

    def episodes(self, n: int, seed: int | np.random.Generator | None) -> GymEpisodes:
        """``n`` environments, reset with seeds from ``seed``'s Generator."""
        return GymEpisodes(self, n, seed)

    def observation_space(self, subtask: SubtaskSpec) -> spaces.Box:
        """The ``observe`` function's arrays (float32)."""
        return self._obs_space

    def action_space(self, subtask: SubtaskSpec) -> spaces.Space[Any]:
        """The environment's action space (restricted to ``actions``)."""
        return self._action_space

    def env_actions(self, actions: NDArray[Any]) -> NDArray[Any]:
        """Policy actions -> environment actions."""
        return actions if self._actions is None else self._actions[np.asarray(actions)]

    def fingerprint(self) -> str:
        """SHA-256 over the name, version, atoms, regions, subtasks, settings and the
        code of the user's functions."""
        parts: list[str] = [self.name, self.version, repr(self.atoms), repr(self.reset_seed),
                            self.start, repr(None if self._actions is None
                                             else self._actions.tolist())]
        parts += [json.dumps(s.to_json(), sort_keys=True) for s in self.subtasks]
        fns: list[Any] = [self.make_env, self.label, self.observe_fn, self.place,
                          self.failure, self.distance_fn, *self.regions.values()]
        parts += list(self.regions)
        parts += [_describe(fn) for fn in fns]
        return hashlib.sha256("\0".join(parts).encode()).hexdigest()


_PLAIN = (int, float, str, bool, bytes, type(None))


def _describe(value: Any, depth: int = 0) -> str:
    """A stable description of a user's function: its code, constants, names,
    defaults and the plain values (or functions) it closes over; other objects by
    their type (their state is the ``version`` parameter's business)."""
    if isinstance(value, _PLAIN):
        return repr(value)
    if isinstance(value, tuple | list):
        return "(" + ",".join(_describe(v, depth) for v in value) + ")"
    code = getattr(value, "__code__", None)
    if code is None or depth > 4:
        return type(value).__qualname__
    cells = [c.cell_contents for c in (getattr(value, "__closure__", None) or ())]
    consts = [c for c in code.co_consts if not hasattr(c, "co_code")]
    return "|".join([code.co_code.hex(), repr(consts), repr(code.co_names),
                     _describe(tuple(getattr(value, "__defaults__", None) or ()), depth + 1),
                     _describe(tuple(cells), depth + 1)])


class GymEpisodes:
    """``n`` environments of a :class:`GymDomain` (see the module's docstring).

    :param domain: the domain.
    :param n: number of episodes.
    :param seed: seed of the Generator behind the resets' seeds and placements.
    """

    def __init__(self, domain: GymDomain, n: int,
                 seed: int | np.random.Generator | None) -> None:
        if n < 1:
            raise ValueError("a batch needs at least one episode")
        self.domain = domain
        self.n = n
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.envs = [domain.make_env() for _ in range(n)]
        self.states: list[GymState | None] = [None] * n
        self.ended = np.zeros(n, dtype=bool)
        self._masks = np.zeros(n, dtype=np.uint64)
        self._cache: dict[str, tuple[NDArray[np.bool_], NDArray[np.bool_]]] = {}

    def _set(self, i: int, state: GymState) -> None:
        self.states[i] = state
        self._masks[i] = letter_mask(self.domain.atoms, self.domain._letter(state))
        for _, known in self._cache.values():
            known[i] = False

    def reset(self, at: SubtaskSpec | None = None,
              indices: NDArray[np.int64] | None = None) -> None:
        """Reset the environments (all, or ``indices``), then put them in ``at``'s
        start region when that is not the start vertex."""
        d = self.domain
        idx = range(self.n) if indices is None else np.asarray(indices).tolist()
        for i in idx:
            s = d.reset_seed if d.reset_seed is not None else int(self.rng.integers(2**31 - 1))
            env = self.envs[i]
            obs, info = env.reset(seed=s)
            if at is not None and at.start != d.start:
                if d.place is None:
                    raise DomainError(f"no place= function to start in region {at.start!r}")
                obs, info = d.place(env, at.start, self.rng)
            self.ended[i] = False
            self._set(i, GymState(env, obs, dict(info)))

    def step(self, actions: NDArray[Any], active: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Step the active environments one by one; the failures (a ``failure``
        state, or a step after the environment ended)."""
        d = self.domain
        failed = np.zeros(self.n, dtype=bool)
        env_actions = d.env_actions(np.asarray(actions))
        for i in np.flatnonzero(active).tolist():
            if self.ended[i]:
                failed[i] = True
                continue
            a = env_actions[i]
            env = self.envs[i]
            obs, _, terminated, truncated, info = env.step(a.item() if a.ndim == 0 else a)
            state = GymState(env, obs, dict(info))
            self._set(i, state)
            self.ended[i] = bool(terminated or truncated)
            if d.failure is not None and d.failure(state):
                failed[i] = True
        return failed

    def letters(self) -> NDArray[np.uint64]:
        """The labelling function's letter of each episode's state (as masks)."""
        return self._masks.copy()

    def _state(self, i: int) -> GymState:
        state = self.states[i]
        if state is None:
            raise DomainError("episodes must be reset before they are used")
        return state

    def observe(self, subtask: SubtaskSpec, idx: NDArray[np.int64]) -> NDArray[np.float32]:
        """The ``observe`` function over episodes ``idx``, stacked."""
        fn = self.domain.observe_fn
        shape = self.domain._obs_space.shape
        out = np.empty((len(idx), *shape), dtype=np.float32)
        for j, i in enumerate(np.asarray(idx).tolist()):
            value = np.asarray(fn(self._state(i)), dtype=np.float32)
            if value.shape != shape:
                raise DomainError(f"observe gave an array of shape {value.shape}, at the "
                                  f"first reset {shape}: a policy's observation keeps one "
                                  "shape")
            out[j] = value
        return out

    def _region(self, name: str) -> NDArray[np.bool_]:
        values, known = self._cache.setdefault(
            name, (np.zeros(self.n, dtype=bool), np.zeros(self.n, dtype=bool)))
        pred = self.domain.regions[name]
        for i in np.flatnonzero(~known).tolist():
            values[i] = bool(pred(self._state(i)))
            known[i] = True
        return values.copy()

    def reached(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """Each state is in the goal region."""
        return self._region(subtask.goal)

    def inside(self, subtask: SubtaskSpec) -> NDArray[np.bool_]:
        """Each state is in the area (everywhere without one)."""
        if subtask.area is None:
            return np.ones(self.n, dtype=bool)
        return self._region(subtask.area)

    def distance(self, subtask: SubtaskSpec) -> NDArray[np.float64] | None:
        """The ``distance`` function of every episode's state (``None`` without one)."""
        fn = self.domain.distance_fn
        if fn is None:
            return None
        return np.array([fn(self._state(i), subtask) for i in range(self.n)], dtype=np.float64)

    def snapshot(self, i: int) -> Any:
        """The ``snapshot`` function of episode ``i``'s state (``None`` without one)."""
        fn = self.domain.snapshot_fn
        return None if fn is None else fn(self._state(i))

    def close(self) -> None:
        """Close every environment."""
        for env in self.envs:
            env.close()
