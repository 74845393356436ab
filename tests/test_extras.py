"""Optional dependencies: a command that needs a missing extra says which one, exits 2
and writes nothing; the core works without any extra."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from moprl.errors import MoprlError
from moprl.extras import EXTRAS, MissingExtra, missing_modules, require

# A child interpreter in which torch, stable-baselines3 and safetensors cannot be
# imported (as on an install without the learn extra), then runs the moprl command.
BLOCKED = textwrap.dedent("""
    import importlib.abc, sys
    BLOCK = {"torch", "stable_baselines3", "safetensors"}
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCK:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None
    sys.meta_path.insert(0, Block())
    from moprl.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _without_learn(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", BLOCKED, *argv], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize("argv", [
    ["train", "four-rooms", "--subtasks", "small", "--out", "OUT"],
    ["demo", "--out", "OUT"],
    ["run", "OUT", "F g"],
    ["plan", "OUT", "F g", "--plot", "OUT/front.png"],
    ["reproduce", "--quick", "--out", "OUT"],
])
def test_missing_learn_extra_is_a_message(tmp_path: Path, argv: list[str]) -> None:
    out = tmp_path / "run"
    proc = _without_learn(*[a.replace("OUT", str(out)) for a in argv], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "needs the 'learn' extra" in proc.stderr, proc.stderr
    assert "pip install torch==2.13.0" in proc.stderr and "moprl[learn]" in proc.stderr
    assert "torch" in proc.stderr
    assert not out.exists()                  # nothing written, not even a manifest
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_core_commands_need_no_extra(tmp_path: Path) -> None:
    hlm = tmp_path / "hlm.json"
    hlm.write_text(json.dumps({"start": "s0", "start_labels": ["start"], "subtasks": [
        {"name": "a", "from": "s0", "to": "s1", "labels": ["g"], "possible": [],
         "success": 0.9, "cost": 3}]}))
    proc = _without_learn("plan", "--hlm", str(hlm), "F g", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["pareto"][0]["success"] == pytest.approx(0.9)
    proc = _without_learn("task", "F g & G !r3", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["states"] == 3


def test_require_names_extra_and_modules(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(EXTRAS, "fake", ("moprl_no_such_module_x", "numpy"))
    with pytest.raises(MissingExtra) as info:
        require("fake", "the test")
    exc = info.value
    assert isinstance(exc, MoprlError)        # the command line exits 2 on it
    assert exc.modules == ("moprl_no_such_module_x",)   # numpy is installed
    assert "the test needs the 'fake' extra" in str(exc)
    assert 'pip install "moprl[fake]"' in str(exc)
    assert missing_modules("learn") == ()     # this environment has learn installed
