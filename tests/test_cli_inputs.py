"""The command line against edited and hostile files: every one exits 2 with a
located one-line message (never a traceback, never exit 1), and nothing outside
moprl's own files is opened or changed."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from moprl.cli import main

pytest.importorskip("stable_baselines3")

TASK = "F d1"


def _edit(run: Path, change: Callable[[dict[str, Any]], None]) -> None:
    """Change the manifest (and its backup, so nothing restores it)."""
    for name in ("manifest.json", "manifest.backup.json"):
        doc = json.loads((run / name).read_text())
        change(doc)
        (run / name).write_text(json.dumps(doc))


def _fails_cleanly(argv: list[str], capsys: pytest.CaptureFixture[str], *needles: str,
                   ) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "Traceback" not in err and lines[-1].startswith("moprl: error: ")
    assert all(line.startswith("moprl: note: ") for line in lines[:-1])
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize(("change", "needle"), [
    (lambda d: d["hyperparameters"].update(net_arch="big"), "net_arch must be"),
    (lambda d: d["hyperparameters"].update(bogus=1), "unknown setting 'bogus'"),
    (lambda d: d["hyperparameters"].update(window=100000), "window must be"),
    (lambda d: d["hyperparameters"].update(codes=1), "codes must be"),
    (lambda d: d["config"].update(seed="abc"), "config.seed must be a whole number"),
    (lambda d: d["statistics"]["start->d1"].update(episodes=int("9" * 5000)), "JSON"),
])
def test_edited_manifests_exit_2(tiny_run: Path, capsys: pytest.CaptureFixture[str],
                                 change: Callable[[dict[str, Any]], None], needle: str,
                                 ) -> None:
    if needle == "JSON":  # an integer beyond Python's 4,300-digit conversion limit
        for name in ("manifest.json", "manifest.backup.json"):
            text = (tiny_run / name).read_text().replace('"episodes": 20',
                                                          '"episodes": ' + "9" * 5000, 1)
            (tiny_run / name).write_text(text)
    else:
        _edit(tiny_run, change)
    _fails_cleanly(["plan", str(tiny_run), TASK], capsys, needle, "manifest")


def test_a_weights_entry_that_is_a_string_exits_2(
        tiny_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Running the policy says which entry is damaged; planning notes it and plans
    with the training estimates."""
    _edit(tiny_run, lambda d: d["weights"].update({"start->d1": "policies/x"}))
    _fails_cleanly(["run", str(tiny_run), TASK, "--episodes", "5"], capsys,
                   "no weights recorded for subtask 'start->d1'")
    assert main(["plan", str(tiny_run), TASK]) == 0
    assert "no usable weights entry for start->d1" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["../outside.safetensors", "absolute", "link"])
def test_weights_outside_the_run_are_never_opened(
        tiny_run: Path, capsys: pytest.CaptureFixture[str], where: str) -> None:
    """A weights path leading out of the run (``..``, absolute, or a symbolic link
    inside the run) is refused before anything is opened, with a matching hash or
    not, so the message cannot tell whether such a file exists."""
    doc = json.loads((tiny_run / "manifest.json").read_text())
    entry = doc["weights"]["start->d1"]
    outside = tiny_run.parent / "outside.safetensors"
    outside.write_bytes((tiny_run / entry["file"]).read_bytes())  # the same hash
    if where == "absolute":
        target = str(outside)
    elif where == "link":
        (tiny_run / "policies" / "link.safetensors").symlink_to(outside)
        target = "policies/link.safetensors"
    else:
        target = where
    _edit(tiny_run, lambda d: d["weights"]["start->d1"].update(file=target))
    _fails_cleanly(["run", str(tiny_run), TASK, "--episodes", "5"], capsys,
                   "not inside the run directory", "nothing was opened")
    # a file that does not exist out there gets the same message: nothing is revealed
    missing = "../no-such-file.safetensors" if where != "absolute" else "/no/such.safetensors"
    _edit(tiny_run, lambda d: d["weights"]["start->d1"].update(file=missing))
    _fails_cleanly(["run", str(tiny_run), TASK, "--episodes", "5"], capsys,
                   "not inside the run directory", "nothing was opened")


