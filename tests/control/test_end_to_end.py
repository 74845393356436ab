"""End to end: train -> plan -> run on four rooms with a tiny budget."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from moprl.cli import main


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_train_plan_run_f_g(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from moprl.subtasks import dumps_subtasks, generate
    from moprl.world import load_world

    world = load_world("four-rooms")
    keep = [s for s in generate(world) if s.name in ("start->d2", "d2->d4", "d4->g",
                                                      "start->d1", "d1->d3", "d3->g")]
    subs = tmp_path / "subs.toml"
    subs.write_text(dumps_subtasks(keep, world))
    run = tmp_path / "run"
    assert main(["train", "four-rooms", "--subtasks", str(subs), "--steps", "5000",
                 "--episodes", "200", "--out", str(run), "--json"]) == 0
    capsys.readouterr()
    assert main(["run", str(run), "F g", "--episodes", "200", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("task", "path", "estimated", "measured", "hoeffding", "clopper_pearson",
                "cost_bound"):
        assert key in doc
    assert set(doc["estimated"]) == {"success", "cost"}
    for key in ("success", "cost", "cost_std", "episodes", "failures"):
        assert key in doc["measured"]
    assert set(doc["hoeffding"]) >= {"epsilon", "delta", "low", "high"}
    assert set(doc["clopper_pearson"]) >= {"confidence", "low", "high"}
    assert set(doc["cost_bound"]) >= {"lower", "upper", "epsilon", "delta", "n"}
    m, est = doc["measured"], doc["estimated"]
    # the learner at the thesis's budget: each path of three subtasks well above 0.8
    assert m["success"] >= 0.8 and est["success"] >= 0.8
    assert abs(m["success"] - est["success"]) <= 0.1  # the estimate describes the controller
    assert m["episodes"] == 200 and m["successes"] == round(m["success"] * 200)
    assert m["failures"]["task violated"] == 0 and m["failures"]["path ended"] == 0
    assert sum(m["failures"].values()) == 200 - m["successes"]
    assert 24 <= m["cost"] <= 40 and abs(m["cost"] - est["cost"]) <= 3.0
    assert doc["cost_bound"]["lower"] == 24 and doc["cost_bound"]["n"] <= m["successes"]
    assert doc["hoeffding"]["delta"] == pytest.approx(2 * math.exp(-2 * 200 * 0.05**2))
    assert doc["path"][0].startswith("start->") and doc["path"][-1].endswith("->g")
