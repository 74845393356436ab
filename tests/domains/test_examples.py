"""The domains of docs/: the minimal corridor (fast) and Minigrid's FourRooms (slow)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

from moprl.domains.base import Domain, Episodes

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
GUIDE = EXAMPLES.parent / "domains.md"


def example(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"moprl_example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_the_guide_shows_the_corridor_as_it_is_tested() -> None:
    """docs/domains.md embeds docs/examples/corridor.py verbatim."""
    code = (EXAMPLES / "corridor.py").read_text()
    assert code.strip() in GUIDE.read_text()
    assert len(code.splitlines()) < 100  # "a few dozen lines"


def test_corridor_end_to_end(tmp_path: Path) -> None:
    """Train, plan (pairs measured), run and report over the from-scratch domain."""
    pytest.importorskip("stable_baselines3")
    from moprl.learning.domain import train_domain
    from moprl.pipeline import evaluate_paths, plan_task

    corridor = example("corridor")
    d = corridor.Corridor()
    assert isinstance(d, Domain) and isinstance(d.episodes(2, 0), Episodes)
    run = train_domain(d, tmp_path / "run", 4000, 0, episodes=400)
    assert set(run.statistics) == {s.name for s in d.subtasks}
    assert all(st.success > 0.8 for st in run.statistics.values())
    plan = plan_task(run, "F (b & F a)")
    assert plan.satisfiable
    assert plan.safest().subtasks[-1] == "b->a"  # b first, then a
    assert (tmp_path / "run" / "pairs.json").is_file()
    (ev,) = evaluate_paths(run, plan, [plan.safest()], 600, 0)
    rep = ev.report
    assert rep.measured.failures["task violated"] == 0
    assert abs(rep.measured.success - rep.estimated.success) < 0.05
    # the episodes' cap (no --max-steps): the sum of the path's subtask caps
    caps = {s.name: s.max_steps for s in d.subtasks}
    assert rep.cost_bound.lower == 0
    assert rep.cost_bound.upper == sum(caps[n] for n in plan.safest().subtasks) < 300
    json.dumps(rep.to_json(), allow_nan=False)
    # the avoid part bites: every subtask may pass b (their areas are the whole
    # corridor), so no sequence is sound for "never b"
    avoid = plan_task(run, "F a & G !b")
    assert not avoid.satisfiable and "{b}" in avoid.explain()


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_minigrid_four_rooms_end_to_end(tmp_path: Path) -> None:
    """The worked example of docs/domains.md on Minigrid's FourRooms: the task needs
    the long way round (four subtasks); the report's estimate matches the measure."""
    pytest.importorskip("minigrid")
    pytest.importorskip("stable_baselines3")
    mg = example("minigrid_four_rooms")
    rep = mg.main(str(tmp_path / "run"), steps=12_000, seed=0, episodes=300)
    assert rep["path"] == ["start->d_br_bl", "d_br_bl->d_tr_br", "d_tr_br->d_tl_tr",
                           "d_tl_tr->goal"]
    assert rep["measured"]["success"] >= 0.75
    assert rep["measured"]["failures"]["task violated"] == 0
    # pairs after a real predecessor, 1,200 episodes each: 0.936 planned, 0.917 measured
    # over 300 episodes, [0.879, 0.945] (0.933 over 3,000)
    assert rep["estimate_inside_clopper_pearson"]
    # the costs conditioned on the hand-over (each doorway's place starts face any way):
    # planned 45.8 against 40.2 measured with the estimates' own costs, 40.8 now
    est, meas = rep["estimated"]["cost"], rep["measured"]["cost"]
    assert abs(est - meas) <= 0.06 * meas, (est, meas)
