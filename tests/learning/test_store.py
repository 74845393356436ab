"""The typed run manifest: a lossless round trip, changes only by copying, checks."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from moprl.learning.store import (
    Manifest,
    RunError,
    SubtaskStats,
    WeightsRecord,
    load_manifest,
    write_manifest,
)
from moprl.subtasks import generate
from moprl.world import load_world

WORLD = load_world("four-rooms")
SUBS = generate(WORLD)[:2]


def _doc() -> dict[str, object]:
    doc = Manifest.new(WORLD, SUBS).to_json()
    doc.update({
        "statistics": {SUBS[0].name: {"success": 0.9, "cost": 8.5, "cost_std": 1.0,
                                      "episodes": 600, "successes": 540,
                                      "deterministic": True, "max_steps": 100}},
        "weights": {SUBS[0].name: {"file": "policies/a.safetensors", "sha256": "ab" * 32}},
        "config": {"steps": 5000, "episodes": 600, "seed": 0, "ppo": {"n_envs": 16}},
        "seeds": {"run": 0, "subtasks": {SUBS[0].name: 7}},
        "hyperparameters": {"n_envs": 16}, "versions": {"moprl": "0.1.0"},
        "timing": {SUBS[0].name: {"train": 1.5, "estimate": 0.25}},
        "optimum": {"max_steps": 100, "subtasks": {SUBS[0].name: None}},
        "note": "kept as it is"})  # a key this version does not know
    return doc


def test_round_trip_is_lossless(tmp_path: Path) -> None:
    doc = _doc()
    m = Manifest.from_json(doc)
    assert m.to_json() == doc and list(m.to_json()) == list(doc)  # same keys, same order
    assert m.statistics[SUBS[0].name].successes == 540
    assert m.weights[SUBS[0].name] == WeightsRecord("policies/a.safetensors", "ab" * 32)
    (tmp_path / "run").mkdir()
    write_manifest(tmp_path / "run", m)
    assert json.loads((tmp_path / "run" / "manifest.json").read_text()) == doc
    assert load_manifest(tmp_path / "run") == m
    assert (tmp_path / "run" / "manifest.backup.json").read_text() == \
        (tmp_path / "run" / "manifest.json").read_text()


def test_changes_make_new_manifests() -> None:
    m = Manifest.from_json(_doc())
    name = SUBS[1].name
    stats = SubtaskStats(0.5, 10.0, 2.0, 600, 300, False, 100)
    more = m.with_result(name, stats, WeightsRecord("policies/b.safetensors", "cd" * 32),
                         {"train": 2.0, "estimate": 0.5})
    assert name not in m.statistics and name not in m.weights  # the original is unchanged
    assert more.statistics[name] == stats and more.timing is not None
    assert set(more.timing) == {SUBS[0].name, name}
    less = more.without(SUBS[0].name)
    assert set(less.statistics) == set(less.weights) == {name}
    assert more.with_optimum({"max_steps": 50}).to_json()["optimum"] == {"max_steps": 50}


@pytest.mark.parametrize(("key", "value", "message"), [
    ("world", "four-rooms", "world must be an object"),
    ("subtasks", {"a": 1}, "subtasks must be a list"),
    ("weights", {"a": {"file": "x"}}, "need a file and a sha256"),
    ("statistics", {"a": {"cost": 1}}, "need numeric success"),
    ("timing", [1, 2], "timing must be an object"),
])
def test_malformed_parts_are_refused(key: str, value: object, message: str) -> None:
    doc = _doc()
    doc[key] = value
    with pytest.raises(RunError, match=message):
        Manifest.from_json(doc, "m.json")


def test_a_damaged_weights_entry_fails_only_where_used(tmp_path: Path) -> None:
    """load_run still loads a run whose weights record of one subtask is damaged;
    only using that subtask's weights fails, with a message."""
    from moprl.learning.store import load_grid_run, verify_weights

    doc = _doc()
    doc["weights"] = {SUBS[0].name: {"file": "policies/a.safetensors"}}  # no sha256
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "manifest.json").write_text(json.dumps(doc))
    run = load_grid_run(run_dir)
    assert run.manifest is not None and run.manifest.damaged_weights == (SUBS[0].name,)
    assert run.statistics[SUBS[0].name].successes == 540
    with pytest.raises(RunError, match="no weights recorded"):
        verify_weights(run.path, SUBS[0].name, run.manifest)


