"""Pictures of plans: the Pareto front and a chosen path on the map."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from moprl.io import save_figure
from moprl.planning.planner import ParetoPath, Plan
from moprl.world.render import plot_world

# Lazy imports: matplotlib is imported where a figure is drawn.


def plot_front(fronts: Sequence[tuple[str, Sequence[tuple[float, float]]]], out: str | Path,
               title: str = "Pareto front", force: bool = False) -> None:
    """Plot one or more (cost, success) fronts, one marker style each, to a PNG.

    :param fronts: ``(label, [(cost, success), ...])`` pairs, e.g. estimated and
        measured points.
    :param out: the PNG path (written by :func:`moprl.io.save_figure`).
    :param title: the figure title.
    :param force: replace an existing file that moprl did not write.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    markers = ["o", "s", "^", "D", "v"]
    for i, (label, points) in enumerate(fronts):
        pts = sorted(points)
        xs = [p[0] for p in pts]
        ys = [p[1] for p in pts]
        ax.plot(xs, ys, marker=markers[i % len(markers)], linestyle="--", linewidth=0.8,
                label=label)
        if i == 0:
            for k, (x, y) in enumerate(pts):
                ax.annotate(str(k + 1), (x, y), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
    ax.set_xlabel("cost (steps)")
    ax.set_ylabel("success probability")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if len(fronts) > 1:
        ax.legend()
    try:
        save_figure(fig, out, force)
    finally:
        plt.close(fig)


def plot_plan_front(result: Plan, out: str | Path, force: bool = False) -> None:
    """The estimated Pareto front of a plan (``force`` as :func:`plot_front`)."""
    plot_front([("estimated", [(p.cost, p.success) for p in result.paths])], out,
               title=f"Pareto front: {result.task}", force=force)


def draw_path(result: Plan, path: ParetoPath, out: str | Path, force: bool = False) -> Any:
    """Draw ``path`` (its subtasks' start -> goal arrows) on the world's map
    (``force`` as :func:`plot_front`)."""
    hlm = result.product.hlm
    if hlm.world is None:
        raise ValueError("the high-level model has no world to draw")
    subs = hlm.subtasks
    arrows = [(subs[n].start, subs[n].goal) for n in path.subtasks]
    others = [(s.start, s.goal) for s in subs.values()]
    return plot_world(hlm.world, subtasks=others, path=arrows, out=out, force=force,
                      title=f"{result.task}: p={path.success:.3f}, cost={path.cost:.1f}")
