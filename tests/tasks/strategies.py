"""Hypothesis strategies for formulas and traces."""

from __future__ import annotations

from hypothesis import strategies as st

from moprl.tasks import Formula

ATOMS = ("a", "b", "c", "d")
UNARY = ("!", "X", "X[!]", "F", "G")
BINARY = ("U", "R", "W", "M", "&", "|", "xor", "->", "<->")


def formulas(atoms: tuple[str, ...] = ATOMS, max_depth: int = 4) -> st.SearchStrategy[Formula]:
    leaves = st.one_of(st.sampled_from(atoms).map(Formula.atom),
                       st.booleans().map(Formula.const))

    def extend(children: st.SearchStrategy[Formula]) -> st.SearchStrategy[Formula]:
        return st.one_of(
            st.tuples(st.sampled_from(UNARY), children).map(lambda t: Formula(t[0], (t[1],))),
            st.tuples(st.sampled_from(BINARY), children, children).map(
                lambda t: Formula(t[0], (t[1], t[2]))))

    return st.recursive(leaves, extend, max_leaves=8).filter(lambda f: f.depth <= max_depth)


def traces(atoms: tuple[str, ...] = ATOMS, max_len: int = 8,
           ) -> st.SearchStrategy[list[frozenset[str]]]:
    letter = st.frozensets(st.sampled_from(atoms))
    return st.lists(letter, min_size=1, max_size=max_len)
