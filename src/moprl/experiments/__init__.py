"""Experiments: ``moprl demo`` (:func:`moprl.experiments.demo.demo`), ``moprl
reproduce`` (:func:`moprl.experiments.reproduce.reproduce`, the thesis's experiments
and the report) and DiRL's rooms benchmark (:func:`rooms_benchmark`). The two
commands' functions are imported from their modules (a package attribute of the same
name as a module would hide the module)."""

from moprl.experiments.demo import DemoRow
from moprl.experiments.reproduce import ALL_SECTIONS, FULL, QUICK, SECTIONS, Budget
from moprl.experiments.rooms import rooms_benchmark

__all__ = ["ALL_SECTIONS", "FULL", "QUICK", "SECTIONS", "Budget", "DemoRow", "rooms_benchmark"]
