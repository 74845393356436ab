"""Domains by name: the built-in ones and a user's through a Python entry point.

The command line names a domain the way Gymnasium's ``entry_point`` names an
environment: a built-in name (``rooms16``, ``rooms16-blocked``, ``rooms9``: the rooms
layouts of :mod:`moprl.domains.rooms`, with adjacent-room subtasks unless
``longest`` says otherwise, as docs/rooms.md's benchmark trains them;
``pointmaze-umaze``, ``pointmaze-medium``, ``pointmaze-large``: PointMaze's maps,
:mod:`moprl.domains.pointmaze`, with the robotics extra) or
``package.module:factory``, a function (or
class) that returns a :class:`~moprl.domains.base.Domain`. The factory's keyword
arguments come from ``--domain-arg KEY=VALUE`` (each value read as a TOML value:
``longest=2`` is a number, ``only=["c00->c01"]`` a list, a bare word a string) or a
TOML file of them (``--domain-args FILE``).

A :class:`DomainSource` (the name and the arguments) is recorded in the run it
trains, so that ``moprl plan RUN`` rebuilds the domain from the run alone. A run of a
built-in domain needs nothing else. A run that names an entry point is opened only
when the caller names the same entry point again (``--domain``): moprl never imports
code because a file names it, as it never unpickles.
"""

from __future__ import annotations

import importlib
import inspect
import math
import re
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from moprl.domains.base import Domain, DomainError

#: ``package.module:factory`` (dotted module path, one attribute name, or a dotted one).
ENTRY_POINT = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")



def builtin_domains() -> dict[str, str]:
    """The built-in domain names with one line about each."""
    from moprl.domains.pointmaze import DESCRIPTIONS
    from moprl.domains.rooms import LAYOUT_DESCRIPTIONS

    return {**LAYOUT_DESCRIPTIONS, **DESCRIPTIONS}


def named_tasks(spec: str) -> dict[str, str]:
    """The tasks a built-in domain names, as finite-trace LTL: DiRL's ``phi1`` ..
    ``phi5`` on both 16-room layouts (they name rooms the 9 rooms do not have), the
    large PointMaze's ``phi1`` .. ``phi5`` (:data:`moprl.domains.pointmaze.PHI`); none
    for an entry point."""
    if spec == "pointmaze-large":
        from moprl.domains.pointmaze import PHI as MAZE_PHI

        return dict(MAZE_PHI)
    if spec not in ("rooms16", "rooms16-blocked"):
        return {}
    from moprl.domains.rooms import PHI

    return dict(PHI)


def is_domain_name(text: str) -> bool:
    """Whether ``text`` names a domain rather than a grid world: a built-in domain's
    name or an entry point ``package.module:factory``."""
    return text in builtin_domains() or ENTRY_POINT.match(text) is not None


def _json_value(value: Any, where: str) -> Any:
    """``value`` checked to be JSON data (what a manifest can record)."""
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DomainError(f"{where}: {value} is not a finite number")
        return value
    if isinstance(value, list | tuple):
        return [_json_value(v, where) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _json_value(v, where) for k, v in value.items()}
    raise DomainError(f"{where}: a {type(value).__name__} cannot be recorded in a run "
                      "(numbers, strings, booleans, lists and tables only)")


