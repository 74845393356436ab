"""docs/tutorial.md is executed: its ``pycon`` blocks, in order, as one doctest, with
the outputs it shows (the tutorial cannot drift from the code)."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"


def tutorial_examples(text: str) -> str:
    """The ``pycon`` blocks of a Markdown text, joined by blank lines."""
    blocks = re.findall(r"^```pycon\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL)
    return "\n".join(blocks)


def test_extracts_every_block() -> None:
    text = "a\n```pycon\n>>> 1 + 1\n2\n\n```\nb\n```python\nx\n```\n```pycon\n>>> 3\n3\n```\n"
    assert tutorial_examples(text) == ">>> 1 + 1\n2\n\n\n>>> 3\n3\n"


def test_tutorial_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("torch")
    monkeypatch.chdir(tmp_path)                    # runs/tiny lands in the temp folder
    monkeypatch.setenv("MOPRL_CACHE_DIR", str(tmp_path / "cache"))
    source = tutorial_examples(TUTORIAL.read_text())
    assert source.count(">>>") >= 20
    test = doctest.DocTestParser().get_doctest(source, {}, "tutorial", str(TUTORIAL), 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"
    assert (tmp_path / "runs" / "tiny" / "manifest.json").is_file()
