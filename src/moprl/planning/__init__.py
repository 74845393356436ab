"""Planning: the high-level model, its product with a task's DFA, Pareto search.

>>> from moprl.planning import loads_hlm, plan
>>> result = plan(loads_hlm(text), "F g & G !r3")      # doctest: +SKIP
>>> [(p.success, p.cost, p.subtasks) for p in result.paths]   # doctest: +SKIP
"""

from moprl.planning.hlm import (
    Hlm,
    HlmEdge,
    HlmError,
    conditioned,
    hlm_from_dict,
    hlm_from_domain,
    hlm_from_world,
    hlm_to_dict,
    load_hlm,
    loads_hlm,
)
from moprl.planning.pareto import Solution, boa_star, brute_force, martins, pareto_filter
from moprl.planning.planner import ParetoPath, Plan, explain_unsat, plan, product_size
from moprl.planning.product import Product, build_product, task_automaton, usable_matrix
from moprl.planning.select import target_gains, useful_subtasks

__all__ = [
    "Hlm",
    "HlmEdge",
    "HlmError",
    "ParetoPath",
    "Plan",
    "Product",
    "Solution",
    "boa_star",
    "brute_force",
    "build_product",
    "conditioned",
    "explain_unsat",
    "hlm_from_dict",
    "hlm_from_domain",
    "hlm_from_world",
    "hlm_to_dict",
    "load_hlm",
    "loads_hlm",
    "martins",
    "pareto_filter",
    "plan",
    "product_size",
    "target_gains",
    "task_automaton",
    "usable_matrix",
    "useful_subtasks",
]
