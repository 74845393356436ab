"""A griffe extension for the API reference: Sphinx cross-reference roles become links.

moprl's docstrings follow stable-baselines3's style: ``:param x:`` fields and inline
roles such as ``:class:`Domain``` or ``:func:`~moprl.pipeline.train```. The
mkdocstrings handler parses the fields (``docstring_style: sphinx``) but renders inline
roles literally. This extension runs once griffe has loaded the whole package
(``on_package``, when every member and import is known) and rewrites each docstring's
roles before it is parsed:

* a role whose target is a moprl object becomes the autorefs link
  ``[`Domain`][moprl.domains.base.Domain]``, to the object's *canonical* path (an
  import such as ``moprl.pipeline.train`` is followed to where it is defined, the
  heading the reference renders);
* a role whose target is outside moprl (``numpy.random.Generator``, ``gymnasium.Env``,
  a builtin) becomes code, `` `numpy.random.Generator` ``;
* a private target (``_geo``) becomes code, since the reference leaves private names
  out; a class field documented only in its class's ``:param:`` table links to the
  class;
* a target that names nothing raises, so ``mkdocs build`` stops with the docstring's
  object and the role; a link to a moprl object the reference does not render is caught
  by autorefs, which ``--strict`` turns into an error.

Constants follow Sphinx autodoc's convention, a ``#:`` comment on the lines above the
assignment; griffe reads only string docstrings, so the extension gives each attribute
without one the text of its ``#:`` comment (the reference then lists the constant and a
role can link to it).

Names resolve as Sphinx resolves them: a dotted name starting with ``moprl`` from the
package root; otherwise the first component in the scope of the documented object (its
members, then its class, then its module's members and imports), the rest as members
of that. ``~`` shows the last component only; ``!`` asks for code without a link.

Why this is robust: resolution uses griffe's own object tree (the same one the
reference is rendered from), not text patterns over file paths, so moving an object
breaks the build instead of a link; and the rewrite is idempotent (a rewritten
docstring has no role left), so aliases that share a docstring are safe.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(class|func|mod|meth|attr|data|exc|obj|const):`([^`]+)`")
"""An inline role: its kind and its target (``~`` and ``!`` prefixes included)."""

PACKAGE = "moprl"

EXTERNAL = frozenset({
    "numpy", "np", "scipy", "torch", "gymnasium", "gym", "stable_baselines3", "ray",
    "matplotlib", "rich", "tqdm", "minigrid", "spot", "tomllib", "json", "pathlib",
    "concurrent", "multiprocessing", "os", "signal", "typing", "collections",
    "dataclasses", "enum", "abc", "functools", "itertools", "subprocess", "argparse",
    "hypothesis", "pytest", "tensorboard", "mujoco", "gymnasium_robotics",
    "int", "float", "str", "bool", "bytes", "dict", "list", "tuple", "set", "frozenset",
    "None", "object", "type", "Exception", "ValueError", "KeyError", "TypeError",
    "RuntimeError", "OSError", "KeyboardInterrupt", "NotImplementedError",
})
"""First components that name something outside moprl: rendered as code."""


class UnresolvedRole(griffe.ExtensionError):
    """A role in a moprl docstring names nothing the package defines or imports."""


def _member(obj: griffe.Object | griffe.Alias, parts: list[str]) -> griffe.Object | None:
    """The object reached from ``obj`` by the member names ``parts``, aliases followed."""
    current: Any = obj
    for part in parts:
        if current.is_alias:
            try:
                current = current.final_target
            except (griffe.AliasResolutionError, griffe.CyclicAliasError):
                return None
        members = current.all_members if current.is_class else current.members
        if part not in members:
            return None
        current = members[part]
    if current.is_alias:
        try:
            current = current.final_target
        except (griffe.AliasResolutionError, griffe.CyclicAliasError):
            return None
    return current if isinstance(current, griffe.Object) else None


def resolve(target: str, obj: griffe.Object, package: griffe.Module) -> str | None:
    """The canonical moprl path of a role's ``target`` seen from ``obj``'s docstring.

    :param target: the role's target without ``~``/``!`` (``Domain``,
        ``moprl.pipeline.train``, ``WorldBatch.obstacle_ids``).
    :param obj: the object whose docstring holds the role.
    :param package: the loaded ``moprl`` package.
    :return: the path (``moprl.domains.base.Domain``), or None when the target is
        outside moprl (rendered as code).
    :raises UnresolvedRole: when the target names nothing.
    """
    parts = target.split(".")
    if parts[0] == PACKAGE:
        found = _member(package, parts[1:])
        if found is None:
            raise UnresolvedRole(f"{obj.path}: {target!r} is not in the package")
        return _shown_at(found)
    try:
        head = obj.resolve(parts[0])  # its members, then each enclosing scope's
    except griffe.NameResolutionError:
        if parts[0] in EXTERNAL:
            return None
        raise UnresolvedRole(f"{obj.path}: {target!r} resolves to nothing in its scope") from None
    if head.split(".")[0] != PACKAGE:
        return None
    found = _member(package, [*head.split(".")[1:], *parts[1:]])
    if found is None:
        raise UnresolvedRole(f"{obj.path}: {target!r} ({head}...) names no member")
    return _shown_at(found)


def _shown_at(found: griffe.Object) -> str | None:
    """Where the reference shows ``found``: its own heading, its class's, or nowhere."""
    if any(part.startswith("_") for part in found.path.split(".")):
        return None
    if found.is_attribute and found.docstring is None and found.parent is not None \
            and found.parent.is_class:
        return found.parent.path
    return found.path