def test_optima_are_cached_by_world_subtask_and_cap(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A second computation reads every optimum back from the cache (no solve), a
    damaged entry is solved again and rewritten, another cap or world is another
    entry, and ``cache=None`` neither reads nor writes."""
    import moprl.subtasks.optimal as optimal
    from moprl.learning.store import compute_optima
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    world = load_world("l-shape")
    subs = load_subtasks(None, world)[:3]
    calls: list[str] = []
    real = optimal.optimum

    def counting(w: Any, s: Any, cap: int, *args: Any, **kw: Any) -> Any:
        calls.append(s.name)
        return real(w, s, cap, *args, **kw)

    monkeypatch.setattr(optimal, "optimum", counting)  # the store imports it when solving
    cache = tmp_path / "optima"
    first = compute_optima(world, subs, 40, cache)
    assert len(calls) == 3 and len(list(cache.glob("*.json"))) == 3
    assert all(v is not None and 0.9 < v.success <= 1.0 for v in first.values())
    again = compute_optima(world, subs, 40, cache)
    assert again == first and len(calls) == 3
    entry = sorted(cache.glob("*.json"))[0]
    entry.write_text('{"optimum": {"success": "pickle me"}}')
    assert compute_optima(world, subs, 40, cache) == first and len(calls) == 4
    assert json.loads(entry.read_text())["optimum"] is not None
    shorter = compute_optima(world, subs, 5, cache)
    assert len(calls) == 7 and len(list(cache.glob("*.json"))) == 6
    assert any(shorter[n] != first[n] for n in first)
    compute_optima(world, subs, 40, None)
    assert len(calls) == 10 and len(list(cache.glob("*.json"))) == 6
    # the key covers the whole world file, the subtask and the cap
    from moprl.learning.store import _optimum_key
    from moprl.world.spec import loads_world

    other = loads_world(world.to_toml().replace("L-shaped", "L-shaped (edited)"))
    keys = {_optimum_key(w, s, c, 10) for w in (world, other) for s in subs[:2]
            for c in (40, 41)}
    assert len(keys) == 8


def test_optimum_cache_location(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from moprl.learning.store import optimum_cache_dir

    monkeypatch.setenv("MOPRL_CACHE_DIR", str(tmp_path))
    assert optimum_cache_dir() == tmp_path / "optima"
    monkeypatch.setenv("MOPRL_CACHE_DIR", "")
    assert optimum_cache_dir() is None
    monkeypatch.delenv("MOPRL_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert optimum_cache_dir() == tmp_path / "xdg" / "moprl" / "optima"


def test_optima_with_idle_threads_equal_the_sequential_ones() -> None:
    """Two idle threads solve the same optima, in the subtasks' order, as one; each
    solving thread runs at the lowest priority and the caller's is untouched."""
    import os
    import threading

    import moprl.subtasks.optimal as optimal
    from moprl.learning.store import compute_optima
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    world = load_world("l-shape")
    subs = load_subtasks(None, world)[:4]
    one = compute_optima(world, subs, 30, None)
    seen: dict[int, int] = {}
    real = optimal.optimum

    def noting(*args: Any, **kw: Any) -> Any:
        tid = threading.get_native_id()
        seen[tid] = os.getpriority(os.PRIO_PROCESS, tid)
        return real(*args, **kw)

    before = os.getpriority(os.PRIO_PROCESS, 0)
    mp = pytest.MonkeyPatch()
    with mp.context() as m:
        m.setattr(optimal, "optimum", noting)  # the store imports it when solving
        two = compute_optima(world, subs, 30, None, threads=2, idle=True)
    assert two == one and list(two) == [s.name for s in subs]
    assert seen and set(seen.values()) == {19} and threading.get_native_id() not in seen
    assert os.getpriority(os.PRIO_PROCESS, 0) == before


def test_a_symlinked_lock_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    """A ``.moprl.lock`` that is a symbolic link (or a hard link, FIFO or large file)
    is refused with a message; the file it leads to keeps its content."""
    from moprl.learning.store import LOCK, run_lock

    run = tmp_path / "run"
    run.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (run / LOCK).symlink_to(victim)
    with pytest.raises(RunError, match="symbolic link"), run_lock(run):
        pass
    assert victim.read_text() == "precious\n"
    (run / LOCK).unlink()
    os.link(victim, run / LOCK)  # a hard link to a file outside the run
    with pytest.raises(RunError, match="not a lock file"), run_lock(run):
        pass
    assert victim.read_text() == "precious\n"
    (run / LOCK).unlink()
    os.mkfifo(run / LOCK)
    with pytest.raises(RunError, match="not a lock file"), run_lock(run):
        pass
    (run / LOCK).unlink()
    with run_lock(run):  # a fresh lock works and holds moprl's note
        assert "moprl train (pid" in (run / LOCK).read_text()


def test_default_run_dir() -> None:
    from moprl.learning.store import default_run_dir

    assert str(default_run_dir(WORLD, "four-rooms/small", 3)) == "runs/four-rooms-small-seed3"
    assert str(default_run_dir(WORLD, "/some/where/mine.toml", 0)) == \
        "runs/four-rooms-mine-seed0"
    assert str(default_run_dir(WORLD, None, 1)) == "runs/four-rooms-all-seed1"
