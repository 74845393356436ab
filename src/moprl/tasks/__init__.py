"""Tasks in finite-trace LTL (Spot syntax): parser, semantics, minimal DFAs, monitor.

>>> from moprl.tasks import compile, parse
>>> dfa = compile("F g & G !r3")
>>> dfa.num_states, dfa.accepts([{"r1"}, {"g"}])
(3, True)
"""

from moprl.tasks.automaton import Dfa, compile
from moprl.tasks.monitor import Monitor, Verdict
from moprl.tasks.syntax import Formula, ParseError, parse

__all__ = ["Dfa", "Formula", "Monitor", "ParseError", "Verdict", "compile", "parse"]