def rewrite(text: str, obj: griffe.Object, package: griffe.Module) -> str:
    """``text`` with every inline role replaced by an autorefs link or by code."""

    def replace(match: re.Match[str]) -> str:
        target = match.group(2).strip()
        plain = target.startswith("!")
        short = target.startswith("~")
        target = target.lstrip("!~")
        shown = target.rsplit(".", 1)[-1] if short else target
        if match.group(1) in ("func", "meth") and not shown.endswith(")"):
            shown += "()"
        path = resolve(target, obj, package)
        if path is None or plain:
            return f"`{shown}`"
        return f"[`{shown}`][{path}]"

    return ROLE.sub(replace, text)


def _objects(obj: griffe.Object) -> list[griffe.Object]:
    """``obj`` and every object defined under it (imports and aliases left out)."""
    found = [obj]
    for member in obj.members.values():
        if not member.is_alias and isinstance(member, griffe.Object):
            found.extend(_objects(member))
    return found


def comment_docstring(attr: griffe.Object) -> str | None:
    """The ``#:`` comment block right above ``attr``'s assignment, or None."""
    if attr.lineno is None or attr.filepath is None or isinstance(attr.filepath, list):
        return None
    collection = attr.lines_collection  # griffe.LinesCollection: no .get()
    lines = collection[attr.filepath] if attr.filepath in collection else []  # noqa: SIM401
    found: list[str] = []
    i = attr.lineno - 2
    while i >= 0 and lines[i].strip().startswith("#:"):
        found.insert(0, lines[i].strip()[2:].strip())
        i -= 1
    return " ".join(found) or None


class SphinxRoles(griffe.Extension):
    """Rewrite the inline Sphinx roles of every moprl docstring (see the module)."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader,
                   **kwargs: Any) -> None:
        if pkg.name != PACKAGE:
            return
        objects = _objects(pkg)
        for obj in objects:
            if obj.is_attribute and obj.docstring is None:
                text = comment_docstring(obj)
                if text is not None:
                    obj.docstring = griffe.Docstring(
                        text, lineno=obj.lineno, parent=obj, parser=loader.docstring_parser,
                        parser_options=loader.docstring_options)
        for obj in objects:
            if obj.docstring is not None and ROLE.search(obj.docstring.value):
                obj.docstring.value = rewrite(obj.docstring.value, obj, pkg)
                obj.docstring.__dict__.pop("parsed", None)
