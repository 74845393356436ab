"""LTLf formulas in Spot's syntax: the parser, the printer and the direct semantics.

Grammar (loosest first; checked against Spot 2.13)::

    f ::= f -> f | f <-> f          right-assoc, one level (also => <=>)
        | f | f                      (also || \\/ )
        | f xor f                    left-assoc (also ^)
        | f & f                      (also && /\\ )
        | f U f | f R f | f W f | f M f    right-assoc
        | ! f | X f | X[!] f | F f | G f   (also ~)
        | true | false | 1 | 0 | atom | "quoted atom" | ( f )

Atoms are identifiers ``[A-Za-z_][A-Za-z0-9_]*`` other than the keywords
(``true false X F G U R W M xor``). As in Spot, a run of ``F``, ``G``, ``X`` glued
to an atom is a run of operators (``GFa`` is ``G(F(a))``, ``FR4`` is ``F(R4)``),
while ``F1``, ``FX`` or ``FU`` stay atoms. ``X`` is the weak next (true at the
last position), ``X[!]`` the strong next.

Semantics on a non-empty finite trace ``w = w_0 ... w_{n-1}`` (each ``w_i`` the set
of atoms true at step ``i``), exactly as Spot's ``from_ltlf`` reads them::

    w, i |= X f      iff  i = n-1  or  w, i+1 |= f
    w, i |= X[!] f   iff  i < n-1  and w, i+1 |= f
    w, i |= F f      iff  some j >= i: w, j |= f
    w, i |= G f      iff  every j >= i: w, j |= f
    w, i |= f U g    iff  some j >= i: w, j |= g and w, k |= f for all i <= k < j
    f R g = !(!f U !g)     f W g = (f U g) | G f     f M g = g U (f & g)
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property

from moprl.atoms import KEYWORDS, control_character
from moprl.errors import MoprlError

#: Binary operators by precedence level, loosest first; with associativity.
BINARY_LEVELS: tuple[tuple[frozenset[str], str], ...] = (
    (frozenset({"->", "<->"}), "right"),
    (frozenset({"|"}), "left"),
    (frozenset({"xor"}), "left"),
    (frozenset({"&"}), "left"),
    (frozenset({"U", "R", "W", "M"}), "right"),
)
UNARY_OPS = frozenset({"!", "X", "X[!]", "F", "G"})
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_PLAIN_ATOM = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class ParseError(MoprlError):
    """A formula that cannot be parsed.

    :param message: what was expected.
    :param text: the formula text.
    :param position: 0-based character position of the problem.
    """

    def __init__(self, message: str, text: str, position: int) -> None:
        self.message = message
        self.text = text
        self.position = position
        super().__init__(f"{message} at position {position}")

    def pretty(self) -> str:
        """The message with the formula and a caret under the position."""
        return f"{self.message}\n  {self.text}\n  {' ' * self.position}^"


@dataclass(frozen=True)
class Formula:
    """An LTLf formula (immutable, hashable).

    Every operation on formulas (parsing, printing, hashing, :attr:`atoms`,
    :attr:`depth`) works without recursion, so arbitrarily deep formulas are fine;
    the hash is computed once, from the operands' hashes, at construction.

    :param op: ``"true"``, ``"false"``, ``"ap"`` (atom), a unary operator
        (``! X X[!] F G``) or a binary one (``U R W M & xor | -> <->``).
    :param args: the operands.
    :param name: the atom's name when ``op == "ap"``.
    """

    op: str
    args: tuple[Formula, ...] = ()
    name: str = ""
    _hash: int = field(init=False, repr=False, compare=False, default=0)
    _depth: int = field(init=False, repr=False, compare=False, default=0)

    def __post_init__(self) -> None:
        # operands are built first, so their hashes and depths are already known
        object.__setattr__(self, "_hash", hash((self.op, self.name,
                                                 tuple(a._hash for a in self.args))))
        object.__setattr__(self, "_depth", 1 + max(a._depth for a in self.args)
                           if self.args else 0)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        """Structural equality, checked with an explicit stack."""
        if not isinstance(other, Formula):
            return NotImplemented
        stack = [(self, other)]
        while stack:
            a, b = stack.pop()
            if a is b:
                continue
            if (a._hash != b._hash or a.op != b.op or a.name != b.name
                    or len(a.args) != len(b.args)):
                return False
            stack.extend(zip(a.args, b.args, strict=True))
        return True

    # ----------------------------------------------------------- construction
    @staticmethod
    def atom(name: str) -> Formula:
        """The atomic proposition ``name``."""
        return Formula("ap", (), name)

    @staticmethod
    def const(value: bool) -> Formula:
        """``true`` or ``false``."""
        return Formula("true" if value else "false")

    # ------------------------------------------------------------- inspection
    @cached_property
    def atoms(self) -> frozenset[str]:
        """The atomic propositions the formula mentions."""
        return frozenset(f.name for f in self.subformulas() if f.op == "ap")

    def subformulas(self) -> Iterable[Formula]:
        """Every subformula occurrence, children before parents (post-order)."""
        stack: list[tuple[Formula, bool]] = [(self, False)]
        while stack:
            f, expanded = stack.pop()
            if expanded or not f.args:
                yield f
                continue
            stack.append((f, True))
            stack.extend((a, False) for a in reversed(f.args))

    @property
    def depth(self) -> int:
        """Nesting depth of operators (atoms and constants: 0)."""
        return self._depth

    def __str__(self) -> str:
        return _fmt(self, top=True)

    def __repr__(self) -> str:
        return f"Formula({str(self)!r})"

    # -------------------------------------------------------------- semantics
    def holds(self, trace: Sequence[Iterable[str]]) -> bool:
        """Whether the non-empty finite ``trace`` satisfies the formula.

        :param trace: one set of true atoms per step (atoms the formula does not
            mention are ignored).
        :raises ValueError: on an empty trace (LTLf traces are non-empty).
        """
        letters = [frozenset(t) for t in trace]
        if not letters:
            raise ValueError("LTLf is defined on non-empty traces")
        with recursion_room(4 * self.depth):
            return _holds(self, letters, 0, {})


@contextmanager
def recursion_room(frames: int) -> Iterator[None]:
    """Make room for ``frames`` more nested Python calls (for the few definitional,
    recursive walks over a formula: its direct semantics and the automaton
    construction); Python-to-Python calls do not grow the C stack (3.11+)."""
    old = sys.getrecursionlimit()
    used = 0
    frame = sys._getframe()
    while frame is not None:
        used += 1
        frame = frame.f_back  # type: ignore[assignment]
    need = frames + 200 + used
    if need > old:
        sys.setrecursionlimit(need)
    try:
        yield
    finally:
        if need > old:
            sys.setrecursionlimit(old)


def _holds(f: Formula, w: list[frozenset[str]], i: int,
           memo: dict[tuple[Formula, int], bool]) -> bool:
    """Direct (definitional) finite-trace semantics, memoised on (subformula, position)."""
    key = (f, i)
    hit = memo.get(key)
    if hit is not None:
        return hit
    n = len(w)
    op, args = f.op, f.args
    result: bool
    if op == "true":
        result = True
    elif op == "false":
        result = False
    elif op == "ap":
        result = f.name in w[i]
    elif op == "!":
        result = not _holds(args[0], w, i, memo)
    elif op == "X":
        result = i == n - 1 or _holds(args[0], w, i + 1, memo)
    elif op == "X[!]":
        result = i < n - 1 and _holds(args[0], w, i + 1, memo)
    elif op == "F":
        result = any(_holds(args[0], w, j, memo) for j in range(i, n))
    elif op == "G":
        result = all(_holds(args[0], w, j, memo) for j in range(i, n))
    elif op == "U":
        a, b = args
        result = any(_holds(b, w, j, memo) and all(_holds(a, w, k, memo) for k in range(i, j))
                     for j in range(i, n))
    elif op == "R":
        a, b = args
        result = _holds(Formula("!", (Formula("U", (Formula("!", (a,)), Formula("!", (b,)))),)),
                        w, i, memo)
    elif op == "W":
        a, b = args
        result = _holds(Formula("U", (a, b)), w, i, memo) or _holds(Formula("G", (a,)), w, i, memo)
    elif op == "M":
        a, b = args
        result = _holds(Formula("U", (b, Formula("&", (a, b)))), w, i, memo)
    elif op == "&":
        result = _holds(args[0], w, i, memo) and _holds(args[1], w, i, memo)
    elif op == "|":
        result = _holds(args[0], w, i, memo) or _holds(args[1], w, i, memo)
    elif op == "xor":
        result = _holds(args[0], w, i, memo) != _holds(args[1], w, i, memo)
    elif op == "->":
        result = not _holds(args[0], w, i, memo) or _holds(args[1], w, i, memo)
    elif op == "<->":
        result = _holds(args[0], w, i, memo) == _holds(args[1], w, i, memo)
    else:  # pragma: no cover - constructors only build known operators
        raise ValueError(f"unknown operator {op!r}")
    memo[key] = result
    return result


# ----------------------------------------------------------------- printing
def _atom_text(name: str) -> str:
    plain = _PLAIN_ATOM.match(name) and name not in KEYWORDS and _split_fgx(name) is None
    return name if plain else '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _fmt(f: Formula, top: bool = False) -> str:
    """The formula's text: binary operations in parentheses (except at the top)."""
    done: list[str] = []
    for g in f.subformulas():  # post-order: operands' texts are on the stack
        op = g.op
        if op in ("true", "false"):
            done.append(op)
        elif op == "ap":
            done.append(_atom_text(g.name))
        elif op in UNARY_OPS:
            inner = done.pop()
            done.append(f"!{inner}" if op == "!" else f"{op} {inner}")
        else:
            right = done.pop()
            left = done.pop()
            done.append(f"({left} {op} {right})")
    text = done[0]
    return text[1:-1] if top and f.op not in UNARY_OPS and f.args else text


