"""The package as users meet it: public API lists, one version, metadata files."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import moprl

ROOT = Path(__file__).resolve().parents[1]
SUBPACKAGES = sorted(m.name for m in pkgutil.iter_modules(moprl.__path__, "moprl.")
                     if m.ispkg)


def test_every_subpackage_exports_its_api() -> None:
    assert len(SUBPACKAGES) >= 12, SUBPACKAGES
    for name in SUBPACKAGES:
        module = importlib.import_module(name)
        exported = getattr(module, "__all__", None)
        assert exported, f"{name} has no __all__"
        assert len(set(exported)) == len(exported), f"{name}: duplicates in __all__"
        for attr in exported:
            assert hasattr(module, attr), f"{name}.__all__ names {attr!r}, which it lacks"
        submodules = {m.name for m in pkgutil.iter_modules(module.__path__)}
        hiding = sorted(a for a in exported if a in submodules
                        and not inspect.ismodule(getattr(module, a)))
        assert not hiding, f"{name}.{hiding} hide the submodules of the same name"
    pipeline = importlib.import_module("moprl.pipeline")
    assert {"plan_task", "evaluate", "run_model"} <= set(pipeline.__all__)
    learning = importlib.import_module("moprl.learning")
    assert learning.load_run is importlib.import_module("moprl.learning.runs").load_run
    assert learning.load_grid_run is importlib.import_module("moprl.learning.store").load_grid_run


def test_public_api_imports_no_torch() -> None:
    code = ("import sys, importlib; [importlib.import_module(m) for m in sys.argv[1:]]; "
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, *SUBPACKAGES, "moprl.pipeline"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert out.strip() == "[]"


def test_one_version() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "moprl.__version__"}
    cff = (ROOT / "CITATION.cff").read_text()
    assert f"\nversion: {moprl.__version__}\n" in cff
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{moprl.__version__}]" in changelog or "## [Unreleased]" in changelog
    from importlib.metadata import version

    assert version("moprl") == moprl.__version__


def test_metadata_files() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    assert any(c.startswith("Operating System :: POSIX") for c in project["classifiers"])
    cff = (ROOT / "CITATION.cff").read_text()
    assert "van Rijn" in cff and "Combining Multi-Objective Planning" in cff
    for extra in ("learn", "test", "dev", "docs"):
        assert extra in project["optional-dependencies"]
    assert not any("ruff" in r or "mypy" in r for r in project["optional-dependencies"]["test"])


@pytest.mark.parametrize("module", ["moprl", "moprl.cli"])
def test_python_dash_m(module: str) -> None:
    proc = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"moprl {moprl.__version__}"
