"""Experiments: ``moprl demo`` (:func:`demo`), ``moprl reproduce`` (:func:`reproduce`,
the thesis's experiments and the report) and DiRL's rooms benchmark
(:func:`rooms_benchmark`)."""

from moprl.experiments.demo import DemoRow, demo
from moprl.experiments.reproduce import ALL_SECTIONS, FULL, QUICK, SECTIONS, Budget, reproduce
from moprl.experiments.rooms import rooms_benchmark

__all__ = ["ALL_SECTIONS", "FULL", "QUICK", "SECTIONS", "Budget", "DemoRow", "demo",
           "reproduce", "rooms_benchmark"]