# ------------------------------------------------------------------ parsing
def _split_fgx(word: str) -> tuple[str, str] | None:
    """Spot's reading of ``GFa``: a run of F/G/X operators glued to an atom.

    Returns ``(operators, rest)`` or ``None`` if ``word`` is a plain atom.
    """
    if not word or word[0] not in "FGX":
        return None
    run = len(word) - len(word.lstrip("FGX"))
    rest = word[run:]
    if not rest or rest[0].isdigit() or rest in ("U", "R", "W", "M", "xor"):
        return None
    return word[:run], rest


_SYMBOLS: tuple[tuple[str, str], ...] = (
    ("<->", "<->"), ("<=>", "<->"), ("->", "->"), ("=>", "->"), ("&&", "&"), ("/\\", "&"),
    ("||", "|"), ("\\/", "|"), ("&", "&"), ("|", "|"), ("^", "xor"), ("!", "!"), ("~", "!"),
    ("(", "("), (")", ")"),
)


@dataclass(frozen=True)
class _Token:
    kind: str  # "op", "ap", "const", "(", ")", "end"
    value: str
    pos: int


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
            continue
        if c == '"':
            j = i + 1
            buf = []
            while j < n and text[j] != '"':
                if text[j] == "\\" and j + 1 < n:
                    j += 1
                buf.append(text[j])
                j += 1
            if j >= n:
                raise ParseError("unterminated quoted atom (expected a closing '\"')", text, i)
            if not buf:
                raise ParseError("empty quoted atom", text, i)
            bad = control_character("".join(buf))
            if bad is not None:  # printed back: no terminal control codes
                raise ParseError(f"a quoted atom may not hold control characters "
                                 f"(U+{ord(buf[bad]):04X})", text, i)
            tokens.append(_Token("ap", "".join(buf), i))
            i = j + 1
            continue
        m = _IDENT.match(text, i)
        if m:
            word = m.group(0)
            if word == "X":
                # X[!] with optional spaces: X [!]
                j = m.end()
                while j < n and text[j].isspace():
                    j += 1
                if text.startswith("[!]", j):
                    tokens.append(_Token("op", "X[!]", i))
                    i = j + 3
                    continue
                if j < n and text[j] == "[":
                    raise ParseError("expected '[!]' after X (bounded operators such as "
                                     "X[2] are not supported)", text, j)
            if word in ("true", "false"):
                tokens.append(_Token("const", word, i))
            elif word in KEYWORDS:
                tokens.append(_Token("op", word, i))
            elif (split := _split_fgx(word)) is not None:
                ops, rest = split
                for k, o in enumerate(ops):
                    tokens.append(_Token("op", o, i + k))
                kind = "const" if rest in ("true", "false") else "ap"
                tokens.append(_Token(kind, rest, i + len(ops)))
            else:
                tokens.append(_Token("ap", word, i))
            i = m.end()
            continue
        if c in "01" and not (i + 1 < n and (text[i + 1].isalnum() or text[i + 1] == "_")):
            tokens.append(_Token("const", "true" if c == "1" else "false", i))
            i += 1
            continue
        for sym, op in _SYMBOLS:
            if text.startswith(sym, i):
                kind = sym if sym in "()" else "op"
                tokens.append(_Token(kind, op, i))
                i += len(sym)
                break
        else:
            raise ParseError(f"unexpected character {c!r} (expected an atom, a constant, "
                             "an operator or a parenthesis)", text, i)
    tokens.append(_Token("end", "", n))
    return tokens


