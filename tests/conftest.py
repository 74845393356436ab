"""Shared test settings."""

# moprl first: importing it pins the numerics (moprl.numerics) before matplotlib below
# loads numpy, as the command line does
import moprl  # noqa: F401  isort: skip

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")
settings.register_profile("ci", max_examples=200, deadline=None)
settings.register_profile("dev", max_examples=60, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

# the optimum cache (moprl.learning.store.optimum_cache_dir) of a test session is its
# own: tests never read or fill the user's cache
# (and of the record of written outputs, moprl.io); removed when the session ends
_CACHE = tempfile.mkdtemp(prefix="moprl-test-cache-")
os.environ["MOPRL_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)


@pytest.fixture(scope="session")
def tiny_run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run of two four-room subtasks (``start->d1``, ``d1->p``), trained briefly
    (256 steps, 20 estimation episodes); shared by the tests that only read it. Tests
    that change it take :func:`tiny_run` (a copy)."""
    pytest.importorskip("stable_baselines3")
    from moprl.learning.train import train_run
    from moprl.subtasks import builtin_set
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = [s for s in builtin_set("four-rooms/small", world)
            if s.name in ("start->d1", "d1->p")]
    out = tmp_path_factory.mktemp("tiny") / "run"
    train_run(world, subs, out, steps=256, episodes=20, workers=1, seed=0)
    return out


@pytest.fixture
def tiny_run(tiny_run_dir: Path, tmp_path: Path) -> Path:
    """A fresh copy of :func:`tiny_run_dir` that a test may change."""
    out = tmp_path / "run"
    shutil.copytree(tiny_run_dir, out, ignore=shutil.ignore_patterns(".moprl.lock"))
    return out
