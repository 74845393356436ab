"""Shared test settings."""

import os
import tempfile

import matplotlib
from hypothesis import settings

matplotlib.use("Agg")
settings.register_profile("ci", max_examples=200, deadline=None)
settings.register_profile("dev", max_examples=60, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

# the optimum cache (moprl.learning.store.optimum_cache_dir) of a test session is its
# own: tests never read or fill the user's cache
os.environ["MOPRL_CACHE_DIR"] = tempfile.mkdtemp(prefix="moprl-test-cache-")