_LEVEL = {op: (level, assoc == "right") for level, (ops, assoc) in enumerate(BINARY_LEVELS)
          for op in ops}


class _Parser:
    """Operator-precedence parsing with explicit stacks (no recursion, so any
    nesting depth parses): operands on one stack, pending operators and open
    parentheses on the other."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    @property
    def tok(self) -> _Token:
        return self.tokens[self.i]

    def error(self, expected: str) -> ParseError:
        t = self.tok
        found = "end of formula" if t.kind == "end" else repr(t.value)
        return ParseError(f"expected {expected}, found {found}", self.text, t.pos)

    def parse(self) -> Formula:
        if self.tok.kind == "end":
            raise ParseError("empty formula (expected a formula such as 'F g')", self.text, 0)
        operands: list[Formula] = []
        # pending: ("un", op, pos) | ("bin", op, pos) | ("(", "(", pos)
        pending: list[tuple[str, str, int]] = []

        def reduce_binary() -> None:
            _, op, _ = pending.pop()
            right = operands.pop()
            left = operands.pop()
            operands.append(Formula(op, (left, right)))

        def operand_done(f: Formula) -> None:
            while pending and pending[-1][0] == "un":  # prefix operators bind tightest
                f = Formula(pending.pop()[1], (f,))
            operands.append(f)

        while True:
            t = self.tok
            # expecting an operand
            if t.kind == "op" and t.value in UNARY_OPS:
                pending.append(("un", t.value, t.pos))
                self.i += 1
                continue
            if t.kind == "ap":
                self.i += 1
                operand_done(Formula.atom(t.value))
            elif t.kind == "const":
                self.i += 1
                operand_done(Formula.const(t.value == "true"))
            elif t.kind == "(":
                self.i += 1
                if self.tok.kind == ")":
                    raise self.error("a formula inside the parentheses")
                pending.append(("(", "(", t.pos))
                continue
            else:
                raise self.error("an atom, a constant, '(' or a unary operator (! X X[!] F G)")
            # expecting a binary operator, ')' or the end
            while True:
                t = self.tok
                if t.kind == "op" and t.value in _LEVEL:
                    level, right = _LEVEL[t.value]
                    while pending and pending[-1][0] == "bin":
                        top, _ = _LEVEL[pending[-1][1]]
                        if top > level or (top == level and not right):
                            reduce_binary()
                        else:
                            break
                    pending.append(("bin", t.value, t.pos))
                    self.i += 1
                    break
                if t.kind == ")":
                    while pending and pending[-1][0] == "bin":
                        reduce_binary()
                    if not pending:
                        raise ParseError("unmatched closing parenthesis", self.text, t.pos)
                    pending.pop()  # the "("
                    self.i += 1
                    operand_done(operands.pop())
                    continue
                inside = any(kind == "(" for kind, _, _ in pending)
                if t.kind == "end":
                    while pending and pending[-1][0] == "bin":
                        reduce_binary()
                    if pending:
                        raise ParseError("missing closing parenthesis (opened here)",
                                         self.text, pending[-1][2])
                    return operands[0]
                if inside:
                    raise self.error("')' or a binary operator")
                raise self.error("a binary operator or the end of the formula")


def parse(text: str) -> Formula:
    """Parse an LTLf formula in Spot's syntax.

    :param text: e.g. ``"F (g & F p)"`` or ``"(!R4 U p) & (!R7 U g)"``.
    :raises ParseError: with the character position and what was expected.
    """
    if not isinstance(text, str):
        raise TypeError("a formula is parsed from a string")
    return _Parser(text).parse()
