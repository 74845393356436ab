"""The Ray backend runs the same jobs (local 2-CPU Ray instance, tiny budget)."""

from __future__ import annotations

from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from moprl.learning.train import train_run  # noqa: E402
from moprl.subtasks import generate  # noqa: E402
from moprl.world import load_world  # noqa: E402


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_ray_backend_equals_local(tmp_path: Path) -> None:
    world = load_world("four-rooms")
    subs = [s for s in generate(world) if s.name in ("d3->d4", "d4->d3")]
    local = train_run(world, subs, tmp_path / "local", steps=256, episodes=20, workers=1,
                      seed=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = train_run(world, subs, tmp_path / "ray", steps=256, episodes=20,
                           backend="ray", seed=2)
    finally:
        ray.shutdown()
    assert remote.statistics == local.statistics
    assert sorted(remote.trained) == sorted(s.name for s in subs)
