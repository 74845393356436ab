"""Spot as an oracle (runs when the spot extra is installed, as in CI)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

from moprl.tasks import Formula, compile
from tests.tasks.strategies import formulas
from tests.tasks.test_automaton import THESIS_FORMULAS

spot = pytest.importorskip("spot")

from moprl.tasks.spot import buchi_size, equivalence_counterexample  # noqa: E402


@pytest.mark.parametrize("text", THESIS_FORMULAS)
def test_thesis_formulas_equal_spot(text: str) -> None:
    assert equivalence_counterexample(compile(text)) is None


@settings(max_examples=150)
@given(formulas())
def test_random_formulas_equal_spot(f: Formula) -> None:
    assert equivalence_counterexample(compile(f)) is None


@given(formulas(max_depth=3))
def test_parser_agrees_with_spot(f: Formula) -> None:
    """Our printed formula means the same to Spot as to us (structure after Spot's
    own simplifications is compared through languages)."""
    assert equivalence_counterexample(compile(f), str(f)) is None


@pytest.mark.parametrize(("text", "size"), [
    ("F g", (2, 3)), ("F (p & F g)", (3, 6)), ("F (g & F (p & F (g & F start)))", (5, 14)),
    ("F g & F start & F p & F d1 & F d2", (32, 243)),
    ("F g & F start & F p & F d1 & F d2 & F d3 & F d4", (128, 2187)),
    ("F g & F p & G !R5", (4, 9)), ("F y & F c & F p & F g", (16, 81)),
    ("F (g & F (p & F (g & F start))) | (F y & (F (g & F y & (F p & (F c & (F g & (F p & "
     "F start)))))))", (19, 100)),
    ("F y & F c & F p & F g & F d3", (32, 243)),
    ("F y & F c & F p & F g & F d3 & F d7", (64, 729)),
])
def test_thesis_buchi_sizes(text: str, size: tuple[int, int]) -> None:
    """Thesis Table 5.6, automaton column."""
    assert buchi_size(text) == size


def test_oracle_finds_a_wrong_automaton() -> None:
    """The oracle can fail: our DFA of F a compared with the formula G a."""
    assert equivalence_counterexample(compile("F a"), "G a") is not None
