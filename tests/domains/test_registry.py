"""Domains by name (built-in or ``package.module:factory``), their recorded source,
and opening any run directory from the directory alone."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from moprl.cli import main
from moprl.domains.base import DomainError
from moprl.domains.registry import (
    DomainSource,
    is_domain_name,
    make_domain,
    named_tasks,
    parse_domain_args,
)
from moprl.domains.rooms import RoomsDomain
from moprl.learning import load_run
from moprl.learning.config import PpoConfig
from moprl.learning.domain_run import DomainRun, load_domain_run, open_run
from moprl.learning.store import RunError, SubtaskStats

FACTORY = '''
from moprl.domains.rooms import LAYOUTS, RoomsDomain


def make(longest=1, only=None):
    return RoomsDomain(LAYOUTS["rooms9"], longest=longest, only=only)


def not_a_domain():
    return 42


VALUE = 3
'''


@pytest.fixture
def user_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A user's module with a domain factory, importable as ``moprl_test_user_domain``."""
    (tmp_path / "moprl_test_user_domain.py").write_text(FACTORY)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "moprl_test_user_domain"
    sys.modules.pop("moprl_test_user_domain", None)


def test_names_are_builtin_domains_or_entry_points() -> None:
    assert is_domain_name("rooms16") and is_domain_name("rooms9")
    assert is_domain_name("pkg.mod:factory") and is_domain_name("pkg:Cls.build")
    for text in ("four-rooms", "maps/a.toml", "pkg.mod", "pkg:", ":f", "a b:c", "pkg.mod:f-g"):
        assert not is_domain_name(text), text
    with pytest.raises(DomainError, match="neither a built-in domain"):
        DomainSource("four-rooms")


def test_domain_args_are_toml_values() -> None:
    args = parse_domain_args(["longest=1", 'only=["c00->c01"]', "name=plain words",
                              "scale=0.5", "flag=true"])
    assert args == {"longest": 1, "only": ["c00->c01"], "name": "plain words", "scale": 0.5,
                    "flag": True}
    for bad in ("longest", "=3", "two words=1"):
        with pytest.raises(DomainError, match="KEY=VALUE"):
            parse_domain_args([bad])


def test_domain_args_file_under_the_items(tmp_path: Path) -> None:
    f = tmp_path / "args.toml"
    f.write_text('longest = 2\nonly = ["c00->c01"]\n')
    assert parse_domain_args(["longest=1"], f) == {"longest": 1, "only": ["c00->c01"]}
    f.write_text("longest = \n")
    with pytest.raises(DomainError, match="not TOML"):
        parse_domain_args([], f)
    with pytest.raises(DomainError, match="cannot be read"):
        parse_domain_args([], tmp_path / "missing.toml")


def test_source_round_trip_and_only_data() -> None:
    src = DomainSource("rooms9", {"longest": 1, "only": ("c00->c01",)})
    assert src.args == {"longest": 1, "only": ["c00->c01"]}  # a tuple is recorded as a list
    assert DomainSource.from_json(json.loads(json.dumps(src.to_json())), "m") == src
    assert src.builtin and not DomainSource("a.b:c").builtin
    assert src.describe() == 'rooms9 --domain-arg longest=1 --domain-arg only=["c00->c01"]'
    with pytest.raises(DomainError, match="cannot be recorded"):
        DomainSource("rooms9", {"layout": object()})
    with pytest.raises(DomainError, match="finite"):
        DomainSource("rooms9", {"x": float("nan")})
    with pytest.raises(DomainError, match="m: source must be"):
        DomainSource.from_json({"spec": 3}, "m")


def test_builtin_domains_take_the_rooms_arguments() -> None:
    one = make_domain(DomainSource("rooms9"))  # adjacent rooms, as docs/rooms.md trains
    assert isinstance(one, RoomsDomain) and one.layout.name == "rooms9"
    assert len(one.subtasks) == 18  # nine doors, both ways
    two = make_domain(DomainSource("rooms9", {"longest": 2}))
    assert len(two.subtasks) > 18 and {s.name for s in one.subtasks} < \
        {s.name for s in two.subtasks}
    assert named_tasks("rooms16")["phi1"] == named_tasks("rooms16-blocked")["phi1"]
    assert named_tasks("rooms9") == {} and named_tasks("a.b:c") == {}
    chained = make_domain(DomainSource("rooms9", {"chains": [[[0, 0], [0, 1], [0, 2]]]}))
    assert [s.name for s in chained.subtasks] == ["c00->c02@c01"]
    with pytest.raises(DomainError, match=r"rooms9: .*longst.*takes longest, max_steps"):
        make_domain(DomainSource("rooms9", {"longst": 1}))
    with pytest.raises(DomainError, match=r"a room is \[row, column\]"):
        make_domain(DomainSource("rooms9", {"chains": [["c00", "c01"]]}))
    with pytest.raises(DomainError, match="only: no subtask named 'x'"):
        make_domain(DomainSource("rooms9", {"only": ["x"]}))


