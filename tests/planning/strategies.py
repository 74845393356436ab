"""Random abstract high-level models."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

ATOMS = ("a", "b", "c")


@st.composite
def hlm_docs(draw: st.DrawFn, max_vertices: int = 4, max_edges: int = 8) -> dict[str, Any]:
    """Random models; each drawn connection is a bundle of 1-3 parallel subtasks with
    the same letters and different (mostly trade-off) statistics, so fronts often
    hold several points."""
    n = draw(st.integers(2, max_vertices))
    vertices = [f"v{i}" for i in range(n)]
    m = draw(st.integers(min(3, max_edges), max_edges))
    subtasks = []
    k = 0
    for _ in range(m):
        src = draw(st.sampled_from(vertices))
        dst = draw(st.sampled_from([v for v in vertices if v != src]))
        labels = draw(st.lists(st.sampled_from(ATOMS), unique=True, min_size=1, max_size=2))
        possible = draw(st.one_of(st.just([]), st.lists(st.sampled_from(ATOMS), unique=True,
                                                        max_size=2)))
        for _ in range(draw(st.integers(2, 3))):
            # mostly real trade-offs (dearer is safer, on a few levels so that exact
            # ties occur), else free values
            kind = draw(st.integers(0, 3))
            if kind <= 1:
                level = draw(st.integers(0, 4))
                success, cost = 0.5 + 0.1 * level, 1.0 + 2.0 * level
            elif kind == 2:
                success = draw(st.sampled_from([0.5, 0.8, 0.9, 1.0]))
                cost = float(draw(st.integers(0, 6)))
            else:
                success, cost = draw(st.floats(0.05, 1.0)), draw(st.floats(0.0, 20.0))
            subtasks.append({"name": f"e{k}", "from": src, "to": dst, "labels": labels,
                             "possible": possible, "success": success, "cost": cost})
            k += 1
    start_labels = draw(st.lists(st.sampled_from(ATOMS), unique=True, max_size=1))
    return {"start": subtasks[0]["from"], "start_labels": start_labels, "subtasks": subtasks}


#: Reachability-style tasks (most random formulas are unsatisfiable on small models).
TASK_TEMPLATES = ("F {x}", "F {x} & F {y}", "F ({x} & F {y})", "!{y} U {x}", "F {x} | F {y}",
                  "F {x} & G !{z}")


@st.composite
def tasks(draw: st.DrawFn, formulas: Any) -> Any:
    """A task: a quarter of the time a random formula, else a template over random
    atoms."""
    from moprl.tasks import parse

    if draw(st.integers(0, 3)) == 0:
        return draw(formulas)
    x, y, z = draw(st.permutations(ATOMS))
    return parse(draw(st.sampled_from(TASK_TEMPLATES)).format(x=x, y=y, z=z))
