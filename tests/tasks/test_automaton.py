"""DFAs: equal to the direct semantics, minimal, with the expected sizes."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from hypothesis import given, settings

from moprl.errors import MoprlError
from moprl.tasks import Dfa, Formula, Monitor, compile
from tests.tasks.strategies import formulas, traces

THESIS_FORMULAS = [
    "F g | F p", "F (g & F p)", "F g", "F g & G !r3", "F (g & F (p & F (g & F start)))",
    "F g | F y", "(!R4 U p) & (!R7 U g)", "F y & F c & F p & F g",
    "F (p & F g)", "F g & F start & F p & F d1 & F d2",
    "F g & F start & F p & F d1 & F d2 & F d3 & F d4", "F g & F p & G !R5",
    "F (g & F (p & F (g & F start))) | (F y & (F (g & F y & (F p & (F c & (F g & (F p & "
    "F start)))))))",
    "F y & F c & F p & F g & F d3", "F y & F c & F p & F g & F d3 & F d7",
]


@given(formulas(), traces())
def test_dfa_equals_semantics(f: Formula, trace: list[frozenset[str]]) -> None:
    dfa = compile(f)
    assert dfa.accepts(trace) == f.holds(trace)


@settings(max_examples=40)
@given(formulas())
def test_dfa_exhaustive_short_traces(f: Formula) -> None:
    dfa = compile(f)
    letters = [frozenset(s) for r in range(3) for s in itertools.combinations("abc", r)]
    for n in range(1, 4):
        for trace in itertools.product(letters, repeat=n):
            assert dfa.accepts(list(trace)) == f.holds(list(trace)), (str(f), trace)


def assert_minimal(dfa: Dfa) -> None:
    """No two states accept the same continuations (pairwise product exploration)."""
    n = dfa.num_states
    for p in range(n):
        for q in range(p + 1, n):
            seen = {(p, q)}
            stack = [(p, q)]
            distinct = False
            while stack and not distinct:
                x, y = stack.pop()
                if dfa.accepting[x] != dfa.accepting[y]:
                    distinct = True
                    break
                for c in range(len(dfa.alphabet)):
                    nxt = (int(dfa.table[x, c]), int(dfa.table[y, c]))
                    if nxt not in seen:
                        seen.add(nxt)
                        stack.append(nxt)
            assert distinct, f"states {p} and {q} are equivalent"


@settings(max_examples=60)
@given(formulas())
def test_minimal_random(f: Formula) -> None:
    assert_minimal(compile(f))


@pytest.mark.parametrize(("text", "states"), [
    ("F g", 2), ("F g & G !r3", 3), ("F (g & F p)", 3), ("(!r4 U p) & (!r7 U g)", 5),
    ("F a & F b & F c & F d & F e & F f", 64),
    ("F g & F start & F p & F d1 & F d2 & F d3 & F d4", 128),
    ("G a", 3), ("true", 2), ("false", 1),
])
def test_state_counts(text: str, states: int) -> None:
    dfa = compile(text)
    assert dfa.num_states == states
    assert_minimal(dfa)


def test_sink_exactly_when_violable() -> None:
    assert compile("F g").rejecting_sink is None
    dfa = compile("F g & G !r3")
    sink = dfa.rejecting_sink
    assert sink is not None and not dfa.is_accepting(sink)
    assert all(dfa.step(sink, set(s)) == sink for s in [(), ("g",), ("r3",)])
    assert dfa.step(dfa.step(dfa.initial, {"r1"}), {"r3"}) == sink


def test_seven_f_is_fast() -> None:
    t = time.perf_counter()
    dfa = compile("F g & F start & F p & F d1 & F d2 & F d3 & F d4")
    assert time.perf_counter() - t < 0.5
    assert dfa.num_states == 128


def test_given_letters_alphabet() -> None:
    letters = [{"r1", "start"}, {"r1"}, {"d1"}, {"r2"}, {"r2", "p"}, {"r3"}, {"r4", "g"}]
    dfa = compile("F g & G !r3", letters=letters)
    assert dfa.num_states == 3
    assert dfa.accepts([{"r1", "start"}, {"d1"}, {"r4", "g"}])
    assert not dfa.accepts([{"r1", "start"}, {"r3"}, {"r4", "g"}])
    # letters only differ in atoms the formula ignores: one column each
    assert len(dfa.alphabet) == 3
    # a letter outside the alphabet is refused
    with pytest.raises(MoprlError):
        dfa.step(0, {"g", "r3"})


def test_letters_restrict_minimality() -> None:
    """Over letters where a and b never hold together, F(a & b) can never accept."""
    dfa = compile("F (a & b) | G c", letters=[{"a"}, {"b"}, {"c"}, set()])
    assert_minimal(dfa)
    assert not dfa.accepts([{"a"}, {"b"}])


def test_unknown_atoms_ignored() -> None:
    dfa = compile("F g")
    assert dfa.accepts([{"r1", "zzz"}, {"g", "r4"}])


def test_safety_guarantee_flags() -> None:
    assert compile("G !r3").is_safety and not compile("G !r3").is_guarantee
    assert compile("F g").is_guarantee and not compile("F g").is_safety
    both = compile("F g & G !r3")
    assert not both.is_safety and not both.is_guarantee


def test_monitor_verdicts() -> None:
    m = Monitor(compile("F g & G !r3"))
    assert m.verdict == "pending"
    assert m.step({"r1"}) == "pending"
    assert m.step({"g", "r4"}) == "accepted"
    m.reset()
    assert m.step({"r3"}) == "rejected"
    assert m.step({"g"}) == "rejected"


def test_dot_output() -> None:
    dot = compile("F g & G !r3").to_dot()
    assert dot.startswith('digraph "task"') and "doublecircle" in dot and "q2" in dot


def test_too_many_atoms_needs_letters() -> None:
    text = " | ".join(f"F a{i}" for i in range(17))
    with pytest.raises(MoprlError, match="give the letters"):
        compile(text)
    dfa = compile(text, letters=[{f"a{i}"} for i in range(17)] + [set()])
    assert dfa.num_states == 2 and len(dfa.alphabet) == 18


def test_thesis_formulas_compile_quickly() -> None:
    for text in THESIS_FORMULAS:
        t = time.perf_counter()
        dfa = compile(text)
        assert time.perf_counter() - t < 1.0, text
        assert dfa.num_states >= 2
        assert np.all(dfa.table < dfa.num_states)


@settings(max_examples=150, deadline=None)
@given(formulas(atoms=("a", "b"), max_depth=3), formulas(atoms=("c", "d"), max_depth=3),
       formulas(atoms=("e",), max_depth=2))
def test_product_of_independent_conjuncts_equals_progression(f: Formula, g: Formula,
                                                             h: Formula) -> None:
    """A conjunction of parts over disjoint atoms is built as the product of the
    parts' automata; it must be the very same minimal DFA (same numbering) as one
    progression over the whole formula, over the full alphabet and over a world-like
    alphabet (one atom at a time)."""
    from moprl.tasks.automaton import _compile, _independent_conjuncts

    whole = Formula("&", (Formula("&", (f, g)), h))
    letters = [set(), {"a"}, {"b"}, {"c"}, {"d"}, {"e"}, {"a", "c"}]
    for alphabet in (None, letters):
        fast = compile(whole, letters=alphabet)
        slow = _compile(whole, alphabet, 10**6)
        assert fast.atoms == slow.atoms and fast.alphabet == slow.alphabet
        assert np.array_equal(fast.table, slow.table)
        assert np.array_equal(fast.accepting, slow.accepting)
    groups = _independent_conjuncts(whole)
    assert len(groups) >= 1 + (bool(f.atoms) and bool(g.atoms))
    for x, y in itertools.combinations(groups, 2):
        assert not x.atoms & y.atoms


def test_many_independent_goals_compile_over_world_letters() -> None:
    """F a0 & ... & F a13 (16,384 states), which by one progression over the full
    alphabet needed minutes and gigabytes: over a world's letters it is a product."""
    from moprl.world.generate import rooms_grid

    goals = {f"a{i}": ((i * 3) % 10, (i * 7) % 10) for i in range(14)}
    world = rooms_grid(10, 10, goals=goals)
    dfa = compile(" & ".join(f"F a{i}" for i in range(14)), letters=world.letters)
    assert dfa.num_states == 2**14
    assert dfa.accepts([{"a" + str(i)} for i in range(14)])
    assert not dfa.accepts([{"a" + str(i)} for i in range(13)])
    with pytest.raises(MoprlError, match="more than 20,000,000 transitions"):
        compile(" & ".join(f"F a{i}" for i in range(14)))  # full alphabet: refused at once


