"""Control: run a planned path as a controller, measure it, state guarantees."""

from moprl.control.controller import (
    CAUSES,
    Simulation,
    load_path_policies,
    simulate,
    simulate_path,
)
from moprl.control.report import path_report

__all__ = ["CAUSES", "Simulation", "load_path_policies", "path_report", "simulate", "simulate_path"]
