"""The application layer: picking a path, and one evaluation chain for every caller."""

from __future__ import annotations

from pathlib import Path

import pytest

from moprl.errors import MoprlError
from moprl.pipeline import Unsatisfiable, evaluate, evaluate_paths, pick_path, run_model
from moprl.planning import loads_hlm, plan

HLM = """{"start": "s", "start_labels": ["start"], "subtasks": [
  {"name": "fast", "from": "s", "to": "g", "labels": ["g"], "success": 0.7, "cost": 5},
  {"name": "a", "from": "s", "to": "m", "labels": ["m"], "success": 0.99, "cost": 6},
  {"name": "b", "from": "m", "to": "g", "labels": ["g"], "success": 0.99, "cost": 6}]}"""


def test_pick_path() -> None:
    result = plan(loads_hlm(HLM), "F g")
    assert [p.subtasks for p in result.paths] == [("fast",), ("a", "b")]
    assert pick_path(result, "cheapest").subtasks == ("fast",)
    assert pick_path(result, "safest").subtasks == ("a", "b")
    assert pick_path(result, 2) is pick_path(result, "2") is result.paths[1]
    for bad, message in ((0, "the front has 2"), ("3", "the front has 2"),
                         ("best", "must be safest, cheapest or a rank")):
        with pytest.raises(MoprlError, match=message):
            pick_path(result, bad)
    with pytest.raises(Unsatisfiable):
        pick_path(plan(loads_hlm(HLM), "F x & G !g"), "safest")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> object:
    pytest.importorskip("stable_baselines3")
    from moprl.learning.store import load_grid_run
    from moprl.learning.train import train_run
    from moprl.subtasks import generate
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = [s for s in generate(world) if s.name in ("start->d1", "d1->p", "start->d2")]
    out = Path(tmp_path_factory.mktemp("run")) / "run"
    train_run(world, subs, out, 1024, 60, workers=1, seed=3)
    return load_grid_run(out)


def test_evaluate_is_the_chain(run: object) -> None:
    """evaluate() = plan over the run's model, pick, simulate, report: the numbers the
    controller and the report give when called one by one."""
    from moprl.control import path_report, simulate_path
    from moprl.learning.store import Run

    assert isinstance(run, Run)
    ev = evaluate(run, "F p", "safest", episodes=80, seed=5)
    result = plan(run_model(run), "F p")
    (path,) = result.paths
    sim, dfa = simulate_path(run, result, path, 80, 5)
    est = list(path.edge_success)  # the conditioned model's, edge by edge
    assert len(est) == 2 and path.success == pytest.approx(est[0] * est[1])
    greedy = [run.statistics[n].deterministic for n in path.subtasks]
    ref = path_report("F p", path.subtasks, (path.success, path.cost), run.world, dfa, sim,
                      choice="safest", subtask_success=est, greedy=greedy)
    assert ev.report == ref and ev.report.path == ("start->d1", "d1->p")
    # the report says how the subtasks acted: each in its estimated mode
    assert ev.report.measured.actions == ("deterministic" if all(greedy) else
                                          "stochastic" if not any(greedy) else "mixed")
    first, second = ev.report.stages  # where the episodes were lost, subtask by subtask
    assert (first.subtask, first.estimated, first.started) == ("start->d1", est[0], 80)
    assert first.completed == second.started and second.estimated == est[1]
    assert second.completed == ev.report.measured.successes
    assert ev.report.to_json()["stages"][1]["measured"] == second.completed / second.started
    assert ev.report.estimated.success == pytest.approx(path.success)
    # the thesis's model (independent training estimates) stays available
    plain = plan(run_model(run, conditioned=False), "F p").paths[0]
    assert plain.success == pytest.approx(
        run.statistics["start->d1"].success * run.statistics["d1->p"].success)
    assert ev.simulation.stage_rates(2)[0][0] == 80  # every episode starts the first one
    again = evaluate_paths(run, result, [path, path], episodes=80, seed=5)
    assert [e.report.measured for e in again] == [ev.report.measured] * 2
    assert again[0].report.choice is None and "choice" not in again[0].report.to_json()
    with pytest.raises(Unsatisfiable):
        evaluate(run, "F g", "safest", episodes=10)  # no subtask reaches g


def test_a_run_with_nothing_trained_is_not_unsatisfiable(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Planning over a run whose training has not finished a subtask (still running,
    or failed on a full disk) is bad input (exit 2) naming the count and, while a
    training holds the run, who: never the false "no subtask sequence satisfies"."""
    from moprl.cli import main
    from moprl.learning.store import Manifest, run_lock, write_manifest
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    world = load_world("four-rooms")
    out = tmp_path / "run"
    out.mkdir()
    write_manifest(out, Manifest.new(world, load_subtasks("small", world)))
    for argv in (["plan", str(out), "F g"], ["plan", str(out), "F g", "--independent"],
                 ["run", str(out), "F g", "--episodes", "10"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "0 of 20 subtasks are trained; train them first" in err, err
        assert "satisfies" not in err
    with run_lock(out):
        assert main(["plan", str(out), "F g"]) == 2
        err = capsys.readouterr().err
        assert "0 of 20 subtasks are trained; moprl train (pid " in err, err
        assert "is training it: plan when it has finished" in err
