"""Minimal complete DFAs for LTLf formulas, built by formula progression.

Construction (no external tool):

1. The formula is put in negation normal form (NNF) over ``true false a !a & |
   X X[!] F G U R W M`` and every NNF subformula gets an integer id (hash-consing).
2. An automaton state is a positive Boolean combination, kept in a canonical
   disjunctive normal form (a set of clauses without subsumed ones), of
   *obligations* on the rest of the trace: ``Xw f`` ("if there is a next step, f
   holds there") or ``Xs f`` ("there is a next step and f holds there").
3. Reading a letter progresses every obligation through the one-step expansion
   laws (``F f = f | Xs F f``, ``G f = f & Xw G f``, ``f U g = g | (f & Xs(f U g))``,
   ``f R g = g & (f | Xw(f R g))``, ``f W g = g | (f & Xw(f W g))``,
   ``f M g = g & (f | Xs(f M g))``). A state accepts (the trace may end here) iff
   some clause holds only weak obligations. The initial state is ``Xs f``: the
   trace is non-empty.
4. The reachable states are explored over the alphabet (all subsets of the
   formula's atoms, or the given letters), each state only over the atoms it
   still mentions, and the result is minimised by partition refinement (Moore),
   with states numbered in breadth-first order from the initial one.

The result is complete and deterministic, minimal for its alphabet, and has one
explicit rejecting sink exactly when the task can be violated.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from moprl.errors import MoprlError
from moprl.tasks.syntax import Formula, parse, recursion_room

# Lazy imports: rich is imported only for the progress display of long constructions.

#: Largest number of atoms for which the full alphabet (all subsets) is built.
MAX_FULL_ALPHABET_ATOMS = 16
#: Default bound on automaton states during construction (see :func:`max_dfa_states`).
MAX_DFA_STATES = 100_000
#: Bound on the transition table's entries (states x letters) during construction.
MAX_TABLE_CELLS = 20_000_000
#: Default bound on a task's size: operators and atoms, counted in its syntax tree
#: (:func:`max_formula_size`; ``X`` 2,000 times compiles in about 2 s).
MAX_FORMULA_SIZE = 2_000
#: Default bound on the construction's work: clauses stepped and combined while the
#: states are explored (:func:`max_dfa_work`; about 600,000 a second: 3 million is
#: about 5 s; the thesis's tasks take under 200).
MAX_DFA_WORK = 3_000_000

Clause = frozenset[int]
Dnf = frozenset[Clause]
TRUE_DNF: Dnf = frozenset({frozenset()})
FALSE_DNF: Dnf = frozenset()


def _absorb(clauses: Iterable[Clause]) -> Dnf:
    """Canonical DNF: drop clauses that contain another clause; ``Xs f`` subsumes ``Xw f``."""
    cleaned = set()
    for c in clauses:
        strong = {o for o in c if o & 1}
        cleaned.add(frozenset(o for o in c if o & 1 or (o | 1) not in strong))
    ordered = sorted(cleaned, key=len)
    kept: list[Clause] = []
    for c in ordered:
        if not any(k <= c for k in kept):
            kept.append(c)
    return frozenset(kept)


def _and(a: Dnf, b: Dnf) -> Dnf:
    if not a or not b:
        return FALSE_DNF
    if a == TRUE_DNF:
        return b
    if b == TRUE_DNF:
        return a
    return _absorb(x | y for x in a for y in b)


def _or(a: Dnf, b: Dnf) -> Dnf:
    if a == TRUE_DNF or b == TRUE_DNF:
        return TRUE_DNF
    if not a:
        return b
    if not b:
        return a
    return _absorb(a | b)


#: Longest description of an automaton state (longer ones end in ``...``).
DESCRIBE_CHARS = 200


def _cut(text: str) -> str:
    return text if len(text) <= DESCRIBE_CHARS else text[:DESCRIBE_CHARS - 3] + "..."


class _Nnf:
    """Hash-consed NNF nodes: ``kind[i]``, ``kids[i]``, ``atom_mask[i]``."""

    def __init__(self, atoms: Sequence[str]) -> None:
        self.atom_bit = {a: 1 << i for i, a in enumerate(atoms)}
        self.kind: list[str] = []
        self.kids: list[tuple[int, ...]] = []
        self.bit: list[int] = []  # the atom's bit for "ap"/"nap"
        self.atom_mask: list[int] = []
        self.ids: dict[tuple[str, tuple[int, ...], int], int] = {}
        self.described: dict[int, str] = {}

    def node(self, kind: str, kids: tuple[int, ...] = (), bit: int = 0) -> int:
        # LTLf identities that keep chains of one operator from growing the states:
        # F F x = F x, G G x = G x, F G F x = G F x, G F G x = F G x; x & x = x | x = x
        if kind in ("F", "G"):
            other = "G" if kind == "F" else "F"
            kid = kids[0]
            if self.kind[kid] == kind:
                return kid
            if self.kind[kid] == other and self.kind[self.kids[kid][0]] == kind:
                return kid
        if kind in ("and", "or") and kids[0] == kids[1]:
            return kids[0]
        key = (kind, kids, bit)
        found = self.ids.get(key)
        if found is not None:
            return found
        i = len(self.kind)
        self.ids[key] = i
        self.kind.append(kind)
        self.kids.append(kids)
        self.bit.append(bit)
        mask = bit
        for k in kids:
            mask |= self.atom_mask[k]
        self.atom_mask.append(mask)
        return i

    def build(self, f: Formula, neg: bool = False) -> int:
        """NNF id of ``f`` (or of ``!f`` when ``neg``)."""
        op, a = f.op, f.args
        if op == "true" or op == "false":
            return self.node("tt" if (op == "true") != neg else "ff")
        if op == "ap":
            return self.node("nap" if neg else "ap", (), self.atom_bit[f.name])
        if op == "!":
            return self.build(a[0], not neg)
        if op == "X":
            return self.node("Xs" if neg else "Xw", (self.build(a[0], neg),))
        if op == "X[!]":
            return self.node("Xw" if neg else "Xs", (self.build(a[0], neg),))
        if op == "F":
            return self.node("G" if neg else "F", (self.build(a[0], neg),))
        if op == "G":
            return self.node("F" if neg else "G", (self.build(a[0], neg),))
        dual = {"U": "R", "R": "U", "W": "M", "M": "W", "&": "|", "|": "&"}
        if op in dual:
            kind = dual[op] if neg else op
            return self.bool_or_temporal(kind, self.build(a[0], neg), self.build(a[1], neg))
        if op == "->":  # a -> b == !a | b
            return self.build(Formula("|", (Formula("!", (a[0],)), a[1])), neg)
        if op == "<->":
            both = Formula("&", (a[0], a[1]))
            neither = Formula("&", (Formula("!", (a[0],)), Formula("!", (a[1],))))
            return self.build(Formula("|", (both, neither)), neg)
        if op == "xor":
            return self.build(Formula("!", (Formula("<->", a),)), neg)
        raise ValueError(f"unknown operator {op!r}")  # pragma: no cover

    def bool_or_temporal(self, kind: str, x: int, y: int) -> int:
        if kind in ("&", "|"):
            x, y = min(x, y), max(x, y)
            kind = "and" if kind == "&" else "or"
        return self.node(kind, (x, y))

    def describe(self, i: int, atoms: Sequence[str]) -> str:
        """A readable formula for node ``i``, cut after :data:`DESCRIBE_CHARS`
        characters (``...``; so describing every state stays linear in the states)."""
        hit = self.described.get(i)
        if hit is None:
            hit = self.described[i] = _cut(self._describe(i, atoms))
        return hit

    def _describe(self, i: int, atoms: Sequence[str]) -> str:
        k, kids = self.kind[i], self.kids[i]
        if k in ("tt", "ff"):
            return "true" if k == "tt" else "false"
        if k in ("ap", "nap"):
            name = atoms[self.bit[i].bit_length() - 1]
            return name if k == "ap" else f"!{name}"
        if k in ("Xw", "Xs", "F", "G"):
            op = {"Xw": "X", "Xs": "X[!]"}.get(k, k)
            return f"{op} {self._wrap(kids[0], atoms)}"
        op = {"and": "&", "or": "|"}.get(k, k)
        return f"{self._wrap(kids[0], atoms)} {op} {self._wrap(kids[1], atoms)}"

    def _wrap(self, i: int, atoms: Sequence[str]) -> str:
        text = self.describe(i, atoms)
        return f"({text})" if len(self.kids[i]) == 2 else text


class _Progression:
    """One-step progression of NNF nodes, memoised on (node, projected letter)."""

    def __init__(self, nnf: _Nnf) -> None:
        self.nnf = nnf
        self.memo: dict[tuple[int, int], Dnf] = {}
        self.clause_memo: dict[tuple[Clause, int], Dnf] = {}
        self.work = 0

    def prog(self, i: int, letter: int) -> Dnf:
        nnf = self.nnf
        key = (i, letter & nnf.atom_mask[i])
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        k, kids = nnf.kind[i], nnf.kids[i]
        out: Dnf
        if k == "tt":
            out = TRUE_DNF
        elif k == "ff":
            out = FALSE_DNF
        elif k == "ap":
            out = TRUE_DNF if letter & nnf.bit[i] else FALSE_DNF
        elif k == "nap":
            out = FALSE_DNF if letter & nnf.bit[i] else TRUE_DNF
        elif k == "and":
            out = _and(self.prog(kids[0], letter), self.prog(kids[1], letter))
        elif k == "or":
            out = _or(self.prog(kids[0], letter), self.prog(kids[1], letter))
        elif k == "Xw":
            out = frozenset({frozenset({2 * kids[0]})})
        elif k == "Xs":
            out = frozenset({frozenset({2 * kids[0] + 1})})
        elif k == "F":
            out = _or(self.prog(kids[0], letter), frozenset({frozenset({2 * i + 1})}))
        elif k == "G":
            out = _and(self.prog(kids[0], letter), frozenset({frozenset({2 * i})}))
        elif k == "U":
            out = _or(self.prog(kids[1], letter),
                      _and(self.prog(kids[0], letter), frozenset({frozenset({2 * i + 1})})))
        elif k == "W":
            out = _or(self.prog(kids[1], letter),
                      _and(self.prog(kids[0], letter), frozenset({frozenset({2 * i})})))
        elif k == "R":
            out = _and(self.prog(kids[1], letter),
                       _or(self.prog(kids[0], letter), frozenset({frozenset({2 * i})})))
        elif k == "M":
            out = _and(self.prog(kids[1], letter),
                       _or(self.prog(kids[0], letter), frozenset({frozenset({2 * i + 1})})))
        else:  # pragma: no cover
            raise ValueError(k)
        self.memo[key] = out
        return out

    def step(self, state: Dnf, letter: int) -> Dnf:
        """The state after reading ``letter`` (every obligation's next step is now).

        Each clause's step is memoised on (clause, the letter's atoms it mentions):
        the states of one automaton share most of their clauses. ``work`` counts the
        clauses stepped afresh and the clauses of their results (what the construction
        costs; :data:`MAX_DFA_WORK` bounds it)."""
        result = FALSE_DNF
        nnf = self.nnf
        for clause in state:
            mask = 0
            for o in clause:
                mask |= nnf.atom_mask[o >> 1]
            key = (clause, letter & mask)
            acc = self.clause_memo.get(key)
            if acc is None:
                acc = TRUE_DNF
                for o in clause:
                    acc = _and(acc, self.prog(o >> 1, letter))
                    if not acc:
                        break
                self.clause_memo[key] = acc
                self.work += len(clause) + len(acc)
            self.work += len(result) + len(acc)
            result = _or(result, acc)
            if result == TRUE_DNF:
                break
        return result

    def state_mask(self, state: Dnf) -> int:
        mask = 0
        for clause in state:
            for o in clause:
                mask |= self.nnf.atom_mask[o >> 1]
        return mask


def _accepting(state: Dnf) -> bool:
    """The trace may end here: some clause has only weak obligations."""
    return any(all(not (o & 1) for o in clause) for clause in state)


@dataclass(frozen=True, eq=False)
class Dfa:
    """A complete deterministic finite automaton over letters (sets of atoms).

    States are ``0 .. num_states-1``. A letter is any iterable of atom names;
    atoms outside :attr:`atoms` are ignored.

    :param atoms: the atoms the automaton reads, in bit order.
    :param alphabet: the letters it is built over, as bit masks over ``atoms``
        (column order of ``table``).
    :param table: ``table[q, c]`` = successor of state ``q`` on ``alphabet[c]``.
    :param initial: the initial state (before any letter; LTLf traces are
        non-empty, so it never accepts).
    :param accepting: ``accepting[q]``: a trace ending in ``q`` satisfies the task.
    :param formula: the formula it was built from.
    :param state_formulas: for each state, the residual obligation it stands for.
    """

    atoms: tuple[str, ...]
    alphabet: tuple[int, ...]
    table: NDArray[np.int64]
    initial: int
    accepting: NDArray[np.bool_]
    formula: Formula | None = None
    state_formulas: tuple[str, ...] = ()
    _column: dict[int, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_column", {m: c for c, m in enumerate(self.alphabet)})

    # ---------------------------------------------------------------- letters
    @cached_property
    def _bit(self) -> dict[str, int]:
        return {a: 1 << i for i, a in enumerate(self.atoms)}

    def mask(self, letter: Iterable[str]) -> int:
        """The bit mask of a letter over :attr:`atoms` (other atoms ignored)."""
        bit = self._bit
        m = 0
        for a in letter:
            m |= bit.get(a, 0)
        return m

    def column(self, letter: Iterable[str] | int) -> int:
        """Column of ``table`` for a letter (or a mask)."""
        m = letter if isinstance(letter, int) else self.mask(letter)
        col = self._column.get(m)
        if col is None:
            names = sorted(a for a, b in self._bit.items() if m & b)
            raise MoprlError(f"letter {{{', '.join(names)}}} is not in the alphabet this "
                             "automaton was built over")
        return col

    def letter(self, column: int) -> frozenset[str]:
        """The atoms of the alphabet letter in ``column``."""
        m = self.alphabet[column]
        return frozenset(a for i, a in enumerate(self.atoms) if m >> i & 1)

    # ---------------------------------------------------------------- running
    @property
    def num_states(self) -> int:
        """Number of states (the rejecting sink included)."""
        return int(self.table.shape[0])

    def step(self, state: int, letter: Iterable[str] | int) -> int:
        """The successor of ``state`` on ``letter``."""
        return int(self.table[state, self.column(letter)])

    def run(self, trace: Iterable[Iterable[str]], state: int | None = None) -> int:
        """The state reached after reading ``trace`` from ``state`` (default: initial)."""
        q = self.initial if state is None else state
        for letter in trace:
            q = int(self.table[q, self.column(letter)])
        return q

    def accepts(self, trace: Sequence[Iterable[str]]) -> bool:
        """Whether the non-empty finite ``trace`` satisfies the task."""
        if len(trace) == 0:
            raise ValueError("LTLf is defined on non-empty traces")
        return self.is_accepting(self.run(trace))

    def is_accepting(self, state: int) -> bool:
        """A trace ending in ``state`` satisfies the task."""
        return bool(self.accepting[state])

    @cached_property
    def _can_accept(self) -> NDArray[np.bool_]:
        """States from which some continuation (possibly empty) is accepted."""
        good = self.accepting.copy()
        while True:
            nxt = good | good[self.table].any(axis=1)
            if (nxt == good).all():
                return nxt
            good = nxt

    @cached_property
    def _always_accept(self) -> NDArray[np.bool_]:
        """States from which every continuation (the empty one included) is accepted."""
        bad = ~self.accepting
        while True:
            nxt = bad | bad[self.table].any(axis=1)
            if (nxt == bad).all():
                return ~nxt
            bad = nxt

    def is_rejecting(self, state: int) -> bool:
        """No continuation from ``state`` satisfies the task (the rejecting sink)."""
        return not bool(self._can_accept[state])

    def is_final(self, state: int) -> bool:
        """Every continuation from ``state`` satisfies the task (accepted for good)."""
        return bool(self._always_accept[state])

    @property
    def rejecting(self) -> NDArray[np.bool_]:
        """Mask of rejecting states."""
        return ~self._can_accept

    @property
    def rejecting_sink(self) -> int | None:
        """The rejecting sink, or ``None`` if the task cannot be violated."""
        found = np.flatnonzero(~self._can_accept)
        return int(found[0]) if found.size else None

    # ------------------------------------------------------------- properties
    def _reachable_after_letter(self) -> NDArray[np.bool_]:
        seen = np.zeros(self.num_states, dtype=bool)
        frontier = np.unique(self.table[self.initial])
        seen[frontier] = True
        while frontier.size:
            nxt = np.unique(self.table[frontier])
            nxt = nxt[~seen[nxt]]
            seen[nxt] = True
            frontier = nxt
        return seen

    @cached_property
    def is_safety(self) -> bool:
        """Every prefix of an accepted trace is accepted (only violations can end it)."""
        reach = self._reachable_after_letter()
        return bool(np.all(self.accepting[reach] | ~self._can_accept[reach]))

    @cached_property
    def is_guarantee(self) -> bool:
        """Every extension of an accepted trace is accepted (once done, done for good)."""
        reach = self._reachable_after_letter()
        return bool(np.all(~self.accepting[reach] | self._always_accept[reach]))

    @property
    def kind(self) -> str:
        """The task's class: ``"safety and guarantee"``, ``"safety"``, ``"guarantee"``
        or ``"mixed"`` (see :attr:`is_safety`, :attr:`is_guarantee`)."""
        if self.is_safety and self.is_guarantee:
            return "safety and guarantee"
        return "safety" if self.is_safety else "guarantee" if self.is_guarantee else "mixed"

    def to_hoa(self, name: str | None = None, alive: str = "alive") -> str:
        """The automaton in the Hanoi Omega-Automata format (HOA v1), with finite-word
        acceptance encoded as Spot's ``from_ltlf`` does: a finite trace
        ``a1 .. an`` is read as the infinite word ``(a1 + alive) .. (an + alive)``
        followed by ``!alive`` forever. So the HOA automaton is a deterministic,
        state-based Büchi automaton over :attr:`atoms` plus ``alive``: the DFA's
        states read letters with ``alive``; an accepting DFA state moves on
        ``!alive`` to one extra accepting state that loops on ``!alive``. Its language
        equals that of ``spot.translate(spot.from_ltlf(formula))`` (checked in the
        tests); letters outside :attr:`alphabet` (a world's impossible letters) have
        no edge.

        :param name: the automaton's ``name:`` (default: the formula).
        :param alive: the name of the extra atom (Spot's default ``"alive"``); it must
            not be one of the task's atoms.
        :raises ValueError: when ``alive`` is one of the atoms.
        """
        if alive in self.atoms:
            raise ValueError(f"the alive atom {alive!r} is one of the task's atoms; "
                             "choose another name")
        k = len(self.atoms)
        ended = self.num_states  # the extra state after the trace's end

        def quoted(text: str) -> str:
            return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'

        def conj(mask: int) -> str:
            lits = [str(i) if mask >> i & 1 else f"!{i}" for i in range(k)]
            return "&".join([str(k), *lits])

        title = name if name is not None else (str(self.formula) if self.formula else "task")
        lines = ["HOA: v1", f"name: {quoted(title)}", f"States: {self.num_states + 1}",
                 f"Start: {self.initial}",
                 f"AP: {k + 1} " + " ".join(quoted(a) for a in (*self.atoms, alive)),
                 "acc-name: Buchi", "Acceptance: 1 Inf(0)",
                 "properties: trans-labels explicit-labels state-acc deterministic",
                 "--BODY--"]
        for q in range(self.num_states):
            lines.append(f"State: {q}")
            by_dst: dict[int, list[str]] = {}
            for c, mask in enumerate(self.alphabet):
                by_dst.setdefault(int(self.table[q, c]), []).append(conj(mask))
            for dst, labels in sorted(by_dst.items()):
                label = labels[0] if len(labels) == 1 else " | ".join(f"({x})" for x in labels)
                lines.append(f"[{label}] {dst}")
            if self.accepting[q]:
                lines.append(f"[!{k}] {ended}")
        lines += [f"State: {ended} {{0}}", f"[!{k}] {ended}", "--END--"]
        return "\n".join(lines) + "\n"

    def to_dot(self, name: str = "task") -> str:
        """The automaton in Graphviz dot (edges labelled with their letters)."""
        lines = [f'digraph "{name}" {{', "  rankdir=LR;", '  node [shape=circle];',
                 '  init [shape=point];', f"  init -> q{self.initial};"]
        for q in range(self.num_states):
            shape = "doublecircle" if self.accepting[q] else "circle"
            style = ', style=filled, fillcolor="#f4cccc"' if self.is_rejecting(q) else ""
            tip = self.state_formulas[q] if q < len(self.state_formulas) else ""
            tip = tip.replace('"', "'")
            lines.append(f'  q{q} [shape={shape}{style}, tooltip="{tip}"];')
        for q in range(self.num_states):
            by_dst: dict[int, list[str]] = {}
            for c in range(len(self.alphabet)):
                letter = self.letter(c)
                by_dst.setdefault(int(self.table[q, c]), []).append(
                    "{" + ",".join(sorted(letter)) + "}")
            for dst, letters in sorted(by_dst.items()):
                label = " ".join(letters) if len(letters) <= 6 else f"{len(letters)} letters"
                lines.append(f'  q{q} -> q{dst} [label="{label}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"


def _minimise(table: NDArray[np.int64], accepting: NDArray[np.bool_],
              ) -> NDArray[np.int64]:
    """Moore partition refinement: the class of every state (0-based, arbitrary order)."""
    classes = accepting.astype(np.int64)
    count = len(np.unique(classes))
    rng = np.random.default_rng(0)
    weights = rng.integers(1, 2**63, size=(2, table.shape[1] + 1), dtype=np.int64)
    while True:
        sig = np.concatenate([classes[:, None], classes[table]], axis=1)
        new = _row_classes(sig, weights)
        n_new = int(new.max()) + 1 if new.size else 0
        if n_new == count:
            return new
        classes, count = new, n_new


def _row_classes(sig: NDArray[np.int64], weights: NDArray[np.int64]) -> NDArray[np.int64]:
    """Equal rows get equal ids (0-based, in order of the sorted row hashes): rows are
    grouped by two 64-bit hashes, then every row is compared with its group's first
    row; only if a hash collision put different rows together does it fall back to
    an exact sort of the rows."""
    with np.errstate(over="ignore"):
        h = sig @ weights.T  # (n, 2), wrapping arithmetic
    keys = np.ascontiguousarray(h).view(np.dtype((np.void, 16))).ravel()
    _, first, ids = np.unique(keys, return_index=True, return_inverse=True)
    ids = ids.reshape(-1)
    if np.array_equal(sig, sig[first[ids]]):
        return ids.astype(np.int64)
    _, exact = np.unique(sig, axis=0, return_inverse=True)  # pragma: no cover - collision
    return exact.reshape(-1).astype(np.int64)


def _limit(variable: str, default: int) -> int:
    """A positive whole number from the environment variable, else ``default``."""
    text = os.environ.get(variable, "")
    try:
        value = int(text) if text else default
    except ValueError:
        raise MoprlError(f"{variable}={text!r} is not a whole number") from None
    if value < 1:
        raise MoprlError(f"{variable}={text!r} must be at least 1")
    return value


def max_dfa_states() -> int:
    """The bound on automaton states during construction: ``MOPRL_MAX_DFA_STATES``
    from the environment, else :data:`MAX_DFA_STATES`."""
    return _limit("MOPRL_MAX_DFA_STATES", MAX_DFA_STATES)


def max_formula_size() -> int:
    """The bound on a task's size: ``MOPRL_MAX_FORMULA_SIZE``, else
    :data:`MAX_FORMULA_SIZE`."""
    return _limit("MOPRL_MAX_FORMULA_SIZE", MAX_FORMULA_SIZE)


def max_dfa_work() -> int:
    """The bound on the construction's work: ``MOPRL_MAX_DFA_WORK``, else
    :data:`MAX_DFA_WORK`."""
    return _limit("MOPRL_MAX_DFA_WORK", MAX_DFA_WORK)


class DfaTooLargeError(MoprlError):
    """The automaton exceeds the state or table bound while it is built."""


def compile(formula: str | Formula, letters: Iterable[Iterable[str]] | None = None,
            max_states: int | None = None) -> Dfa:
    """The minimal complete DFA of an LTLf task.

    :param formula: the formula (text in Spot syntax, or a parsed :class:`Formula`).
    :param letters: the alphabet: the letters (sets of atoms) that can occur, e.g.
        a world's letters. Default: every subset of the formula's atoms. Atoms the
        formula does not mention are ignored.
    :param max_states: refuse when construction reaches more states than this
        (default :func:`max_dfa_states`), or a transition table of more than
        :data:`MAX_TABLE_CELLS` entries, instead of exhausting the machine.
    :raises ParseError: if the text does not parse.
    :raises MoprlError: if the full alphabet would be too large.
    :raises DfaTooLargeError: past the bounds (the message says how to raise them).
    """
    if max_states is None:
        max_states = max_dfa_states()
    f = parse(formula) if isinstance(formula, str) else formula
    size, most = sum(1 for _ in f.subformulas()), max_formula_size()
    if size > most:
        raise DfaTooLargeError(
            f"the task has {size:,} operators and atoms; the limit is {most:,} (it keeps "
            "the automaton's construction within seconds): simplify the task, or raise the "
            f"limit with the environment variable MOPRL_MAX_FORMULA_SIZE (e.g. "
            f"MOPRL_MAX_FORMULA_SIZE={size})")
    with recursion_room(4 * f.depth):
        groups = _independent_conjuncts(f)
        if len(groups) > 1:
            return _product(f, groups, letters, max_states)
        return _compile(f, letters, max_states)


def _independent_conjuncts(f: Formula) -> list[Formula]:
    """The top-level conjuncts of ``f`` grouped so that no two groups share an atom
    (each group a conjunction; one group when nothing can be split)."""
    conjuncts: list[Formula] = []
    stack = [f]
    while stack:
        g = stack.pop()
        if g.op == "&":
            stack.extend(reversed(g.args))
        else:
            conjuncts.append(g)
    if len(conjuncts) < 2:
        return [f]
    groups: list[tuple[set[str], list[Formula]]] = []
    for c in conjuncts:
        merged: tuple[set[str], list[Formula]] = (set(c.atoms), [c])
        rest = []
        for grp in groups:
            if grp[0] & merged[0]:
                merged = (grp[0] | merged[0], grp[1] + merged[1])
            else:
                rest.append(grp)
        groups = [*rest, merged]
    out = []
    for _, parts in groups:
        joined = parts[0]
        for c in parts[1:]:
            joined = Formula("&", (joined, c))
        out.append(joined)
    return out


def _product(f: Formula, parts: list[Formula], letters: Iterable[Iterable[str]] | None,
             max_states: int) -> Dfa:
    """The DFA of a conjunction of parts over disjoint atoms: each part compiled on
    its own (over the letters projected onto its atoms), the reachable synchronous
    product explored with numpy (one array step per breadth-first layer), then
    minimised."""
    atoms, bit, alphabet = _alphabet(f, letters)
    names = [frozenset(a for a in atoms if m & bit[a]) for m in alphabet.tolist()]
    dfas = [_compile(p, names, max_states) for p in parts]
    sizes = [d.num_states for d in dfas]
    if math.prod(sizes) >= 2**62:
        return _compile(f, names, max_states)
    radix = np.cumprod([1, *sizes[:0:-1]])[::-1].astype(np.int64)  # part 0 most significant
    # per part: its successor (times its radix) for each of its states and each letter
    contrib = [d.table[:, np.array([d.column(lt) for lt in names], dtype=np.int64)] * r
               for d, r in zip(dfas, radix.tolist(), strict=True)]
    index: dict[int, int] = {0: 0}
    codes = [0]
    rows: list[NDArray[np.int64]] = []
    frontier = np.zeros(1, dtype=np.int64)
    while frontier.size:
        if len(codes) > max_states:
            raise _too_many_states(f, max_states)
        if len(codes) * alphabet.size > MAX_TABLE_CELLS:
            raise _too_many_cells(len(codes), alphabet.size)
        nxt = np.zeros((frontier.size, alphabet.size), dtype=np.int64)
        for d, r, part in zip(dfas, radix.tolist(), contrib, strict=True):
            nxt += part[(frontier // r) % d.num_states]
        rows.append(nxt)
        new = []
        for code in np.unique(nxt).tolist():  # sorted: deterministic numbering
            if code not in index:
                index[code] = len(codes)
                codes.append(code)
                new.append(code)
        frontier = np.array(new, dtype=np.int64)
    code_arr = np.array(codes, dtype=np.int64)
    flat = np.concatenate(rows)  # rows are in the order codes were expanded
    if math.prod(sizes) <= 4 * MAX_TABLE_CELLS:  # a dense code -> state map
        where = np.full(math.prod(sizes), -1, dtype=np.int64)
        where[code_arr] = np.arange(code_arr.size)
        table = where[flat]
    else:
        lookup = np.argsort(code_arr)
        table = lookup[np.searchsorted(code_arr[lookup], flat)]
    digits = [(code_arr // r) % d.num_states for d, r in zip(dfas, radix.tolist(), strict=True)]
    accepting = np.logical_and.reduce([d.accepting[g] for d, g in zip(dfas, digits,
                                                                       strict=True)])

    def describe(k: int) -> str:
        parts_text = [d.state_formulas[int(g[k])] for d, g in zip(dfas, digits, strict=True)]
        if any(t == "false" for t in parts_text):
            return "false"
        kept = [t for t in parts_text if t != "true"] or ["true"]
        return " & ".join(f"({t})" if len(kept) > 1 and " | " in t else t for t in kept)

    return _minimal(f, atoms, alphabet, table, accepting, describe)


def _alphabet(f: Formula, letters: Iterable[Iterable[str]] | None,
              ) -> tuple[tuple[str, ...], dict[str, int], NDArray[np.int64]]:
    """The formula's atoms (bit order), their bits and the alphabet as sorted masks:
    the given letters projected onto the atoms, or every subset of them."""
    atoms = tuple(sorted(f.atoms))
    bit = {a: 1 << i for i, a in enumerate(atoms)}
    if letters is None:
        if len(atoms) > MAX_FULL_ALPHABET_ATOMS:
            raise MoprlError(f"the formula has {len(atoms)} atoms: give the letters that can "
                             f"occur (the full alphabet has 2^{len(atoms)} letters)")
        return atoms, bit, np.arange(1 << len(atoms), dtype=np.int64)
    masks = {sum(bit.get(a, 0) for a in set(letter)) for letter in letters}
    if not masks:
        raise MoprlError("the alphabet is empty")
    return atoms, bit, np.array(sorted(masks), dtype=np.int64)


def _compile(f: Formula, letters: Iterable[Iterable[str]] | None, max_states: int) -> Dfa:
    atoms, _, alphabet = _alphabet(f, letters)
    nnf = _Nnf(atoms)
    root = nnf.build(f)
    prog = _Progression(nnf)
    init: Dnf = frozenset({frozenset({2 * root + 1})})
    index: dict[Dnf, int] = {init: 0}
    states: list[Dnf] = [init]
    rows: list[NDArray[np.int64]] = []
    q = 0
    cells = 0
    work = max_dfa_work()
    started = time.monotonic()
    status: Any = None
    try:
        while q < len(states):
            if len(states) > max_states:
                raise _too_many_states(f, max_states)
            cells += alphabet.size
            if cells > MAX_TABLE_CELLS:
                raise _too_many_cells(q, alphabet.size)
            if status is None and q % 64 == 0 and time.monotonic() - started > 1.0:
                status = _progress_status()
            if status is not None and q % 64 == 0:
                status.update(f"compiling the task: {q:,} automaton states explored, "
                              f"{len(states) - q:,} to go")
            _explore(states, index, rows, prog, alphabet, q)
            if prog.work > work:
                raise _too_much_work(f, work, q + 1, len(states))
            q += 1
    finally:
        if status is not None:
            status.stop()
    return _finish(f, atoms, alphabet, states, rows, nnf)


def _too_many_states(f: Formula, max_states: int) -> DfaTooLargeError:
    return DfaTooLargeError(
        f"the task's automaton has more than {max_states:,} states (found while building "
        f"it from {str(f)[:80]!r}); the limit keeps it from exhausting memory: simplify "
        "the task, or raise the limit with the environment variable MOPRL_MAX_DFA_STATES "
        f"(e.g. MOPRL_MAX_DFA_STATES={max_states * 10})")


def _too_much_work(f: Formula, work: int, done: int, found: int) -> DfaTooLargeError:
    return DfaTooLargeError(
        f"building the task's automaton takes more than {work:,} steps of work (the "
        f"limit; {done:,} of {found:,} states explored so far, from {str(f)[:80]!r}): "
        "its states grow large over this alphabet. Give the letters that can occur (a "
        "world or run), simplify the task, or raise the limit with the environment "
        f"variable MOPRL_MAX_DFA_WORK (e.g. MOPRL_MAX_DFA_WORK={work * 10})")


def _too_many_cells(states: int, letters: int) -> DfaTooLargeError:
    return DfaTooLargeError(
        f"the task's automaton needs more than {MAX_TABLE_CELLS:,} transitions ({states:,} "
        f"states x {letters:,} letters); give the letters that can occur (a world or run) "
        "instead of every subset of the atoms, or simplify the task")


def _progress_status() -> Any:
    """A transient status line on stderr (only on a terminal), else a no-op."""
    if not sys.stderr.isatty():
        return _NoStatus()
    from rich.console import Console

    st = Console(stderr=True).status("compiling the task")
    st.start()
    return st


class _NoStatus:
    def update(self, text: str) -> None:
        pass

    def stop(self) -> None:
        pass


def _explore(states: list[Dnf], index: dict[Dnf, int], rows: list[NDArray[np.int64]],
             prog: _Progression, alphabet: NDArray[np.int64], q: int) -> None:
    """Expand state ``q``: its row of successors over the alphabet."""
    s = states[q]
    smask = prog.state_mask(s)
    proj, inverse = np.unique(alphabet & smask, return_inverse=True)
    succ = np.empty(proj.size, dtype=np.int64)
    for j, m in enumerate(proj.tolist()):
        t = prog.step(s, m)
        k = index.get(t)
        if k is None:
            k = index[t] = len(states)
            states.append(t)
        succ[j] = k
    rows.append(succ[inverse.reshape(-1)])


def _finish(f: Formula, atoms: tuple[str, ...], alphabet: NDArray[np.int64],
            states: list[Dnf], rows: list[NDArray[np.int64]], nnf: _Nnf) -> Dfa:
    """Minimise the explored automaton and number its states breadth-first."""
    table = np.stack(rows)
    accepting = np.array([_accepting(s) for s in states], dtype=bool)
    return _minimal(f, atoms, alphabet, table, accepting,
                    lambda k: _describe(states[k], nnf, atoms))


def _minimal(f: Formula, atoms: tuple[str, ...], alphabet: NDArray[np.int64],
             table: NDArray[np.int64], accepting: NDArray[np.bool_],
             describe: Callable[[int], str]) -> Dfa:
    """The minimal DFA of an explored one (state 0 initial): Moore classes, numbered
    breadth-first from the initial state, columns in order."""
    n_states = table.shape[0]
    classes = _minimise(table, accepting)
    # renumber classes breadth-first from the initial state, columns in order
    n_cls = int(classes.max()) + 1
    rep = np.full(n_cls, -1, dtype=np.int64)
    rep[classes[::-1]] = np.arange(n_states - 1, -1, -1)  # smallest state per class
    ctab = classes[table[rep]]  # class -> successor classes
    # breadth-first, layer by layer: a layer's successors in scan order (row by row,
    # columns in order), each new class at its first occurrence
    seen = np.zeros(n_cls, dtype=bool)
    layer = np.array([classes[0]], dtype=np.int64)
    seen[layer] = True
    layers = [layer]
    while layer.size:
        cand = ctab[layer].ravel()
        cand = cand[~seen[cand]]
        _, first = np.unique(cand, return_index=True)
        layer = cand[np.sort(first)]
        seen[layer] = True
        layers.append(layer)
    order_arr = np.concatenate(layers)
    order = order_arr.tolist()
    remap = np.empty(n_cls, dtype=np.int64)
    remap[order_arr] = np.arange(n_cls)
    min_table = remap[classes[table[rep[order]]]]
    min_accepting = accepting[rep[order]]
    descriptions = tuple(describe(int(rep[c])) for c in order)
    return Dfa(atoms, tuple(int(m) for m in alphabet), min_table, 0, min_accepting, f,
               descriptions)


def _describe(state: Dnf, nnf: _Nnf, atoms: Sequence[str]) -> str:
    if state == TRUE_DNF:
        return "true"
    if not state:
        return "false"
    parts = []
    for clause in sorted(state, key=lambda c: sorted(c)):
        obligations = [("X[!] " if o & 1 else "X ") + nnf._wrap(o >> 1, atoms)
                       for o in sorted(clause)]
        parts.append(_cut(" & ".join(obligations)) if obligations else "true")
        if sum(map(len, parts)) > DESCRIBE_CHARS:
            break
    return _cut(" | ".join(f"({p})" if len(state) > 1 and " & " in p else p for p in parts))
