"""The documentation agrees with the program: time estimates and defaults are the same
in --help, the README and the docs pages; every page the site lists exists."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from moprl.cli import build_parser
from moprl.defaults import TIME_ESTIMATES

ROOT = Path(__file__).resolve().parents[1]


def _flat(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def _helps() -> dict[str, str]:
    """Every command's help, description and option helps, flattened."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for name, p in sub.choices.items():
        summary = next((c.help for c in sub._choices_actions if c.dest == name), "") or ""
        parts = [summary, p.description or "", *(a.help or "" for a in p._actions)]
        out[name] = _flat(" ".join(parts))
    return out


DOCS = {p.name: _flat(p.read_text()) for p in (ROOT / "docs").glob("*.md")}
README = _flat((ROOT / "README.md").read_text())


@pytest.mark.parametrize(("key", "command", "pages"), [
    ("demo", "demo", ["quickstart.md"]),
    ("demo_reused", "demo", ["quickstart.md"]),
    ("quick", "reproduce", ["reproducing.md"]),
    ("full", "reproduce", ["reproducing.md"]),
    ("pairs", "plan", ["control.md"]),
])
def test_time_estimates_agree(key: str, command: str, pages: list[str]) -> None:
    phrase = TIME_ESTIMATES[key]
    assert phrase in _helps()[command], f"moprl {command} --help lacks {phrase!r}"
    for page in pages:
        assert phrase in DOCS[page], f"docs/{page} lacks {phrase!r}"
    if key in ("demo", "demo_reused", "quick", "full"):
        assert phrase in README, f"README lacks {phrase!r}"


STALE = ["a few minutes", "under 15 minutes", "takes about 9 minutes", "About 30 s",
         "about 10 minutes", "default 2)"]


def test_no_stale_estimates_or_defaults() -> None:
    texts = {"README": README, **{f"docs/{k}": v for k, v in DOCS.items()},
             **{f"moprl {k} --help": v for k, v in _helps().items()}}
    for where, text in texts.items():
        for stale in STALE:
            assert stale not in text, f"{where} still says {stale!r}"


def test_workers_default_is_the_same_everywhere() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    seen = 0
    for name, p in sub.choices.items():
        for action in p._actions:
            if "--workers" in action.option_strings:
                seen += 1
                assert "(default: cores)" in (action.help or ""), f"moprl {name}"
    assert seen >= 3


def test_readme_install_and_site_pages() -> None:
    assert 'pip install torch==2.13.0 && pip install ".[learn]"' in README
    assert 'pip install -e ".[learn,test,dev,docs' in README
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, flags=re.MULTILINE):
        assert (ROOT / "docs" / page).is_file(), page