def test_entry_points(user_module: str) -> None:
    domain = make_domain(DomainSource(f"{user_module}:make", {"only": ["c00->c01"]}))
    assert [s.name for s in domain.subtasks] == ["c00->c01"]
    for spec, message in ((f"{user_module}:not_a_domain", "returned a int, not a domain"),
                          (f"{user_module}:VALUE", "is a int, not a function"),
                          (f"{user_module}:missing", "has no 'missing'"),
                          ("moprl_no_such_module_xyz:make", "cannot import")):
        with pytest.raises(DomainError, match=message):
            make_domain(DomainSource(spec))
    with pytest.raises(DomainError, match="takes longest, only"):
        make_domain(DomainSource(f"{user_module}:make", {"size": 3}))


def _saved_run(path: Path, source: DomainSource | None) -> DomainRun:
    """A domain run's directory without training (statistics only)."""
    domain = make_domain(source or DomainSource("rooms9", {"longest": 1}))
    stats = {domain.subtasks[0].name: SubtaskStats(0.9, 12.0, 1.0, 100, 90)}
    run = DomainRun(path, domain, 3, 1000, 100, PpoConfig(shield=False), stats,
                    source=source)
    run.save()
    return run


def test_load_run_rebuilds_a_builtin_domain(tmp_path: Path) -> None:
    src = DomainSource("rooms9", {"longest": 1})
    _saved_run(tmp_path / "r", src)
    run = load_run(tmp_path / "r")
    assert isinstance(run, DomainRun) and run.source == src and run.seed == 3
    assert run.domain.fingerprint() == make_domain(src).fingerprint()
    assert run.statistics[run.domain.subtasks[0].name].success == 0.9
    with pytest.raises(RunError, match="built-in domain rooms9, not rooms16"):
        load_run(tmp_path / "r", "rooms16")


def test_load_run_imports_an_entry_point_only_when_named(tmp_path: Path,
                                                         user_module: str) -> None:
    spec = f"{user_module}:make"
    _saved_run(tmp_path / "r", DomainSource(spec, {"only": ["c00->c01", "c01->c02"]}))
    sys.modules.pop(user_module, None)
    with pytest.raises(RunError, match=f"imports no code.*name the entry point {spec}"):
        load_run(tmp_path / "r")
    assert user_module not in sys.modules  # refused before anything was imported
    with pytest.raises(RunError, match="imports no code"):
        load_run(tmp_path / "r", "other.module:make")
    run = load_run(tmp_path / "r", spec)
    assert isinstance(run, DomainRun)
    assert [s.name for s in run.domain.subtasks] == ["c00->c01", "c01->c02"]


def test_load_run_without_a_source_says_how(tmp_path: Path) -> None:
    saved = _saved_run(tmp_path / "r", None)
    with pytest.raises(RunError, match=r"records no source.*load_domain_run"):
        load_run(tmp_path / "r")
    assert load_domain_run(saved.domain, tmp_path / "r").statistics == saved.statistics


def test_load_run_of_a_grid_run_and_of_nothing(tmp_path: Path, tiny_run: Path) -> None:
    from moprl.learning.store import Run

    with pytest.raises(RunError, match=r"no manifest\.json"):
        load_run(tmp_path)
    assert isinstance(load_run(tiny_run), Run)
    with pytest.raises(RunError, match="a grid run"):
        load_run(tiny_run, "rooms9")


