"""Optional Spot backend (``pip install moprl[spot]``; Spot is GPL).

Used only as a test oracle and to report the automaton sizes the thesis used;
nothing else in moprl imports this module. Every function raises
:class:`SpotUnavailable` when Spot is not installed.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from moprl.errors import MoprlError
from moprl.tasks.automaton import Dfa
from moprl.tasks.syntax import Formula, parse

# Lazy imports: Spot (optional, GPL) is imported where it is used.


class SpotUnavailable(MoprlError):
    """Spot is not installed (``pip install moprl[spot]``)."""


def _spot() -> Any:
    try:
        import spot
    except ImportError:
        raise SpotUnavailable("this needs Spot: pip install 'moprl[spot]'") from None
    return spot


def available() -> bool:
    """Whether Spot can be imported."""
    try:
        _spot()
    except SpotUnavailable:
        return False
    return True


def buchi_size(formula: str | Formula) -> tuple[int, int]:
    """(states, edges) of Spot's state-based Büchi automaton for the formula read as
    LTL, with the thesis's options ``('Buchi', 'state-based', 'small')``."""
    spot = _spot()
    f = formula if isinstance(formula, str) else str(formula)
    aut = spot.translate(spot.formula(f), "Buchi", "state-based", "small")
    return int(aut.num_states()), int(aut.num_edges())


def buchi_automaton(formula: str | Formula) -> Any:
    """Spot's state-based Büchi automaton for the formula read as LTL (the thesis's)."""
    spot = _spot()
    f = formula if isinstance(formula, str) else str(formula)
    return spot.translate(spot.formula(f), "Buchi", "state-based", "small")


def finite_automaton(formula: str | Formula) -> Any:
    """Spot's automaton on finite words for the LTLf formula (``from_ltlf``,
    translation, ``to_finite``)."""
    spot = _spot()
    f = formula if isinstance(formula, str) else str(formula)
    return spot.to_finite(spot.translate(spot.from_ltlf(spot.formula(f)), "small", "sbacc"))


def equivalence_counterexample(dfa: Dfa, formula: str | Formula | None = None,
                               ) -> list[frozenset[str]] | None:
    """A trace on which ``dfa`` and Spot disagree, or ``None`` if they agree on
    every non-empty trace over the DFA's alphabet.

    :param dfa: our automaton.
    :param formula: the formula (default: the one the DFA was built from).
    """
    _spot()
    import buddy  # shipped inside the spot package, importable once spot is loaded

    f = formula if formula is not None else dfa.formula
    if f is None:
        raise ValueError("no formula to compare with")
    text = f if isinstance(f, str) else str(f)
    parse(text)  # our parser must accept what we hand to Spot
    aut = finite_automaton(text)
    aps = [str(p) for p in aut.ap()]
    var = {ap: aut.register_ap(ap) for ap in aps}
    letter_bdds = []
    for c in range(len(dfa.alphabet)):
        letter = dfa.letter(c)
        b = buddy.bddtrue
        for ap in aps:
            b = b & (buddy.bdd_ithvar(var[ap]) if ap in letter else buddy.bdd_nithvar(var[ap]))
        letter_bdds.append(b)
    out = {s: [(e.dst, e.cond) for e in aut.out(s)] for s in range(aut.num_states())}
    acc = {s: bool(aut.state_is_accepting(s)) for s in range(aut.num_states())}
    start = (dfa.initial, frozenset({int(aut.get_init_state_number())}))
    seen = {start: []}  # type: dict[tuple[int, frozenset[int]], list[frozenset[str]]]
    queue = deque([start])
    while queue:
        q, states = queue.popleft()
        trace = seen[(q, states)]
        for c, lb in enumerate(letter_bdds):
            q2 = int(dfa.table[q, c])
            s2 = frozenset(dst for s in states for dst, cond in out[s]
                           if (cond & lb) != buddy.bddfalse)
            t2 = [*trace, dfa.letter(c)]
            if bool(dfa.accepting[q2]) != any(acc[s] for s in s2):
                return t2
            key = (q2, s2)
            if key not in seen:
                seen[key] = t2
                queue.append(key)
    return None
