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
    # the Ray workers got the pinned numerics through their runtime_env
    from moprl.learning.store import load_manifest

    assert load_manifest(tmp_path / "ray").numerics == load_manifest(tmp_path / "local").numerics


def test_a_shipped_job_writes_what_a_local_job_writes(tmp_path: Path) -> None:
    """The Ray task's body without Ray: it trains in a scratch folder and returns its
    files; written into the run directory they are the local job's, byte for byte."""
    from moprl.learning.config import PpoConfig
    from moprl.learning.train import make_jobs, run_job, run_shipped, write_shipped

    world = load_world("four-rooms")
    subs = [s for s in generate(world) if s.name in ("d3->d4", "d4->d3")]
    local, shipped = tmp_path / "local", tmp_path / "shipped"
    local.mkdir()
    shipped.mkdir()
    cfg = PpoConfig()
    (job,) = make_jobs(world, subs, subs, steps=256, episodes=20, seed=2, config=cfg,
                       out=local)
    expected = run_job(job)
    results, files = run_shipped(
        make_jobs(world, subs, subs, steps=256, episodes=20, seed=2, config=cfg,
                  out=shipped)[0], {})
    assert [r["statistics"] for r in results] == [r["statistics"] for r in expected]
    assert [r["weights"] for r in results] == [r["weights"] for r in expected]
    assert not any(shipped.iterdir())  # nothing written on the "node" side
    write_shipped(shipped, files)
    for rel in files:
        assert (shipped / rel).read_bytes() == (local / rel).read_bytes(), rel
    assert {p.relative_to(local).as_posix() for p in local.rglob("*") if p.is_file()} \
        == set(files)
    with pytest.raises(Exception, match="outside the run directory"):
        write_shipped(shipped, {"../escape.txt": b"x"})
    assert not (tmp_path / "escape.txt").exists()


@pytest.mark.parametrize("address", ["garbage", "", "http://x", "host:99999", "a b:1"])
def test_a_malformed_ray_address_is_refused_before_anything_is_written(
        address: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from moprl.cli import main

    out = tmp_path / "run"
    assert main(["train", "four-rooms", "--subtasks", "small", "--backend", "ray",
                 "--ray-address", address, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "ray_address must be HOST:PORT" in err and repr(address) in err
    assert "Traceback" not in err and not out.exists()
    import threading  # refused before the exact optima start in the background

    assert not any(t.name == "moprl-background" for t in threading.enumerate())


def test_an_unreachable_ray_address_is_named_within_seconds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket
    import time

    from moprl.cli import main

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "run"
    t0 = time.monotonic()
    assert main(["train", "four-rooms", "--subtasks", "small", "--backend", "ray",
                 "--ray-address", f"127.0.0.1:{port}", "--out", str(out)]) == 2
    assert time.monotonic() - t0 < 10
    err = capsys.readouterr().err
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in err
    assert not out.exists()