def test_one_run_type_for_a_grid_run_and_a_domain_run(tmp_path: Path,
                                                    tiny_run: Path) -> None:
    """Both kinds answer what the planner, the report and the command line ask of a
    run; the controller's functions pick each one's implementation, and refuse what
    is not a run; ``open_run`` (0.2.0's name) opens the same run."""
    from moprl.control.runs import base_model, measure_pairs, simulate_run_path
    from moprl.domains.grid import GridDomain
    from moprl.learning.store import Run

    src = DomainSource("rooms9", {"longest": 1})
    _saved_run(tmp_path / "r", src)
    grid, dom = load_run(tiny_run), load_run(tmp_path / "r")
    assert isinstance(grid, Run) and isinstance(dom, DomainRun)
    assert isinstance(grid.domain, GridDomain) and grid.world is not None
    assert [s.name for s in grid.domain.subtasks] == [s.name for s in grid.subtasks]
    assert dom.world is None and dom.source == src and grid.source is None
    assert (grid.conditioned_costs, dom.conditioned_costs) == (False, True)
    assert dom.training_settings() == {"steps": dom.steps, "episodes": dom.episodes,
                                       "seed": 3}
    assert grid.training_settings()["seed"] == grid.manifest.settings["seed"]
    assert grid.learner_settings() == dict(grid.manifest.hyperparameters)
    # the grid's model through the one function equals the world's own model
    from moprl.planning import hlm_from_world

    stats = grid.stats_pairs()
    assert base_model(grid, stats).edges == hlm_from_world(grid.world, grid.subtasks,
                                                           stats).edges != ()
    edges = base_model(dom, dom.stats_pairs()).edges
    assert [(e.name, e.success, e.cost) for e in edges] == [
        (dom.domain.subtasks[0].name, 0.9, 12.0)]
    assert isinstance(open_run(tmp_path / "r"), DomainRun)
    for fn, args in ((measure_pairs, (600,)), (base_model, ({},))):
        with pytest.raises(TypeError, match="not a moprl run: str"):
            fn("runs/x", *args)
    with pytest.raises(TypeError, match="not a moprl run"):
        simulate_run_path(object(), None, None, 1, 0, deterministic=True,  # type: ignore
                          max_steps=1, record=False)


def test_an_episodes_step_cap_is_the_thesiss_on_a_grid_and_the_paths_elsewhere(
        tmp_path: Path, tiny_run: Path) -> None:
    """Without --max-steps a grid run's controller episodes stop at the thesis's 300
    steps, a domain run's at the sum of its path's subtask caps (a PointMaze path needs
    more than 300 steps, and each subtask stops at its own cap anyway)."""
    from moprl.defaults import CONTROLLER_STEPS
    from moprl.pipeline import episode_cap
    from moprl.planning import ParetoPath

    dom = _saved_run(tmp_path / "r", DomainSource("rooms9", {"longest": 1}))
    a, b = dom.domain.subtasks[:2]
    path = ParetoPath(0.5, 10.0, (a.name, b.name), ("x", "y", "z"), (0, 0, 0))
    assert episode_cap(dom, path) == a.max_steps + b.max_steps != CONTROLLER_STEPS
    grid = load_run(tiny_run)
    g = grid.subtasks[0]
    assert episode_cap(grid, ParetoPath(0.5, 10.0, (g.name,), ("x", "y"), (0, 0))) == 300


def test_a_recorded_source_that_was_edited_is_refused(tmp_path: Path) -> None:
    _saved_run(tmp_path / "r", DomainSource("rooms9", {"longest": 1}))
    manifest = tmp_path / "r" / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["source"]["args"]["longest"] = 2  # other subtasks: another fingerprint
    manifest.write_text(json.dumps(doc))
    with pytest.raises(RunError, match="trained on another domain"):
        load_run(tmp_path / "r")
    doc["source"] = {"spec": "os:system", "args": {"command": "true"}}
    manifest.write_text(json.dumps(doc))
    with pytest.raises(RunError, match="name the entry point os:system"):
        load_run(tmp_path / "r")


def run_cli_named(out: Path) -> str:
    from moprl.cli.common import named_task

    return named_task(load_run(out), "F c01")


def test_named_tasks_of_a_16_room_run(tmp_path: Path) -> None:
    from moprl.cli.common import named_task
    from moprl.domains.rooms import PHI

    _saved_run(tmp_path / "r", DomainSource("rooms16"))
    run = load_run(tmp_path / "r")
    assert named_task(run, "phi3") == PHI["phi3"]
    assert named_task(run, "F c33") == "F c33"