@dataclass(frozen=True)
class DomainSource:
    """Where a domain comes from: what a run records to rebuild it.

    :param spec: a built-in domain's name or an entry point ``package.module:factory``.
    :param args: the factory's keyword arguments (JSON data: numbers, strings,
        booleans, lists, tables).
    """

    spec: str
    args: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.spec, str) or not is_domain_name(self.spec):
            raise DomainError(f"domain {self.spec!r}: neither a built-in domain "
                              f"({', '.join(builtin_domains())}) nor an entry point "
                              "package.module:factory")
        object.__setattr__(self, "args", {str(k): _json_value(v, f"--domain-arg {k}")
                                          for k, v in dict(self.args).items()})

    @property
    def builtin(self) -> bool:
        """Whether it is one of moprl's own domains (opened from a run without asking)."""
        return self.spec in builtin_domains()

    def to_json(self) -> dict[str, Any]:
        """The manifest's ``source`` entry."""
        return {"spec": self.spec, "args": dict(self.args)}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> DomainSource:
        """The inverse of :meth:`to_json`.

        :raises DomainError: naming ``where`` when ``doc`` is not one.
        """
        if not isinstance(doc, dict) or not isinstance(doc.get("spec"), str) \
                or not isinstance(doc.get("args", {}), dict):
            raise DomainError(f"{where}: source must be {{\"spec\": NAME, \"args\": {{...}}}}")
        try:
            return cls(doc["spec"], doc.get("args", {}))
        except DomainError as e:
            raise DomainError(f"{where}: {e}") from None

    def describe(self) -> str:
        """``spec`` with its arguments, as a command line would give them."""
        args = " ".join(f"--domain-arg {k}={_toml_value(v)}" for k, v in self.args.items())
        return f"{self.spec} {args}".strip()


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def parse_domain_args(items: Iterable[str], file: str | Path | None = None) -> dict[str, Any]:
    """The factory's keyword arguments from ``KEY=VALUE`` strings (each value a TOML
    value, else the text itself) on top of a TOML file's table.

    :raises DomainError: for an item without ``=``, a key that is not a name, or a
        file that cannot be read.
    """
    out: dict[str, Any] = {}
    if file is not None:
        try:
            text = Path(file).read_text(encoding="utf-8")
        except OSError as e:
            raise DomainError(f"--domain-args {file}: cannot be read "
                              f"({e.strerror or e})") from None
        try:
            out.update(tomllib.loads(text))
        except tomllib.TOMLDecodeError as e:
            raise DomainError(f"--domain-args {file}: not TOML ({e})") from None
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise DomainError(f"--domain-arg {item!r}: give KEY=VALUE (KEY a Python name)")
        try:
            out[key] = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = raw.strip()
    return out


def _builtin_factory(name: str) -> Callable[..., Domain]:
    from moprl.domains.pointmaze import MAZES, PointMazeDomain
    from moprl.domains.rooms import LAYOUTS, RoomsDomain

    if name in MAZES:
        maze = MAZES[name]

        def make_maze(steps_per_cell: int = 40, arrive_speed: float = 2.5,
                      only: list[str] | None = None, map_free: bool = False) -> Domain:
            return PointMazeDomain(maze, steps_per_cell=steps_per_cell,
                                   arrive_speed=arrive_speed, only=only, map_free=map_free)

        return make_maze

    layout = LAYOUTS[name]

    def make(longest: int = 1, max_steps: int = 30, only: list[str] | None = None,
             chains: list[list[list[int]]] | None = None, map_free: bool = False) -> Domain:
        rooms = None if chains is None else [[_room(r) for r in ch] for ch in chains]
        return RoomsDomain(layout, longest=longest, max_steps=max_steps, only=only,
                           chains=rooms, map_free=map_free)

    return make


def _room(value: Any) -> tuple[int, int]:
    if not isinstance(value, list | tuple) or len(value) != 2 \
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise DomainError(f"chains: a room is [row, column], not {value!r}")
    return (int(value[0]), int(value[1]))


def _entry_point(spec: str) -> Callable[..., Any]:
    module_name, _, attr = spec.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as e:
        raise DomainError(f"domain {spec}: cannot import {module_name!r} ({e})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise DomainError(f"domain {spec}: {module_name} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise DomainError(f"domain {spec}: {attr!r} is a {type(obj).__name__}, not a "
                          "function that returns a domain")
    return obj  # type: ignore[no-any-return]


def make_domain(source: DomainSource) -> Domain:
    """Build the domain ``source`` names.

    :raises DomainError: when the module or factory does not exist, the arguments do
        not fit the factory's signature (the accepted ones named), or the result is
        not a :class:`~moprl.domains.base.Domain`.
    """
    factory = _builtin_factory(source.spec) if source.builtin else _entry_point(source.spec)
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        try:
            signature.bind(**source.args)
        except TypeError as e:
            accepted = [p.name for p in signature.parameters.values()
                        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
            raise DomainError(f"domain {source.spec}: {e} (it takes "
                              f"{', '.join(accepted) or 'no arguments'})") from None
    try:
        domain = factory(**source.args)
    except DomainError as e:
        raise DomainError(f"domain {source.spec}: {e}") from None
    except (TypeError, ValueError) as e:
        raise DomainError(f"domain {source.spec}: {type(e).__name__}: {e}") from None
    if not isinstance(domain, Domain):
        raise DomainError(f"domain {source.spec} returned a {type(domain).__name__}, not a "
                          "domain (moprl.domains.Domain: name, atoms, subtasks, episodes, ...)")
    return domain