def test_nan_weights_with_a_matching_hash_are_refused(
        tiny_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import torch
    from safetensors.torch import load_file, save_file

    from moprl.learning.store import sha256_file

    doc = json.loads((tiny_run / "manifest.json").read_text())
    file = tiny_run / doc["weights"]["start->d1"]["file"]
    state = load_file(str(file))
    first = next(k for k, t in state.items() if t.is_floating_point())
    state[first] = torch.full_like(state[first], math.nan)
    save_file(state, str(file))
    digest = sha256_file(file)
    _edit(tiny_run, lambda d: d["weights"]["start->d1"].update(sha256=digest))
    _fails_cleanly(["plan", str(tiny_run), TASK], capsys, "NaN or infinite")


def test_a_huge_weights_file_is_not_hashed(
        tiny_run: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import moprl.learning.store as store

    monkeypatch.setattr(store, "MAX_WEIGHTS_BYTES", 100)
    hashed: list[Path] = []
    monkeypatch.setattr(store, "sha256_file", lambda p: hashed.append(p) or "")
    _fails_cleanly(["plan", str(tiny_run), TASK], capsys, "more than the 100 bytes")
    assert not hashed


@pytest.mark.parametrize(("setting", "needle"), [
    ("gamma = 5", "gamma must be"), ("clip_range = 1e300", "clip_range must be"),
    ("ent_coef = -1e308", "ent_coef must be"), ("codes = 1", "codes must be"),
    ("window = 100000", "window must be"), ("n_steps = 1000000000000", "n_steps must be"),
    ("net_arch = [1000000, 1000000]", "net_arch must have"),
    ("max_steps = 1000000000000", "max_steps must be"),
    ("n_steps = " + "9" * 5000, "not TOML"),
])
def test_bad_learner_settings_are_refused_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], setting: str, needle: str,
        ) -> None:
    config = tmp_path / "ppo.toml"
    config.write_text(setting + "\n")
    out = tmp_path / "run"
    _fails_cleanly(["train", "four-rooms", "--subtasks", "small", "--steps", "64",
                    "--config", str(config), "--out", str(out)], capsys, needle)
    assert not out.exists()


def test_unbounded_inputs_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MOPRL_MAX_INPUT_BYTES", "100000")
    _fails_cleanly(["plan", "--hlm", "/dev/zero", "F g"], capsys, "larger than 100,000",
                   "MOPRL_MAX_INPUT_BYTES")
    _fails_cleanly(["train", "four-rooms", "--config", "/dev/zero", "--out",
                    str(tmp_path / "r")], capsys, "larger than 100,000")
    assert not (tmp_path / "r").exists()
    hlm = tmp_path / "h.json"
    atoms = [f"a{i}" for i in range(26)]
    hlm.write_text(json.dumps({"start": "s0", "subtasks": [
        {"name": "a", "from": "s0", "to": "s1", "labels": ["g"], "possible": atoms,
         "success": 0.9, "cost": 1.0}]}))
    _fails_cleanly(["plan", "--hlm", str(hlm), " & ".join(["F g", *atoms])], capsys,
                   "possible lists 26 atoms; at most 16")


@pytest.mark.parametrize(("label", "needle"), [("9lives", "not a valid atom"),
                                               ("true", "reserved word"),
                                               ("X", "reserved word")])
def test_model_labels_must_be_atoms(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                    label: str, needle: str) -> None:
    hlm = tmp_path / "h.json"
    hlm.write_text(json.dumps({"start": "s0", "subtasks": [
        {"name": "a", "from": "s0", "to": "s1", "labels": [label], "success": 0.9,
         "cost": 1.0}]}))
    _fails_cleanly(["plan", "--hlm", str(hlm), "F g"], capsys, needle)


