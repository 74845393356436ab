"""The Method interface: MOPRL and the baselines train, then report a controller."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from moprl.methods import METHODS, get, record
from moprl.world import load_world

WORLD = load_world("four-rooms")


def test_the_comparisons_methods() -> None:
    assert METHODS == ("moprl-small", "moprl-big", "dirl", "spectrl", "flat")
    assert [get(m).per_task for m in METHODS] == [False, False, True, True, True]
    assert [get(m).estimates for m in METHODS] == [True, True, False, False, False]
    assert all(get(m).name == m for m in METHODS)
    with pytest.raises(KeyError, match="unknown method 'nope'"):
        get("nope")


def test_moprl_reports_what_the_pipeline_reports(tmp_path: Path) -> None:
    """MOPRL through the interface: the run lands in out/runs/<name><tag>-seed<s>, and
    its report is the pipeline's for the safest path; an unsatisfiable task gives
    no report and a record of success 0 with an empty path."""
    from moprl.learning.store import load_grid_run
    from moprl.pipeline import evaluate, plan_task

    m = get("moprl-big", "-t")
    trained = m.train(WORLD, ["F p"], 600, 0, episodes=30, out=tmp_path, workers=1,
                      config=None)
    run_dir = tmp_path / "runs" / "moprl-big-t-seed0"
    assert (run_dir / "manifest.json").is_file()
    rep = trained.report("F p", 50, 3)
    assert rep is not None
    run = load_grid_run(run_dir)
    expected = evaluate(run, plan_task(run, "F p"), "safest", 50, 3).report
    assert rep.to_json() == expected.to_json()
    rec = record(m, "F p", 0, 600, rep)
    assert rec["success"] == rep.measured.success and rec["path"] == list(rep.path)
    assert set(rec) == {"method", "task", "seed", "success", "cost", "train_steps", "path",
                        "estimated", "clopper_pearson"}
    assert trained.report("F nowhere", 10, 0) is None
    assert record(m, "F nowhere", 0, 600, None)["path"] == []


def test_a_baseline_controller_serves_its_own_task(tmp_path: Path) -> None:
    m = get("flat")
    trained = m.train(WORLD, ["F d1"], 256, 0, episodes=10, out=tmp_path, workers=1,
                      config=None)
    rep = trained.report("F d1", 20, 0)
    assert rep is not None and rep.measured.episodes == 20 and list(rep.path) == ["flat"]
    assert "estimated" not in record(m, "F d1", 0, 256, rep)
    with pytest.raises(ValueError, match="trained for 'F d1'"):
        trained.report("F g", 20, 0)