@pytest.mark.parametrize(("task", "first", "after"), [
    ("true", {"a"}, "accepted"), ("false", {"a"}, "rejected"),
    ("a", {"a"}, "accepted"), ("a", set(), "rejected"),
    ("!a", {"a"}, "rejected"), ("X a", set(), "accepted"),  # weak next: the last position
    ("X[!] a", {"a"}, "pending"), ("G a", {"a"}, "accepted"), ("G a", set(), "rejected"),
    ("F a", set(), "pending"), ("a U b", {"a"}, "pending"), ("a U b", set(), "rejected"),
])
def test_monitor_on_the_empty_trace_and_the_first_letter(task: str, first: set[str],
                                                         after: str) -> None:
    """Before any letter nothing is decided (LTLf traces are non-empty), even for a
    task that every or no trace satisfies; the first letter decides as the finite
    semantics says: accepted iff that one-letter trace satisfies the task, rejected
    iff no continuation can."""
    from moprl.tasks import parse

    m = Monitor(compile(task, letters=[set(), {"a"}, {"b"}, {"a", "b"}]))
    assert m.verdict == "pending" and m.steps == 0
    assert m.step(first) == after
    assert (after == "accepted") == parse(task).holds([first])
    m.reset()
    assert m.verdict == "pending" and m.steps == 0