def test_a_byte_order_mark_is_accepted(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       ) -> None:
    from moprl.world import load_world

    world = tmp_path / "w.toml"
    world.write_bytes(b"\xef\xbb\xbf" + load_world("four-rooms").to_toml().encode())
    assert main(["show", str(world), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "four-rooms"


def test_a_damaged_optimum_cache_entry_is_recomputed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    """Deep nesting, a negative, NaN, infinite or huge cost: the entry is ignored
    with a note, computed again and rewritten; the manifest holds standard JSON."""
    from moprl.learning.store import compute_optima
    from moprl.subtasks import builtin_set
    from moprl.world import load_world

    monkeypatch.setenv("MOPRL_CACHE_DIR", str(tmp_path))
    world = load_world("four-rooms")
    sub = [s for s in builtin_set("four-rooms/small", world) if s.name == "d3->d4"]
    good = compute_optima(world, sub, 100)
    (entry,) = (tmp_path / "optima").iterdir()
    for bad in ("[" * 100_000, '{"optimum": {"success": 1.0, "cost": -5.0}}',
                '{"optimum": {"success": 1.0, "cost": NaN}}',
                '{"optimum": {"success": 1.0, "cost": Infinity}}',
                '{"optimum": {"success": 1.0, "cost": 1e308}}',
                '{"optimum": {"success": 2.0, "cost": 3.0}}'):
        entry.write_text(bad)
        with caplog.at_level("WARNING", logger="moprl"):
            assert compute_optima(world, sub, 100) == good
        assert "ignored" in caplog.text and str(entry) in caplog.text
        caplog.clear()
        kept = good["d3->d4"]
        assert kept is not None and json.loads(entry.read_text())["optimum"] == kept.to_json()


def test_a_subtask_that_can_never_succeed_is_noted(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Its goal is cut off from its start inside the area: a note, not silence."""
    subs = tmp_path / "s.toml"
    subs.write_text("[[subtask]]\nname = \"cut\"\nstart = [1, 1]\ngoal = [3, 1]\n"
                    "area = [0, 0, 8, 8]\nexclude = [[2, 1], [2, 2], [1, 2], [3, 2]]\n"
                    "[[subtask]]\nname = \"fine\"\nstart = [1, 1]\ngoal = [1, 3]\n"
                    "area = [0, 0, 8, 8]\n")
    assert main(["show", "four-rooms", "--subtasks", str(subs)]) == 0
    err = capsys.readouterr().err
    assert "subtask 1 ('cut'): the goal [3, 1] cannot be reached" in err
    assert "'fine'" not in err


def test_json_on_an_unsatisfiable_task(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    hlm = tmp_path / "h.json"
    hlm.write_text(json.dumps({"start": "s0", "subtasks": [
        {"name": "a", "from": "s0", "to": "s1", "labels": ["g"], "success": 0.9,
         "cost": 1.0}]}))
    assert main(["plan", "--hlm", str(hlm), "F p", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["satisfiable"] is False and doc["pareto"] == [] and doc["reason"]


def test_run_json_unsat_and_conflicting_picks(
        tiny_run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(tiny_run_dir), "F g", "--json", "--episodes", "5"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["task"] == "F g" and doc["satisfiable"] is False and doc["paths"] == []
    _fails_cleanly(["run", str(tiny_run_dir), TASK, "--all", "--pick", "2"], capsys,
                   "--all simulates every Pareto path and --pick chooses one")


def test_training_without_the_learn_extra_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "torch" else real(name, *a))
    out = tmp_path / "run"
    _fails_cleanly(["train", "four-rooms", "--steps", "64", "--out", str(out)], capsys,
                   "needs the 'learn' extra", "missing: torch", "pip install")
    assert not out.exists()


def test_a_model_file_with_a_huge_integer_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    hlm = tmp_path / "h.json"
    hlm.write_text('{"start": "s0", "subtasks": [{"name": "a", "from": "s0", "to": "s1", '
                   '"labels": ["g"], "success": 1, "cost": ' + "9" * 5000 + "}]}")
    _fails_cleanly(["plan", "--hlm", str(hlm), "F g"], capsys, "h.json: invalid JSON")
    hlm.write_text('{"start": "s0", "subtasks": [{"name": "a", "from": "s0", "to": "s1", '
                   '"labels": ["g"], "success": NaN, "cost": 1}]}')
    _fails_cleanly(["plan", "--hlm", str(hlm), "F g"], capsys, "NaN is not standard JSON")


def test_smaller_inputs_of_the_third_probe(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Each once passed silently or did the unexpected: a world with no subtasks trained
    nothing with exit 0, --only '' ran every section, --max-steps-per-subtask below one
    round trained a full round, --hoa - wrote a file named '-'."""
    from moprl.cli import main

    one = tmp_path / "one.toml"
    assert main(["worlds", "generate", "--rooms", "1x1", "-o", str(one)]) == 0
    out = tmp_path / "run"
    assert main(["train", str(one), "--out", str(out)]) == 2
    assert "no subtasks to train" in capsys.readouterr().err and not out.exists()
    assert main(["train", "four-rooms", "--subtasks", "small", "--steps", "256",
                 "--target", "0.99", "--max-steps-per-subtask", "1", "--out", str(out)]) == 2
    assert "less than one round of the budget" in capsys.readouterr().err
    assert not out.exists()
    for only in ("", " ", ","):
        assert main(["reproduce", "--only", only, "--out", str(tmp_path / "rep")]) == 2
        assert "--only: no section named" in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)
    assert main(["task", "F g", "--hoa", "-"]) == 0
    assert capsys.readouterr().out.startswith("HOA: v1\n")
    assert not (tmp_path / "-").exists()
    assert main(["task", "F g", "--dot", "-"]) == 0
    assert capsys.readouterr().out.startswith("digraph")
    assert main(["task", "F g", "--dot", "-", "--hoa", "-"]) == 2


def test_report_says_when_no_task_is_satisfiable(tiny_run_dir: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    from moprl.cli import main

    page = tmp_path / "r.html"
    assert main(["report", str(tiny_run_dir), "G !start", "-o", str(page),
                 "--episodes", "10"]) == 1                       # as plan says: 1
    assert page.is_file() and "no subtask sequence satisfies" in capsys.readouterr().err
    assert main(["report", str(tiny_run_dir), "G !start", "F p", "-o", str(page),
                 "--episodes", "10"]) == 0
