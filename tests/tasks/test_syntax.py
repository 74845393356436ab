"""Parser: Spot's precedence and associativity, round trips, errors."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from moprl.tasks import Formula, ParseError, parse
from tests.tasks.strategies import formulas

a, b, c, d = (Formula.atom(x) for x in "abcd")


def B(op: str, x: Formula, y: Formula) -> Formula:
    return Formula(op, (x, y))


def U(op: str, x: Formula) -> Formula:
    return Formula(op, (x,))


@pytest.mark.parametrize(("text", "expected"), [
    ("!a U b & c", B("&", B("U", U("!", a), b), c)),
    ("a -> b -> c", B("->", a, B("->", b, c))),
    ("a xor b | c", B("|", B("xor", a, b), c)),
    ("a | b xor c", B("|", a, B("xor", b, c))),
    ("a xor b & c", B("xor", a, B("&", b, c))),
    ("a xor b xor c", B("xor", B("xor", a, b), c)),
    ("a <-> b -> c", B("<->", a, B("->", b, c))),
    ("a -> b <-> c", B("->", a, B("<->", b, c))),
    ("a <-> b <-> c", B("<->", a, B("<->", b, c))),
    ("a U b U c", B("U", a, B("U", b, c))),
    ("a R b U c", B("R", a, B("U", b, c))),
    ("a W b M c", B("W", a, B("M", b, c))),
    ("a & b U c", B("&", a, B("U", b, c))),
    ("F a U b", B("U", U("F", a), b)),
    ("X[!] a U b", B("U", U("X[!]", a), b)),
    ("X [!] a", U("X[!]", a)),
    ("a & b -> c | d", B("->", B("&", a, b), B("|", c, d))),
    ("a & b & c", B("&", B("&", a, b), c)),
    ("GFa", U("G", U("F", a))),
    ("FXa", U("F", U("X", a))),
    ("FR4", U("F", Formula.atom("R4"))),
    ("F1", Formula.atom("F1")),
    ("FX", Formula.atom("FX")),
    ("Ftrue", U("F", Formula.const(True))),
    ("1 U 0", B("U", Formula.const(True), Formula.const(False))),
    ("~a && b || c", B("|", B("&", U("!", a), b), c)),
    ("a => b <=> c", B("->", a, B("<->", b, c))),
    ("a ^ b", B("xor", a, b)),
    ('"my atom" & a', B("&", Formula.atom("my atom"), a)),
    ("(!R4 U p) & (!R7 U g)", B("&", B("U", U("!", Formula.atom("R4")), Formula.atom("p")),
                                B("U", U("!", Formula.atom("R7")), Formula.atom("g")))),
])
def test_precedence_matches_spot(text: str, expected: Formula) -> None:
    assert parse(text) == expected


def test_fully_parenthesised_printing() -> None:
    assert str(parse("!a U b & c")) == "(!a U b) & c"
    assert str(parse("F (g & F p)")) == "F (g & F p)"
    assert str(parse("a -> b -> c")) == "a -> (b -> c)"
    assert str(parse('"x y" | FX')) == '"x y" | FX'


@given(formulas(max_depth=5))
def test_round_trip(f: Formula) -> None:
    assert parse(str(f)) == f


@pytest.mark.parametrize(("text", "position", "needle"), [
    ("", 0, "empty formula"),
    ("F", 1, "expected an atom"),
    ("a &", 3, "expected an atom"),
    ("(a", 0, "missing closing parenthesis"),
    ("a)", 1, "unmatched closing parenthesis"),
    ("a b", 2, "expected a binary operator"),
    ("a $ b", 2, "unexpected character '$'"),
    ("X[2] a", 1, "expected '[!]'"),
    ("U a", 0, "expected an atom"),
    ('"abc', 0, "unterminated"),
    ("()", 1, "a formula inside"),
])
def test_parse_errors(text: str, position: int, needle: str) -> None:
    with pytest.raises(ParseError) as info:
        parse(text)
    assert info.value.position == position
    assert needle in info.value.message
    assert isinstance(info.value, ValueError)
    lines = info.value.pretty().splitlines()
    assert lines[2].index("^") - 2 == position


@given(st.text(alphabet="abFGXURWM!&|()[]-<>^~\"01 xortuefls", max_size=30))
def test_fuzz_only_parse_errors(text: str) -> None:
    try:
        f = parse(text)
    except ParseError:
        return
    assert parse(str(f)) == f


@given(st.text(max_size=20))
def test_fuzz_any_text(text: str) -> None:
    with contextlib.suppress(ParseError):
        parse(text)


def test_atoms_and_depth() -> None:
    f = parse("F (g & F p) & G !r3")
    assert f.atoms == {"g", "p", "r3"}
    assert f.depth == 4


def test_holds_definitions() -> None:
    t = [{"a"}, {"a"}, {"b"}]
    assert parse("a U b").holds(t)
    assert not parse("a U c").holds(t)
    assert parse("X true").holds([set()]) and not parse("X[!] true").holds([set()])
    assert parse("X a").holds([{"b"}]) and not parse("X a").holds([{"b"}, {"b"}])
    assert parse("G a").holds([{"a"}]) and not parse("G a").holds([{"a"}, set()])
    assert parse("F b").holds(t) and not parse("F c").holds(t)
    assert parse("a W c").holds([{"a"}, {"a"}])  # G a suffices for weak until
    assert not parse("a M c").holds([{"a"}, {"a"}])
    assert parse("b R a").holds([{"a"}, {"a"}])
    with pytest.raises(ValueError):
        parse("a").holds([])


def test_a_quoted_atom_may_not_hold_control_characters() -> None:
    from moprl.tasks.syntax import ParseError, parse

    with pytest.raises(ParseError, match="control characters"):
        parse('F g | "a\x1b[2J"')
    assert parse('F "a b"') is not None                    # spaces and the like stay fine
