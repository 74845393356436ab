"""The command line: output, JSON, exit statuses, no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from moprl.cli import main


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


def test_task_unknown_atom_warns(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["task", "F zz", "--world", "four-rooms"]) == 0
    assert "never produced" in capsys.readouterr().err
