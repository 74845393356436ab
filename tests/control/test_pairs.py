"""Consecutive subtasks measured together, kept in the run, used by the planner."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import moprl.control.pairs as pairs
from moprl.control.pairs import (
    FRESH,
    MEASURING,
    PAIRS_FILE,
    dependent_pairs,
    fresh_success,
    pair_counts,
    pair_success,
)
from moprl.subtasks import builtin_set
from moprl.world import load_world


def test_dependent_pairs_of_the_four_room_set() -> None:
    """A pair is dependent when the second starts at the first's goal and both work
    in a room with obstacles: within each of the three rooms with three waypoints
    every subtask has two successors in its room (12 pairs each), within r3 (two
    doors) one each (2); a pair that changes rooms is independent."""
    world = load_world("four-rooms")
    subs = builtin_set("four-rooms/small", world)
    found = dependent_pairs(world, subs)
    assert len(found) == 3 * 12 + 2 == len(set(found))
    by_name = {s.name: s for s in subs}
    assert all(by_name[a].goal == by_name[b].start for a, b in found)
    assert ("d4->g", "g->d4") in found and ("d1->p", "p->d3") in found
    assert ("start->d1", "d1->p") not in found and ("d2->d4", "d4->g") not in found
    assert dependent_pairs(world, subs, usable=["d4->g"]) == []
    big = builtin_set("four-rooms/big", world)
    assert ("start->p", "p->g") in dependent_pairs(world, big)  # they share r2


def test_the_pair_automaton_never_decides() -> None:
    world = load_world("nine-rooms")
    dfa = pairs._never_deciding()
    letters, _ = world.letter_table
    for lt in letters:
        q = dfa.step(dfa.initial, lt)
        assert q == dfa.initial and not dfa.is_accepting(q) and not dfa.is_rejecting(q)


def _count_measurements(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the calls of estimate_pairs from now on (one entry per measurement)."""
    calls: list[int] = []
    real = pairs.estimate_pairs

    def counting(*args: Any, **kw: Any) -> Any:
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(pairs, "estimate_pairs", counting)
    return calls


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Two subtasks of the same room, trained briefly: one dependent pair each way."""
    from moprl.learning.store import load_grid_run
    from moprl.learning.train import train_run

    world = load_world("four-rooms")
    subs = [s for s in builtin_set("four-rooms/small", world) if s.name in ("d1->p", "p->d1")]
    out = Path(tmp_path_factory.mktemp("pairs")) / "run"
    train_run(world, subs, out, 2048, 40, workers=1, seed=4)
    return load_grid_run(out)


def test_counts_are_measured_once_and_kept(run: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Measured: each subtask from a fresh start (every episode starts it) and each
    dependent pair (the second starts exactly as often as the first completes).
    Kept in the run directory and read back without measuring; measured again (the
    same numbers: seeded) when the file is damaged or was made with other weights
    or another episode count."""
    file = Path(run.path) / PAIRS_FILE
    file.unlink(missing_ok=True)
    counts = pair_counts(run, 200)
    assert [(c.first, c.second) for c in counts] == [  # in the run's order
        (FRESH, "p->d1"), (FRESH, "d1->p"), ("p->d1", "d1->p"), ("d1->p", "p->d1")]
    fresh = {c.second: c for c in counts if c.first == FRESH}
    assert all(c.started == 200 and 0 < c.completed <= 200 for c in fresh.values())
    for c in counts[2:]:
        assert c.started == pytest.approx(fresh[c.first].completed, abs=60)
        assert 0 <= c.completed <= c.started <= 200
    assert file.is_file()
    calls = _count_measurements(monkeypatch)
    assert pair_counts(run, 200) == counts and not calls
    doc = json.loads(file.read_text())
    doc["weights"]["d1->p"] = "0" * 64
    file.write_text(json.dumps(doc))
    assert pair_counts(run, 200) == counts and len(calls) == 1
    file.write_text("{not json")
    assert pair_counts(run, 200) == counts and len(calls) == 2
    other = pair_counts(run, 120)
    assert len(calls) == 3 and all(c.started <= 120 for c in other)
    assert json.loads(file.read_text())["episodes"] == 120


def test_the_run_model_uses_the_counts(run: Any) -> None:
    """The planner's model: fresh-start successes for the first subtask, the pair's
    for the one after it; without conditioning, the training's estimates."""
    from moprl.pipeline import run_model

    counts = pair_counts(run, 200)
    fresh, after = fresh_success(counts), pair_success(counts)
    model = run_model(run, pair_episodes=200)
    edges = {e.name: e for e in model.edges}
    # neither starts at the world's start: each is reached only after the other
    assert set(edges) <= {"p->d1 after d1->p", "d1->p after p->d1"}
    for first, second in (("d1->p", "p->d1"), ("p->d1", "d1->p")):
        name = f"{second} after {first}"
        value = after.get((first, second), fresh[second])
        if value > 0:
            e = edges[name]
            assert (e.success, e.runs) == (value, second)
            assert e.source == f"{model.place(e.source)} after {first}"
        else:
            assert name not in edges
    plain = {e.name: e for e in run_model(run, conditioned=False).edges}
    assert plain["d1->p"].success == run.statistics["d1->p"].success
    assert set(plain) == {"d1->p", "p->d1"}


