"""The API reference: the griffe extension that turns the docstrings' Sphinx roles into
links (docs/_ext/sphinx_roles.py), and the pages that list every public module (a
link to a module no page renders fails the strict build)."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

griffe = pytest.importorskip("griffe", reason="the docs extra (pip install -e '.[docs]')")

ROOT = Path(__file__).resolve().parents[1]


def _extension() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sphinx_roles",
                                                  ROOT / "docs/_ext/sphinx_roles.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["sphinx_roles"] = module
    spec.loader.exec_module(module)
    return module


ROLES = _extension()


@pytest.fixture(scope="module")
def package() -> Any:
    return griffe.load("moprl", search_paths=[str(ROOT / "src")], docstring_parser="sphinx",
                       extensions=griffe.load_extensions(ROLES.SphinxRoles))


def _at(package: Any, path: str) -> Any:
    return package.modules_collection[path] if path in package.modules_collection \
        else package[path.removeprefix("moprl.")]


def test_no_role_is_left_in_any_docstring(package: Any) -> None:
    left = [(o.path, m.group(0)) for o in ROLES._objects(package) if o.docstring
            for m in ROLES.ROLE.finditer(o.docstring.value)]
    assert left == []


def test_roles_become_links_to_canonical_paths(package: Any) -> None:
    doc = _at(package, "moprl.domains").docstring.value
    assert "[`moprl.domains.base`][moprl.domains.base]" in doc
    assert "[`Domain`][moprl.domains.base.Domain]" in doc  # ~ shows the last part
    obj = _at(package, "moprl.pipeline")
    # an import is followed to where it is defined (the heading the reference shows)
    assert ROLES.rewrite(":func:`plan`", obj, package) \
        == "[`plan()`][moprl.planning.planner.plan]"
    assert ROLES.rewrite(":meth:`~moprl.planning.planner.Plan.safest`", obj, package) \
        == "[`safest()`][moprl.planning.planner.Plan.safest]"


def test_outside_private_and_plain_targets_are_code(package: Any) -> None:
    obj = _at(package, "moprl.learning.ppo")
    assert ROLES.rewrite(":class:`~numpy.random.Generator`", obj, package) == "`Generator`"
    assert ROLES.rewrite(":class:`int`", obj, package) == "`int`"
    # imported from outside moprl: code, not a link to nowhere
    assert ROLES.rewrite(":class:`BaseFeaturesExtractor`", obj, package) \
        == "`BaseFeaturesExtractor`"
    assert ROLES.rewrite(":class:`_ActionScorer`", obj, package) == "`_ActionScorer`"
    assert ROLES.rewrite(":class:`!OneHotCrop`", obj, package) == "`OneHotCrop`"


def test_a_field_documented_by_its_class_links_to_the_class(package: Any) -> None:
    obj = _at(package, "moprl.experiments.reproduce")
    assert ROLES.rewrite(":attr:`Budget.curve_steps`", obj, package) \
        == "[`Budget.curve_steps`][moprl.experiments.reproduce.Budget]"


def test_unknown_targets_stop_the_build(package: Any) -> None:
    obj = _at(package, "moprl.pipeline")
    with pytest.raises(ROLES.UnresolvedRole, match="NoSuchThing"):
        ROLES.rewrite(":class:`NoSuchThing`", obj, package)
    with pytest.raises(ROLES.UnresolvedRole, match=r"moprl\.pipeline\.nothing"):
        ROLES.rewrite(":func:`moprl.pipeline.nothing`", obj, package)
    with pytest.raises(ROLES.UnresolvedRole, match=r"Plan\.no_such_method"):
        ROLES.rewrite(":meth:`~moprl.planning.planner.Plan.no_such_method`", obj, package)


def test_hash_colon_comments_document_constants(package: Any) -> None:
    doc = _at(package, "moprl.io.MAX_INPUT_BYTES").docstring
    assert doc is not None and "MOPRL_MAX_INPUT_BYTES" in doc.value
    assert doc.parser is not None  # parsed like any docstring (its roles too)


def test_every_public_module_has_a_page() -> None:
    shown = {m for page in (ROOT / "docs/api").glob("*.md")
             for m in re.findall(r"^::: (\S+)", page.read_text(), re.M)}
    modules = set()
    for path in (ROOT / "src/moprl").rglob("*.py"):
        parts = path.relative_to(ROOT / "src").with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts) or parts[:2] == ("moprl", "cli"):
            continue
        modules.add(".".join(parts))
    assert sorted(modules - shown - {"moprl"}) == []