@settings(max_examples=100, deadline=None)
@given(formulas(), traces())
def test_monitor_follows_the_finite_semantics(f: Formula, trace: list[frozenset[str]],
                                              ) -> None:
    """After every prefix: accepted iff the prefix satisfies the task; rejected only
    if no extension of it can (checked on every one-letter extension too)."""
    m = Monitor(compile(f))
    for i, letter in enumerate(trace, start=1):
        verdict = m.step(letter)
        prefix = trace[:i]
        assert (verdict == "accepted") == f.holds(prefix)
        if verdict == "rejected":
            assert not any(f.holds([*prefix, lt]) for lt in (frozenset(), frozenset("abcd")))


def test_task_kind() -> None:
    assert compile("G !a").kind == "safety"
    assert compile("F a").kind == "guarantee"
    assert compile("a").kind == "safety and guarantee"
    assert compile("F a & G !b").kind == "mixed"


def test_chains_of_one_operator_compile_in_linear_time(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """F F ... F g (1,000 F once took 51 s), G F ... G F g (30,000 once ran out of
    memory): the same automaton as F g and G F g, built at once."""
    import time

    from moprl.tasks.automaton import compile

    monkeypatch.setenv("MOPRL_MAX_FORMULA_SIZE", "100000")
    t0 = time.monotonic()
    many_f = compile("F " * 4000 + "g")
    many_gf = compile("G F " * 20000 + "g")
    assert time.monotonic() - t0 < 20
    for big, small in ((many_f, compile("F g")), (many_gf, compile("G F g"))):
        assert big.num_states == small.num_states
        assert (big.table == small.table).all() and (big.accepting == small.accepting).all()


def test_state_descriptions_are_cut() -> None:
    from moprl.tasks.automaton import DESCRIBE_CHARS, compile

    dfa = compile("X " * 1500 + "g")
    assert dfa.num_states == 1503
    assert max(len(d) for d in dfa.state_formulas) <= DESCRIBE_CHARS
    assert any(d.endswith("...") for d in dfa.state_formulas)


def test_task_size_and_work_are_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    """X 20,000 times, and a0 U a1 U ... a17 over ten atoms (which once ran past 60 s),
    are refused naming the limit and how to raise it."""
    from moprl.cli import main
    from moprl.tasks.automaton import MAX_FORMULA_SIZE, DfaTooLargeError, compile

    with pytest.raises(DfaTooLargeError, match=r"20,001 operators and atoms; the limit is "
                                               r"2,000.*MOPRL_MAX_FORMULA_SIZE"):
        compile("X " * 20000 + "g")
    compile("X " * (MAX_FORMULA_SIZE - 1) + "g")                 # at the limit: fine
    monkeypatch.setenv("MOPRL_MAX_DFA_WORK", "200000")
    chain = " U ".join(f"a{i % 10}" for i in range(18))
    with pytest.raises(DfaTooLargeError, match=r"more than 200,000 steps of work.*"
                                               r"MOPRL_MAX_DFA_WORK"):
        compile(chain)
    assert main(["task", chain]) == 2
    compile("F (a & F (b & F (c & F d)))")                       # ordinary tasks: far below