def test_cli_trains_plans_and_runs_a_builtin_domain(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["train", "rooms9", "--domain-arg", "longest=1", "--for", "F c01",
                 "--steps", "6000", "--episodes", "40", "--workers", "1", "--out", str(out),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["subtasks"] == ["c00->c01"]  # --for: one door suffices
    assert doc["source"] == {"spec": "rooms9", "args": {"longest": 1}}
    assert set(doc["statistics"]) == {"c00->c01"} and doc["samples"]["c00->c01"] >= 6000
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["source"] == doc["source"] and manifest["hyperparameters"]["shield"] is False
    assert main(["plan", str(out), "F c01", "--independent", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    success = doc["statistics"]["c00->c01"]["success"]
    assert success > 0.2  # one door, 6,000 steps: some successes to plan with
    assert [p["subtasks"] for p in plan["pareto"]] == [["c00->c01"]]
    assert plan["pareto"][0]["success"] == pytest.approx(success)
    assert main(["run", str(out), "F c01", "--independent", "--episodes", "50",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["path"] == ["c00->c01"] and report["task"] == "F c01"
    assert report["measured"]["episodes"] == 50
    assert report["measured"]["failures"]["collision"] == 0  # the rooms have none
    named = run_cli_named(out)
    assert named == "F c01"  # rooms9 names no task: the text is the formula
    assert main(["run", str(out), "F c01", "--independent", "--gif",
                 str(tmp_path / "a.gif")]) == 2
    assert "the domain rooms9 has none" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "message"), [
    (["train", "rooms9", "--max-steps-per-subtask", "9"], "bounds training to a target"),
    (["train", "rooms9", "--target", "0.9", "--max-steps-per-subtask", "9"],
     "less than one round of the budget"),
    (["train", "rooms9", "--shield"], "--shield: the grid's only"),
    (["train", "rooms9", "--subtasks", "small", "--backend", "ray"],
     "--subtasks, --backend ray: the grid's only"),
    (["train", "rooms9", "--domain-arg", "longest"], "KEY=VALUE"),
    (["train", "rooms9", "--domain-arg", "size=3"], "takes longest, max_steps"),
    (["train", "rooms9", "--for", "F nowhere"], "not atoms of rooms9"),
    (["train", "rooms9", "--domain-arg", "longest=1", "--for", "F c00 & G !c00"],
     "can satisfy it"),
    (["train", "four-rooms", "--domain-arg", "x=1"], "--domain-arg is for a domain"),
    (["train", "moprl_no_such_module_xyz:make"], "cannot import"),
])
def test_cli_refuses_what_a_domain_cannot_do(argv: list[str], message: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_cli_prints_a_domains_learner(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "rooms16", "--print-config", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["shield"] is False and doc["n_steps"] == 32 and doc["ent_coef"] == 0.0


def test_for_a_task_trains_what_the_rooms_benchmark_trains() -> None:
    """``--for`` (each subtask costing its step cap) keeps the subtasks the benchmark of
    docs/rooms.md trains for each of DiRL's tasks (10 per door)."""
    from moprl.cli.training import _useful
    from moprl.domains.rooms import PHI
    from moprl.planning import hlm_from_domain
    from moprl.planning.select import useful_subtasks

    domain = make_domain(DomainSource("rooms16"))
    assert isinstance(domain, RoomsDomain)
    prior = hlm_from_domain(domain, {s.name: (1.0, 10.0 * (len(domain.geometry(s).chain) - 1))
                                     for s in domain.subtasks})
    for name, formula in PHI.items():
        got = _useful(domain, formula)
        assert got == useful_subtasks(prior, formula), name
        assert 0 < len(got) < len(domain.subtasks)


def test_cli_train_for_trains_the_ways_round_a_subtask_stopped_at_its_cap(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """``--for`` with ``--target``: the door that stopped at its budget below the target
    gets the way round it through the other rooms trained too (train_for)."""
    from types import SimpleNamespace

    import moprl.learning.domain as learning_domain
    from moprl.domains.rooms import LAYOUTS

    asked: list[list[str] | None] = []

    def fake(domain: object, out: object, steps: int, seed: int, **kw: object) -> object:
        only = kw["only"]
        assert isinstance(only, list)
        asked.append(list(only))
        names = list(only)
        return SimpleNamespace(
            statistics={n: SubtaskStats(0.5, 10.0, 1.0, 40, 20) for n in names},
            samples={n: steps for n in names},
            training={n: {"rounds": 1, "steps": steps, "restarts": 0,
                          "stopped": "cap" if n == "c10->c11" else "target"}
                      for n in names})

    monkeypatch.setattr(learning_domain, "train_domain", fake)
    assert main(["train", "rooms9", "--domain-arg", "longest=1", "--for", "F c11",
                 "--target", "0.9", "--steps", "1000", "--out", str(tmp_path / "r"),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # c11 only by c10 or, all the way round, by c20, c21, c22 and c12
    assert asked == [["c00->c10", "c10->c11"],
                     ["c00->c10", "c10->c11", "c10->c20", "c12->c11", "c20->c21", "c21->c22",
                      "c22->c12"]]
    order = [s.name for s in RoomsDomain(LAYOUTS["rooms9"], longest=1).subtasks]
    assert doc["subtasks"] == sorted(asked[-1], key=order.index)
    # without --target nothing stops at a cap: the cheapest way only, once
    asked.clear()
    assert main(["train", "rooms9", "--domain-arg", "longest=1", "--for", "F c11",
                 "--steps", "1000", "--out", str(tmp_path / "s"), "--json"]) == 0
    assert asked == [["c00->c10", "c10->c11"]]
