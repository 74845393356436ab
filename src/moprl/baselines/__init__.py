"""Baselines the thesis compares MOPRL with (section 4, Appendix A): flat PPO,
SPECTRL-style and DiRL-style controllers on the same worlds, PPO and budgets.

:mod:`moprl.baselines.dirl` (DiRL's region graph and Dijkstra over learned edges) is
exported here; :mod:`moprl.baselines.product` (the SPECTRL-style and flat policies over
the product of world and automaton) imports torch and is imported by name. The
methods built on them are in :mod:`moprl.methods`.
"""

from moprl.baselines.dirl import DirlEdge, decompose, dijkstra, region_sequences

__all__ = ["DirlEdge", "decompose", "dijkstra", "region_sequences"]
