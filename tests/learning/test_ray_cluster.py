"""Training on a real two-node Ray cluster (``ray start --head`` and a second node
started with ``ray start --address``, both on this machine, each with one CPU): the
run directory ends as the local backend's (weights hashes, statistics), and a
worker node killed mid-run loses no finished subtask; the rerun completes the rest.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from moprl.learning.train import train_run
from moprl.subtasks import load_subtasks
from moprl.world import load_world

RAY = str(Path(sys.executable).parent / "ray")
#: A custom resource only the second node has: it names that node's raylet.
WORKER_RESOURCE = "moprl_test_worker_node"
STEPS, EPISODES, SEED = 512, 40, 3
CONFIG = "group = 2\n"  # ten jobs of two subtasks: several finish before the kill


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ray(*args: str, timeout: float = 120) -> None:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    subprocess.run([RAY, *args], check=True, timeout=timeout, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.fixture
def cluster(tmp_path_factory: pytest.TempPathFactory,
            monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A head node and a worker node (one CPU each); stopped afterwards.

    The cluster runs with Ray's token authentication, as a user's cluster does (the
    default for every cluster since Ray 2.61; older Rays ignore the two variables):
    the nodes, the drivers and every child process of the test share one token
    through the environment."""
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
    port = _free_port()
    address = f"127.0.0.1:{port}"
    temp = tmp_path_factory.mktemp("ray")
    try:
        _ray("start", "--head", f"--port={port}", "--num-cpus=1", "--include-dashboard=false",
             "--disable-usage-stats", f"--temp-dir={temp}")
        _ray("start", f"--address={address}", "--num-cpus=1",
             f"--resources={json.dumps({WORKER_RESOURCE: 1})}")
        yield address
    finally:
        subprocess.run([RAY, "stop", "--force"], timeout=120, check=False,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _nodes(address: str) -> int:
    """The number of live nodes of the cluster (asked from a child process)."""
    code = (f"import ray; ray.init(address={address!r}, log_to_driver=False); "
            "print('moprl-nodes', sum(n['Alive'] for n in ray.nodes()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    # Ray may print its own warnings (lagging heartbeats, ...) to stdout: read our line only
    counts = [line.split()[1] for line in out.stdout.splitlines()
              if line.startswith("moprl-nodes ")]
    assert counts, f"no node count in the child's output: {out.stdout!r}"
    return int(counts[-1])


def _train_cmd(out: Path, address: str, config: Path) -> list[str]:
    return [sys.executable, "-m", "moprl", "train", "four-rooms", "--subtasks", "small",
            "--steps", str(STEPS), "--episodes", str(EPISODES), "--seed", str(SEED),
            "--config", str(config), "--no-optimum", "--backend", "ray",
            "--ray-address", address, "--out", str(out)]


def _entries(run: Path) -> dict[str, tuple[Any, str]]:
    """subtask -> (statistics, weights hash) of a run directory's manifest."""
    try:
        doc = json.loads((run / "manifest.json").read_text())
    except (OSError, ValueError):
        return {}
    return {name: (stats, doc["weights"][name]["sha256"])
            for name, stats in doc.get("statistics", {}).items()}


def _worker_raylet() -> int:
    """The pid of the second node's raylet (the one that holds the custom resource)."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = (Path("/proc") / pid / "cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"raylet" in cmd.split(b" ")[0] and WORKER_RESOURCE.encode() in cmd:
            return int(pid)
    raise AssertionError("the worker node's raylet is not running")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_two_node_cluster_equals_local_and_survives_a_lost_node(
        cluster: str, tmp_path: Path) -> None:
    address = cluster
    assert _nodes(address) == 2
    config = tmp_path / "group.toml"
    config.write_text(CONFIG)
    from moprl.learning.config import PpoConfig

    world = load_world("four-rooms")
    subs = load_subtasks("four-rooms/small", world)
    local = tmp_path / "local"
    train_run(world, subs, local, STEPS, EPISODES, 1, seed=SEED,
              config=PpoConfig.resolve("default", str(config), {}))
    expected = _entries(local)
    assert len(expected) == len(subs)

    # the whole run on the cluster: the same run directory as the local backend's
    whole = tmp_path / "cluster"
    subprocess.run(_train_cmd(whole, address, config), check=True, timeout=600,
                   stdout=subprocess.DEVNULL)
    assert _entries(whole) == expected
    assert sorted(p.name for p in (whole / "policies").iterdir()) == \
        sorted(p.name for p in (local / "policies").iterdir())

    # the worker node dies mid-run: what finished stays, a rerun completes the rest
    broken = tmp_path / "broken"
    proc = subprocess.Popen(_train_cmd(broken, address, config),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while len(_entries(broken)) < 2 and proc.poll() is None:
            assert time.monotonic() < deadline, "no job finished on the cluster"
            time.sleep(0.05)
        before = _entries(broken)
        assert 0 < len(before) < len(subs), "the kill must come mid-run"
        os.kill(_worker_raylet(), signal.SIGKILL)
        proc.wait(timeout=600)  # Ray retries the lost jobs on the head, or the run fails
    finally:
        if proc.poll() is None:
            proc.kill()
    after = _entries(broken)
    assert all(after[name] == entry for name, entry in before.items())
    deadline = time.monotonic() + 180  # the head notices a dead node within a minute
    while _nodes(address) != 1:
        assert time.monotonic() < deadline, "the killed node is still alive"
        time.sleep(2)
    subprocess.run(_train_cmd(broken, address, config), check=True, timeout=600,
                   stdout=subprocess.DEVNULL)
    assert _entries(broken) == expected