def test_a_run_without_policies_plans_with_its_statistics(tmp_path: Path) -> None:
    from moprl.learning.store import Run
    from moprl.pipeline import run_model

    world = load_world("four-rooms")
    subs = builtin_set("four-rooms/small", world)
    from moprl.learning.store import SubtaskStats

    stats = {s.name: SubtaskStats(0.9, 8.0, 1.0, 100, 90, False, 100) for s in subs}
    run = Run(tmp_path, world, subs, stats)
    assert pair_counts(run) == []
    model = run_model(run)
    assert {e.name for e in model.edges} == {s.name for s in subs}
    assert np.allclose([e.success for e in model.edges], 0.9)


def test_edited_counts_are_measured_again_never_planned_over(
        run: Any, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """Counts raised to started == completed, a boolean count or a count beyond the
    episodes: the file no longer matches its digest or its types, so the counts
    are measured again (the same seeded numbers) and the file rewritten."""
    file = Path(run.path) / PAIRS_FILE
    counts = pair_counts(run, 200)
    calls = _count_measurements(monkeypatch)
    good = json.loads(file.read_text())
    edits = [lambda r: r.update(completed=r["started"] if r["completed"] < r["started"]
                                else r["started"] - 1),
             lambda r: r.update(started=True),
             lambda r: r.update(started=201, completed=201),
             lambda r: r.update(completed=-1)]
    for k, edit in enumerate(edits, start=1):
        doc = json.loads(json.dumps(good))
        edit(doc["pairs"][0])
        assert doc != good
        file.write_text(json.dumps(doc))
        with caplog.at_level("WARNING", logger="moprl"):
            assert pair_counts(run, 200) == counts
        assert len(calls) == k
        assert "edited or damaged" in caplog.text
        caplog.clear()
        assert json.loads(file.read_text()) == good


def test_a_read_only_run_keeps_its_counts_in_the_cache(
        run: Any, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A run directory that cannot be written measures its pairs once and keeps them
    in the user's cache, not again on every plan."""
    monkeypatch.setenv("MOPRL_CACHE_DIR", str(tmp_path / "cache"))
    file = Path(run.path) / PAIRS_FILE
    expected = pair_counts(run, 200)
    file.unlink()
    def refuse(path: Any, text: str) -> None:
        if Path(path).parent == Path(run.path):
            raise PermissionError(13, "Permission denied", str(path))
        real_write(path, text)

    real_write = pairs.atomic_write_text
    calls = _count_measurements(monkeypatch)
    monkeypatch.setattr(pairs, "atomic_write_text", refuse)
    assert pair_counts(run, 200) == expected and len(calls) == 1
    assert not file.exists() and len(list((tmp_path / "cache" / "pairs").iterdir())) == 1
    assert pair_counts(run, 200) == expected and len(calls) == 1  # from the cache


def test_measuring_reports_progress_reading_back_does_not(run: Any) -> None:
    """Each measured pair is reported (0 first, then 1..n, n = pairs measured); counts
    read back from the run report nothing; the counts do not depend on reporting."""
    file = Path(run.path) / PAIRS_FILE
    file.unlink(missing_ok=True)
    heard: list[tuple[str, int, int]] = []
    counts = pair_counts(run, 80, on_progress=lambda *a: heard.append(a))
    assert heard == [(MEASURING, k, len(counts)) for k in range(len(counts) + 1)]
    heard.clear()
    assert pair_counts(run, 80, on_progress=lambda *a: heard.append(a)) == counts
    assert heard == []
    file.unlink()
    assert pair_counts(run, 80) == counts


def test_workers_measure_the_same_counts(run: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """In worker processes (chunks of pairs, each its own seed) the counts are those
    of one process, in the same order; progress ends at every pair."""
    wanted = [(FRESH, "p->d1"), (FRESH, "d1->p"), ("p->d1", "d1->p"), ("d1->p", "p->d1")]
    one = pairs.estimate_pairs(run, wanted, 150, seed=3, workers=1)
    monkeypatch.setattr(pairs, "PARALLEL_PAIRS", 2)
    monkeypatch.setattr(pairs, "CHUNKS_PER_WORKER", 2)  # chunks of one pair
    heard: list[tuple[str, int, int]] = []
    two = pairs.estimate_pairs(run, wanted, 150, seed=3, workers=2,
                               on_progress=lambda *a: heard.append(a))
    assert two == one
    assert heard[0] == (MEASURING, 0, 4) and heard[-1] == (MEASURING, 4, 4)
    with pytest.raises(ValueError, match="does not start"):
        pairs.estimate_pairs(run, [("p->d1", "p->d1")], 10, workers=2)
