"""The DFA in HOA: Spot's finite-word encoding, read back by Spot and compared by
language with Spot's own translation of the formula."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings

from moprl.cli import main
from moprl.tasks import Formula, compile
from tests.tasks.strategies import formulas
from tests.tasks.test_automaton import THESIS_FORMULAS


def test_hoa_structure_of_a_small_task() -> None:
    dfa = compile("F g & G !r3")
    text = dfa.to_hoa()
    assert text.startswith("HOA: v1\n") and text.endswith("--END--\n")
    assert f"States: {dfa.num_states + 1}\n" in text
    assert 'AP: 3 "g" "r3" "alive"\n' in text
    assert "Acceptance: 1 Inf(0)\n" in text
    states = re.findall(r"^State: (\d+)( \{0\})?$", text, flags=re.MULTILINE)
    accepting = [int(q) for q, acc in states if acc]
    assert accepting == [dfa.num_states]               # only the "ended" state
    # the trace may end (!alive) exactly in the DFA's accepting states and after the end
    edges: dict[int, list[str]] = {}
    for block in text.split("--BODY--\n")[1].split("State: ")[1:]:
        head, *rows = block.strip().splitlines()
        edges[int(head.split()[0])] = [r for r in rows if r.startswith("[")]
    ends = {q for q, rows in edges.items() if any(r.startswith("[!2] ") for r in rows)}
    assert ends == {q for q in range(dfa.num_states) if dfa.accepting[q]} | {dfa.num_states}
    with pytest.raises(ValueError, match="alive atom"):
        compile("F alive").to_hoa()


def test_cli_writes_hoa(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "task.hoa"
    assert main(["task", "F (p & F g)", "--hoa", str(out)]) == 0
    assert out.read_text() == compile("F (p & F g)").to_hoa(name="F (p & F g)")
    assert f"wrote {out}" in capsys.readouterr().out
    assert main(["task", "F alive", "--hoa", str(tmp_path / "x.hoa")]) == 2


spot = pytest.importorskip("spot")


def _same_language_as_spot(dfa_text: str, formula: str) -> bool:
    ours = spot.automaton(dfa_text)
    ref = spot.translate(spot.from_ltlf(spot.formula(formula)))
    return bool(spot.are_equivalent(ours, ref))


@pytest.mark.parametrize("text", THESIS_FORMULAS)
def test_thesis_tasks_read_back_by_spot(text: str) -> None:
    assert _same_language_as_spot(compile(text).to_hoa(), text)


@settings(max_examples=80, deadline=None)
@given(formulas(max_depth=3))
def test_random_tasks_read_back_by_spot(f: Formula) -> None:
    assert _same_language_as_spot(compile(f).to_hoa(), str(f))


def test_the_comparison_can_fail() -> None:
    assert not _same_language_as_spot(compile("F a").to_hoa(), "G a")
    assert not _same_language_as_spot(compile("X a").to_hoa(), "X[!] a")   # weak vs strong
