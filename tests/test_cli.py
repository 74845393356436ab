"""The command line: output, JSON, exit statuses, no tracebacks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from moprl.cli import main


def test_worlds_lists_the_domains_too(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["worlds", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rooms = {d["name"]: d for d in doc["domains"] if d["kind"] == "rooms"}
    assert set(rooms) == {"rooms16", "rooms16-blocked", "rooms9"}
    mazes = {d["name"]: d for d in doc["domains"] if d["kind"] == "pointmaze"}
    assert set(mazes) == {"pointmaze-umaze", "pointmaze-medium", "pointmaze-large"}
    assert mazes["pointmaze-large"]["subtasks"] == 32  # listed without MuJoCo imported
    assert mazes["pointmaze-large"]["tasks"]["phi4"] == "F c & G !h"
    assert rooms["rooms16"]["rooms"] == 16 and rooms["rooms16"]["doors"] == 24
    assert rooms["rooms16-blocked"]["doors"] == 20 and rooms["rooms9"]["doors"] == 9
    assert all(d["description"] and d["subtasks"] > 0 for d in rooms.values())
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out
    assert "rooms16-blocked" in out and "built-in domains" in out
    assert "pointmaze-large" in out and "moprl[robotics]" in out


def test_worlds_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["worlds", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    names = [w["name"] for w in doc["worlds"]]
    assert names == ["four-rooms", "nine-rooms", "l-shape"]
    assert doc["worlds"][0]["obstacles"] == 5


def test_show_ascii_and_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "map.png"
    assert main(["show", "four-rooms", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "room r3" in text and "door d4" in text and "#S" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    import struct

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_show_big_world_is_capped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 127 x 127 map with 400 rooms and 6,000 subtask arrows: the picture stays
    within 2,400 pixels a side (a small map keeps its cell size), and the room
    overlay never prints '?' past the 35th room."""
    from moprl.world.generate import rooms_grid

    world = tmp_path / "big.toml"
    world.write_text(rooms_grid(20, 20).to_toml())
    out = tmp_path / "big.png"
    assert main(["show", str(world), "--subtasks", "all", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "?" not in text and "room symbols repeat every 61 rooms" in text
    w, h = _png_size(out)
    assert 1500 < max(w, h) <= 2500
    small = tmp_path / "small.png"
    assert main(["show", "four-rooms", "--out", str(small)]) == 0
    assert 700 < max(_png_size(small)) < 1200  # 15 cells x 0.42 in x 150 dpi + margins


def test_show_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "nine-rooms", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["start"] == [1, 1] and len(doc["rooms"]) == 9
    assert len(doc["obstacles"]) == 9


def test_bad_map_exit_2_no_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('grid = """\n#####\n#S.Q#\n#####\n"""\n[symbols]\nS = { labels = ["start"] }\n')
    proc = subprocess.run([sys.executable, "-m", "moprl.cli", "show", str(bad)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"{bad}:3:4: unknown symbol 'Q'" in proc.stderr


def test_unknown_world_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "no-such-world"]) == 2
    assert "no such world" in capsys.readouterr().err


def test_task_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dot = tmp_path / "a.dot"
    assert main(["task", "(!r4 U p) & (!r7 U g)", "--json", "--dot", str(dot)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["states"] == 5 and doc["atoms"] == ["g", "p", "r4", "r7"]
    assert doc["guarantee"] is True and doc["safety"] is False
    assert dot.read_text().startswith("digraph")


def test_task_parse_error_has_caret(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["task", "F (g & "]) == 2
    err = capsys.readouterr().err
    assert "expected an atom" in err and "  F (g & \n" in err and err.rstrip().endswith("^")


@pytest.mark.parametrize(("text", "states"), [
    ("X " * 400 + "a", 403),  # before any letter, 400 positions, then done or violated
    ("(" * 150 + "F a" + ")" * 150, 2),  # as F a
    (" & ".join(f"F a{i % 3}" for i in range(500)), 8),  # as F a0 & F a1 & F a2
    (" | ".join(f"(G !b{i % 2})" for i in range(300)), 5),  # as G !b0 | G !b1
])
def test_deep_formulas_work(text: str, states: int, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    """Deeply nested formulas parse, print and compile (no recursion limit), also
    through `moprl plan`."""
    assert main(["task", text, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["states"] == states
    shallow = {2: "F a", 8: "F a0 & F a1 & F a2", 5: "G !b0 | G !b1"}.get(states)
    if shallow is not None:
        assert main(["task", shallow, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["states"] == states
    assert main(["plan", "--hlm", _hlm_file(tmp_path), text.replace("a", "g", 1)]) in (0, 1)
    assert "Traceback" not in capsys.readouterr().err


def test_automaton_bound(monkeypatch: pytest.MonkeyPatch,
                         capsys: pytest.CaptureFixture[str]) -> None:
    """A task whose automaton outgrows the bound is refused with the limit and how to
    raise it (exit 2), instead of eating the machine; raising it lets it through."""
    task = " & ".join(f"F a{i}" for i in range(7))  # 2^7 = 128 states
    monkeypatch.setenv("MOPRL_MAX_DFA_STATES", "50")
    assert main(["task", task]) == 2
    err = capsys.readouterr().err
    assert "more than 50 states" in err and "MOPRL_MAX_DFA_STATES" in err
    monkeypatch.setenv("MOPRL_MAX_DFA_STATES", "500")
    assert main(["task", task, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["states"] == 128
    monkeypatch.setenv("MOPRL_MAX_DFA_STATES", "many")
    assert main(["task", task]) == 2
    assert "is not a whole number" in capsys.readouterr().err


def test_bad_counts_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["run", "nowhere", "F g", "--episodes", "0"],
                 ["run", "nowhere", "F g", "--episodes", "-5"],
                 ["run", "nowhere", "F g", "--episodes", "1000000000"],
                 ["train", "four-rooms", "--workers", "0"],
                 ["run", "nowhere", "F g", "--max-steps", "x"]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2, argv
        err = capsys.readouterr().err
        assert "must be" in err or "not a whole number" in err, err


def test_task_unknown_atom_warns(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["task", "F zz", "--world", "four-rooms"]) == 0
    assert "never produced" in capsys.readouterr().err


HLM = {"start": "s0", "start_labels": ["start"], "subtasks": [
    {"name": "a", "from": "s0", "to": "s1", "labels": ["d1"], "possible": ["r1"],
     "success": 0.93, "cost": 7.5},
    {"name": "b", "from": "s1", "to": "s2", "labels": ["g"], "possible": ["r2"],
     "success": 0.9, "cost": 5},
    {"name": "c", "from": "s0", "to": "s2", "labels": ["g"], "possible": ["r3"],
     "success": 0.7, "cost": 6}]}


def _hlm_file(tmp_path: Path, doc: object = HLM) -> str:
    path = tmp_path / "hlm.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_plan_json_exact_shape(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--hlm", _hlm_file(tmp_path), "F g", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"task", "pareto"} and doc["task"] == "F g"
    assert [set(p) for p in doc["pareto"]] == [{"success", "cost", "subtasks"}] * 2
    assert [(p["cost"], p["subtasks"]) for p in doc["pareto"]] == [(6.0, ["c"]),
                                                                   (12.5, ["a", "b"])]
    assert doc["pareto"][1]["success"] == pytest.approx(0.93 * 0.9)


def test_plan_parses_and_compiles_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    import moprl.tasks
    import moprl.tasks.automaton
    import moprl.tasks.syntax

    calls = {"parse": 0, "compile": 0}
    real_parse, real_compile = moprl.tasks.syntax.parse, moprl.tasks.automaton.compile

    def parse(text: str) -> object:
        calls["parse"] += 1
        return real_parse(text)

    def compile_(*a: object, **k: object) -> object:
        calls["compile"] += 1
        return real_compile(*a, **k)  # type: ignore[arg-type]

    import moprl.planning.planner
    import moprl.planning.product

    for mod in (moprl.tasks, moprl.tasks.syntax, moprl.planning.planner,
                moprl.planning.product):  # every module that binds them
        if hasattr(mod, "parse"):
            monkeypatch.setattr(mod, "parse", parse)
    for mod in (moprl.tasks, moprl.tasks.automaton, moprl.planning.product):
        monkeypatch.setattr(mod, "compile", compile_)
    assert main(["plan", "--hlm", _hlm_file(tmp_path), "F g", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["task"] == "F g"
    assert calls == {"parse": 1, "compile": 1}


def test_plan_martins_same(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = _hlm_file(tmp_path)
    main(["plan", "--hlm", f, "F g", "--json"])
    boa = json.loads(capsys.readouterr().out)
    main(["plan", "--hlm", f, "F g", "--json", "--algorithm", "martins"])
    assert json.loads(capsys.readouterr().out) == boa


def test_plan_unsat_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--hlm", _hlm_file(tmp_path), "F g & G !r2 & G !r3"]) == 1
    assert "no subtask sequence satisfies" in capsys.readouterr().err


def test_plan_unknown_atom_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--hlm", _hlm_file(tmp_path), "F zz"]) == 1
    err = capsys.readouterr().err
    assert "atom 'zz' is never produced" in err and "never produced by any subtask" in err
    assert "start letter" not in err  # the start is not to blame


def test_outputs_and_pick_checked_before_work(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """An unwritable output or a bad --pick fails at once (exit 2), naming the file."""
    hlm = _hlm_file(tmp_path)
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # running as root: permissions do not bind
            pytest.skip("permissions are not enforced for this user")
        assert main(["plan", "--hlm", hlm, "F g", "--plot", str(locked / "f.png")]) == 2
        assert f"cannot write {locked / 'f.png'}" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_pick_and_directory_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    hlm = _hlm_file(tmp_path)
    assert main(["plan", "--hlm", hlm, "F g", "--pick", "7"]) == 2  # without --draw too
    assert "--pick 7: the front has 2 path(s)" in capsys.readouterr().err
    assert main(["plan", "--hlm", hlm, "F g", "--pick", "best"]) == 2
    assert "--pick must be safest, cheapest or a rank" in capsys.readouterr().err
    assert main(["plan", "--hlm", hlm, "F g", "--plot", str(tmp_path)]) == 2
    assert "it is a directory" in capsys.readouterr().err
    assert main(["plan", "--hlm", hlm, "F g", "--plot", str(Path(hlm) / "f.png")]) == 2
    assert f"cannot write {Path(hlm) / 'f.png'}: {hlm} is not a directory" in \
        capsys.readouterr().err
    assert main(["task", "F g", "--dot", str(tmp_path / "new" / "dir" / "g.dot")]) == 0
    assert (tmp_path / "new" / "dir" / "g.dot").read_text().startswith("digraph")


@pytest.mark.parametrize("content", ["{oops", '{"start": "s0"}', "[]"])
def test_plan_bad_hlm_exit_2(tmp_path: Path, content: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["plan", "--hlm", str(path), "F g"]) == 2
    assert "bad.json" in capsys.readouterr().err


def test_plan_bad_task_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--hlm", _hlm_file(tmp_path), "F (g"]) == 2
    assert "^" in capsys.readouterr().err


def _synthetic_run(tmp_path: Path) -> Path:
    from moprl.learning.store import new_manifest, write_manifest
    from moprl.subtasks import generate
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = generate(world)
    manifest = new_manifest(world, subs)
    manifest["statistics"] = {s.name: {"success": 0.9 if "r2" not in s.name else 0.8,
                                       "cost": 8.0, "episodes": 600} for s in subs}
    run = tmp_path / "run"
    run.mkdir()
    write_manifest(run, manifest)
    return run


def test_plan_from_run_with_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _synthetic_run(tmp_path)
    front, drawn = tmp_path / "front.png", tmp_path / "path.png"
    assert main(["plan", str(run), "F g & G !r3", "--plot", str(front), "--draw",
                 str(drawn), "--pick", "cheapest"]) == 0
    out = capsys.readouterr().out
    assert "start -> d1 -> d3 -> g" in out
    assert front.read_bytes()[:4] == b"\x89PNG" and drawn.read_bytes()[:4] == b"\x89PNG"


def test_plan_missing_run_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(tmp_path / "nope"), "F g"]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_subtasks_generate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.toml"
    assert main(["subtasks", "generate", "nine-rooms", "-o", str(out)]) == 0
    assert out.read_text().count("[[subtask]]") == 68
    assert main(["subtasks", "generate", "nine-rooms", "-o", str(out)]) == 0  # ours: replaced
    out.write_text(out.read_text() + "# my edit\n")  # edited: no longer what moprl wrote
    assert main(["subtasks", "generate", "nine-rooms", "-o", str(out)]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert out.read_text().endswith("# my edit\n")
    assert main(["subtasks", "generate", "nine-rooms", "-o", str(out), "--force"]) == 0
    assert main(["subtasks", "generate", "four-rooms", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["subtasks"]) == 20


def test_train_json_and_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3")
    subs = tmp_path / "subs.toml"
    from moprl.subtasks import dumps_subtasks, generate
    from moprl.world import load_world

    world = load_world("four-rooms")
    keep = [s for s in generate(world) if s.name in ("start->d1", "d1->p")]
    subs.write_text(dumps_subtasks(keep, world))
    run = tmp_path / "run"
    assert main(["train", "four-rooms", "--subtasks", str(subs), "--steps", "1024",
                 "--episodes", "30", "--workers", "1", "--out", str(run), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert sorted(doc["trained"]) == ["d1->p", "start->d1"] and doc["steps"] == 1024
    stats = doc["statistics"]
    assert all(v["episodes"] == 30 and v["successes"] == round(v["success"] * 30)
               for v in stats.values())
    assert all(v["success"] >= 0.5 for v in stats.values())  # the shaped learner learns fast
    assert main(["plan", str(run), "F p", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (path,) = out["pareto"]  # the only way to p: through d1
    assert path["subtasks"] == ["start->d1", "d1->p"]
    # the plan's model: each subtask measured again from a fresh start with 2,400
    # controller episodes (kept in the run), the two share no room with obstacles
    kept = json.loads((run / "pairs.json").read_text())
    fresh = {r["second"]: r["completed"] / r["started"] for r in kept["pairs"]
             if r["first"] == ""}
    assert kept["episodes"] == 2400 and set(fresh) == {"start->d1", "d1->p"}
    assert path["success"] == pytest.approx(fresh["start->d1"] * fresh["d1->p"])
    assert abs(path["success"] - stats["start->d1"]["success"]
               * stats["d1->p"]["success"]) < 0.25  # the 30-episode estimates agree roughly
    # the thesis's model: the product of the training's own estimates
    assert main(["plan", str(run), "F p", "--json", "--independent"]) == 0
    (plain,) = json.loads(capsys.readouterr().out)["pareto"]
    assert plain["subtasks"] == path["subtasks"]
    assert plain["success"] == pytest.approx(stats["start->d1"]["success"]
                                             * stats["d1->p"]["success"])
    assert path["cost"] == pytest.approx(stats["start->d1"]["cost"] + stats["d1->p"]["cost"])


def test_train_bad_subtasks_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "four-rooms", "--subtasks", "nope"]) == 2
    assert "no such subtask set" in capsys.readouterr().err


def test_show_with_subtasks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.png"
    assert main(["show", "four-rooms", "--subtasks", "small", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "20 subtasks:" in text and "start->d1" in text
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["show", "four-rooms", "--subtasks", "small", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["subtasks"]) == 20


def test_print_config_round_trips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--print-config writes a file --config reads back; settings stack on the preset."""
    from moprl.learning.config import PpoConfig

    assert main(["train", "--print-config"]) == 0
    text = capsys.readouterr().out
    (tmp_path / "all.toml").write_text(text)
    assert main(["train", "--config", str(tmp_path / "all.toml"), "--print-config",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == PpoConfig().to_json()
    (tmp_path / "some.toml").write_text("learning_rate = 1e-3\nnet_arch = [32]\n"
                                        "[rewards]\nshaping = 0.0\n")
    assert main(["train", "--preset", "thesis", "--config", str(tmp_path / "some.toml"),
                 "--print-config", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    thesis = PpoConfig.preset("thesis").to_json()
    assert doc["learning_rate"] == 0.001 and doc["net_arch"] == [32]
    assert doc["rewards"]["shaping"] == 0.0 and doc["rewards"]["step"] == -0.03
    assert {k: v for k, v in doc.items() if k not in ("learning_rate", "net_arch")} == \
        {k: v for k, v in thesis.items() if k not in ("learning_rate", "net_arch")}


def test_train_shield_flag(capsys: pytest.CaptureFixture[str]) -> None:
    """--shield/--no-shield; on by default (0.2), off in the thesis preset; refused
    without the risk it masks by."""
    def shield(*extra: str) -> bool | None:
        assert main(["train", "--print-config", "--json", *extra]) == 0
        value: bool | None = json.loads(capsys.readouterr().out).get("shield")
        return value

    assert shield() is True and shield("--target", "0.99") is True
    assert shield("--no-shield") is False and shield("--shield") is True
    assert shield("--target", "0.99", "--no-shield") is False
    assert shield("--preset", "thesis") is False
    assert main(["train", "--preset", "thesis", "--shield", "--print-config"]) == 2
    assert "shield needs action_features" in capsys.readouterr().err


@pytest.mark.parametrize(("content", "message"), [
    ("lr = 1\n", "unknown setting 'lr'"),
    ("learning_rate = 'fast'\n", "learning_rate must be a number"),
    ("n_envs = 0\n", "n_envs must be a positive integer"),
    ("pick_mode = 1\n", "pick_mode must be true or false"),
    ("learner = 'jax'\n", "learner must be sb3 or batched or numpy"),
    ("crop_features = true\n", "the batched learner needs"),
    ("[rewards]\ngoal = 'x'\n", "rewards.goal must be a number"),
    ("[rewards]\nbonus = 1\n", "unknown reward setting 'bonus'"),
    ("net_arch = [64, -1]\n", "net_arch must be a list of positive integers"),
    ("n_envs = \n", "not TOML"),
])
def test_bad_config_exit_2(tmp_path: Path, content: str, message: str,
                           capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "ppo.toml"
    path.write_text(content)
    assert main(["train", "four-rooms", "--config", str(path), "--out",
                 str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_train_needs_a_world(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train"]) == 2
    assert "needs a WORLD" in capsys.readouterr().err


def test_config_is_kept_in_the_manifest(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3")
    from moprl.subtasks import dumps_subtasks, generate
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = tmp_path / "subs.toml"
    subs.write_text(dumps_subtasks([s for s in generate(world) if s.name == "start->d1"],
                                   world))
    cfg = tmp_path / "ppo.toml"
    cfg.write_text("n_epochs = 2\nlr_schedule = 'constant'\n")
    run = tmp_path / "run"
    args = ["train", "four-rooms", "--subtasks", str(subs), "--steps", "256", "--episodes",
            "10", "--workers", "1", "--out", str(run), "--no-optimum", "--json"]
    assert main([*args, "--config", str(cfg)]) == 0
    capsys.readouterr()
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["hyperparameters"]["n_epochs"] == 2
    assert manifest["hyperparameters"]["lr_schedule"] == "constant"
    assert main(args) == 2  # other settings than the run's: refused, nothing retrained
    err = capsys.readouterr().err
    assert "other settings" in err and "ppo.n_epochs: 2 there, 10 here" in err
    assert "ppo.lr_schedule: constant there, linear here" in err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread priorities")
def test_every_output_flag_refuses_a_users_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--plot, --dot, show --out and -o leave a file moprl did not write alone (exit 2,
    before any work) unless --force; a file moprl wrote is replaced."""
    hlm = _hlm_file(tmp_path)
    notes = tmp_path / "n.txt"
    for argv in (["plan", "--hlm", str(hlm), "F g", "--plot", str(notes)],
                 ["task", "F g", "--dot", str(notes)],
                 ["show", "four-rooms", "--out", str(notes)],
                 ["subtasks", "generate", "four-rooms", "-o", str(notes)]):
        notes.write_text("notes\n")
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "was not written by moprl" in err and "--force" in err
        assert notes.read_bytes() == b"notes\n"
        assert main([*argv, "--force"]) == 0, argv
        assert notes.read_bytes() != b"notes\n"
        assert main(argv) == 0, argv  # now moprl's own: replaced without --force
        capsys.readouterr()


def test_outputs_never_replace_devices_or_links(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    victim = tmp_path / "victim.png"
    victim.write_text("not a picture")
    link = tmp_path / "link.png"
    link.symlink_to(victim)
    assert main(["show", "four-rooms", "--out", str(link)]) == 2
    assert link.is_symlink() and victim.read_text() == "not a picture"
    capsys.readouterr()
    if os.geteuid() == 0:
        import stat

        fake = tmp_path / "fakenull"
        os.mknod(fake, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        assert main(["show", "four-rooms", "--out", str(fake)]) == 0
        assert stat.S_ISCHR(os.lstat(fake).st_mode)  # still the device, not a PNG


def test_an_interrupt_ends_quietly(monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C: status 130, one line, and further interrupts ignored while the
    interpreter shuts down (they once printed 'Exception ignored in WeakSet')."""
    import signal

    import moprl.cli.tasks as tasks_cli
    from moprl.cli import main

    def interrupted(args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(tasks_cli, "cmd_task", interrupted)
    before = signal.getsignal(signal.SIGINT)
    try:
        assert main(["task", "F g"]) == 130
        assert capsys.readouterr().err == "moprl: interrupted\n"
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
