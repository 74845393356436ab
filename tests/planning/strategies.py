"""Random abstract high-level models."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

ATOMS = ("a", "b", "c")


@st.composite
def hlm_docs(draw: st.DrawFn, max_vertices: int = 5, max_edges: int = 9) -> dict[str, Any]:
    n = draw(st.integers(2, max_vertices))
    vertices = [f"v{i}" for i in range(n)]
    m = draw(st.integers(1, max_edges))
    subtasks = []
    for k in range(m):
        src = draw(st.sampled_from(vertices))
        dst = draw(st.sampled_from([v for v in vertices if v != src]))
        labels = draw(st.lists(st.sampled_from(ATOMS), unique=True, max_size=2))
        possible = draw(st.lists(st.sampled_from(ATOMS), unique=True, max_size=2))
        # integer-ish values make exact ties likely, floats exercise the rest
        success = draw(st.one_of(st.sampled_from([0.5, 0.8, 0.9, 1.0]),
                                 st.floats(0.05, 1.0)))
        cost = draw(st.one_of(st.integers(0, 6).map(float), st.floats(0.0, 20.0)))
        subtasks.append({"name": f"e{k}", "from": src, "to": dst, "labels": labels,
                         "possible": possible, "success": success, "cost": cost})
    start_labels = draw(st.lists(st.sampled_from(ATOMS), unique=True, max_size=1))
    return {"start": subtasks[0]["from"], "start_labels": start_labels, "subtasks": subtasks}
