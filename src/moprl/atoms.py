"""Atom names: the words a task, a world and a high-level model share.

A neutral module (it imports nothing of moprl's), so the world, the task language and
the planner agree on what an atom is without importing each other.
"""

from __future__ import annotations

import re

#: Words the task language reserves; an atom (a label) may not be one of them.
KEYWORDS = frozenset({"true", "false", "X", "F", "G", "U", "R", "W", "M", "xor"})

#: An atom a world or model may declare: letters, digits and '_', not starting with a
#: digit, and not a keyword.
ATOM_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

#: Most atoms in one ``possible`` list (a subtask file or an abstract model): every
#: subset of it is a letter the planner must check, so 16 atoms are 65,536 letters.
MAX_POSSIBLE_ATOMS = 16


def atom_problem(name: object) -> str | None:
    """Why ``name`` is not a valid atom name, or ``None`` when it is."""
    if not isinstance(name, str) or not ATOM_RE.match(name):
        return "is not a valid atom name (letters, digits, '_', not starting with a digit)"
    if name in KEYWORDS:
        return "is a reserved word of the task language"
    return None


def control_character(text: str) -> int | None:
    """The index of the first control character of ``text`` (C0, DEL, C1: what a
    terminal may act on, such as ``ESC``), or ``None``. Names moprl prints back (a
    world's, a quoted atom) may not hold one."""
    for i, ch in enumerate(text):
        code = ord(ch)
        if code < 0x20 or 0x7F <= code < 0xA0:
            return i
    return None


def shown(text: str) -> str:
    """``text`` with its control characters written as escapes (``\\x1b``), for
    messages that quote what the user gave."""
    return "".join(ch if control_character(ch) is None else f"\\x{ord(ch):02x}"
                   for ch in text)

