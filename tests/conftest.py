"""Shared test settings."""

import atexit
import os
import shutil
import tempfile

import matplotlib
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
