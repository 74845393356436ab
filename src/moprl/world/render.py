"""Pictures of worlds: ASCII maps, RGB arrays and matplotlib figures.

:func:`ascii_map` and :func:`rgb_array` are cheap (numpy only) and back the
Gymnasium env's ``"ansi"`` and ``"rgb_array"`` render modes; :func:`plot_world`
draws a figure in the style of the thesis's Figures 5.1/5.6 (walls, doors,
coloured goal cells, start, room names, obstacles, optional subtask arrows and a
highlighted path) and imports matplotlib only when called.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from moprl.io import output_open, save_figure

# Lazy imports: matplotlib and PIL are imported where a picture is drawn.

if TYPE_CHECKING:
    from moprl.world.spec import Cell, World

_WALL_RGB = (60, 60, 60)
_FLOOR_RGB = (245, 245, 245)
_DOOR_RGB = (166, 118, 70)
_LABEL_RGB = (120, 120, 220)
_START_RGB = (255, 215, 120)
_OBST_RGB = (220, 40, 40)
_AGENT_RGB = (30, 30, 200)
#: Longest side of a world figure, in inches (at 150 dpi: 2,400 pixels).
MAX_FIGURE_INCHES = 16.0
#: Above this many subtask arrows they are drawn as plain segments.
MAX_ARROWS = 400


def ascii_map(world: World, agent: Cell | None = None,
              obstacles: Sequence[Cell] | NDArray[np.int64] = ()) -> str:
    """The grid as text; ``A`` marks the agent and ``o`` the obstacles."""
    rows = [list(r) for r in world.rows]
    for x, y in np.asarray(obstacles, dtype=np.int64).reshape(-1, 2):
        rows[int(y)][int(x)] = "o"
    if agent is not None:
        rows[agent[1]][agent[0]] = "A"
    return "\n".join("".join(r) for r in rows)


def describe(world: World) -> str:
    """A text legend: size, rooms (cells, obstacles, labelled cells) and doors."""
    lines = [f"{world.name}: {world.width} x {world.height}, {world.num_rooms} rooms, "
             f"{len(world.doors)} doors, {world.num_obstacles} moving obstacles"]
    if world.description:
        lines.append(world.description)
    for label in world.room_labels:
        cells = world.room_cells(label)
        marks = [f"{world.cell_name(c)} {c}" for c in cells if world.cell_labels(c)]
        x, y, w, h = world.room_bbox(label)
        lines.append(f"  room {label:<4} {len(cells):>3} cells, area ({x},{y},{w},{h}), "
                     f"{world.obstacle_counts.get(label, 0)} obstacle(s)"
                     + (f"; {', '.join(marks)}" if marks else ""))
    for door in world.doors:
        rooms = sorted({r for dx, dy in ((0, -1), (1, 0), (0, 1), (-1, 0))
                        if not world.is_wall((door[0] + dx, door[1] + dy))
                        and (r := world.room_of((door[0] + dx, door[1] + dy))) is not None})
        lines.append(f"  door {world.cell_name(door):<4} {door} joins {' and '.join(rooms)}")
    return "\n".join(lines)


def _color_rgb(color: str | None, default: tuple[int, int, int]) -> tuple[int, int, int]:
    if color is None:
        return default
    try:
        from matplotlib.colors import to_rgb
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return default
    r, g, b = to_rgb(color)
    return (int(r * 255), int(g * 255), int(b * 255))


def cell_colors(world: World) -> NDArray[np.uint8]:
    """Static RGB colour of every cell, shape (H, W, 3)."""
    img = np.empty((world.height, world.width, 3), dtype=np.uint8)
    img[:] = _FLOOR_RGB
    img[world.wall] = _WALL_RGB
    img[world.door] = _DOOR_RGB
    for cell, labels in world.labelled_cells.items():
        if world.door[cell[1], cell[0]]:
            continue
        if "start" in labels:
            rgb = _START_RGB
        else:
            rgb = _LABEL_RGB
            for lab in labels:
                col = world.label_color(lab)
                if col:
                    rgb = _color_rgb(col, _LABEL_RGB)
                    break
        img[cell[1], cell[0]] = rgb
    return img


def rgb_array(world: World, agent: Cell | None = None,
              obstacles: Sequence[Cell] | NDArray[np.int64] = (), cell_px: int = 16,
              base: NDArray[np.uint8] | None = None) -> NDArray[np.uint8]:
    """An RGB image (H*cell_px, W*cell_px, 3) of the world with agent and obstacles."""
    img = (cell_colors(world) if base is None else base).copy()
    obs = np.asarray(obstacles, dtype=np.int64).reshape(-1, 2)
    img[obs[:, 1], obs[:, 0]] = _OBST_RGB
    if agent is not None:
        img[agent[1], agent[0]] = _AGENT_RGB
    big = np.repeat(np.repeat(img, cell_px, axis=0), cell_px, axis=1)
    if cell_px >= 4:  # thin grid lines
        big[::cell_px, :, :] = (big[::cell_px, :, :] * 0.85).astype(np.uint8)
        big[:, ::cell_px, :] = (big[:, ::cell_px, :] * 0.85).astype(np.uint8)
    return big


def plot_world(world: World, *, obstacles: Sequence[Cell] | NDArray[np.int64] = (),
               agent: Cell | None = None,
               subtasks: Sequence[tuple[Cell, Cell]] = (),
               path: Sequence[tuple[Cell, Cell]] = (),
               title: str | None = None, ax: Any = None, out: str | Path | None = None,
               force: bool = False) -> Any:
    """Draw the world with matplotlib in the style of the thesis's figures.

    :param world: the world.
    :param obstacles: obstacle cells to draw (e.g. one spawn); none by default.
    :param agent: an agent cell to draw.
    :param subtasks: ``(start, goal)`` pairs drawn as thin grey arrows.
    :param path: ``(start, goal)`` pairs of a chosen path, drawn as thick
        numbered arrows.
    :param title: figure title (default: the world's name).
    :param ax: an existing matplotlib axes to draw into.
    :param out: write a PNG there (:func:`moprl.io.save_figure`) and close the figure.
    :param force: replace an existing file at ``out`` that moprl did not write.
    :return: the matplotlib axes.
    """
    import matplotlib

    if ax is None and out is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = None
    # inches per cell: the thesis-like 0.42 for small maps, shrinking so that the
    # longer side never exceeds MAX_FIGURE_INCHES (2,400 px at 150 dpi)
    scale = min(0.42, MAX_FIGURE_INCHES / max(world.width, world.height))
    if ax is None:
        fig, ax = plt.subplots(figsize=(max(4.0, world.width * scale),
                                        max(4.0, world.height * scale)))
    detailed = scale >= 0.2  # cell grid, cell and room labels only where readable
    colors = cell_colors(world)
    ax.imshow(colors, interpolation="nearest")
    step = max(2, int(np.ceil(max(world.width, world.height) / 40)))
    if detailed:
        ax.set_xticks(np.arange(-0.5, world.width, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, world.height, 1), minor=True)
        ax.grid(which="minor", color="#cccccc", linewidth=0.4)
        ax.tick_params(which="minor", length=0)
    ax.set_xticks(range(0, world.width, step))
    ax.set_yticks(range(0, world.height, step))
    ax.tick_params(labelsize=7)
    for cell, labels in world.labelled_cells.items() if detailed else ():
        text = "S" if "start" in labels else ",".join(labels)
        red, green, blue = (int(v) for v in colors[cell[1], cell[0]])
        ink = "white" if 0.299 * red + 0.587 * green + 0.114 * blue < 110 else "black"
        ax.text(cell[0], cell[1], text, ha="center", va="center",
                fontsize=6 if len(text) > 2 else 8, color=ink, fontweight="bold")
    for label in world.room_labels if detailed else ():
        cells = np.array([c for c in world.room_cells(label) if not world.cell_labels(c)])
        if cells.size == 0:
            continue
        centre = cells.mean(axis=0)
        nearest = cells[np.argmin(((cells - centre) ** 2).sum(axis=1))]
        ax.text(nearest[0], nearest[1], label, ha="center", va="center", fontsize=9,
                color="#888888", style="italic")
    obs = np.asarray(obstacles, dtype=np.int64).reshape(-1, 2)
    if obs.size:
        ax.scatter(obs[:, 0], obs[:, 1], s=90 * (scale / 0.42) ** 2, c="#dc2828", marker="o",
                   zorder=3, label="obstacle")
    if agent is not None:
        ax.scatter([agent[0]], [agent[1]], s=110 * (scale / 0.42) ** 2, c="#1e1ec8",
                   marker="^", zorder=4)
    if len(subtasks) > MAX_ARROWS:  # thousands of arrows: plain segments, one artist
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection([(a, b) for a, b in subtasks], colors="#777777",
                                         linewidths=0.4, alpha=0.5))
    else:
        for a, b in subtasks:
            ax.annotate("", xy=b, xytext=a, arrowprops={
                "arrowstyle": "->", "color": "#777777", "lw": 0.8, "alpha": 0.7,
                "shrinkA": 4, "shrinkB": 4, "connectionstyle": "arc3,rad=0.12"})
    for i, (a, b) in enumerate(path):
        ax.annotate("", xy=b, xytext=a, arrowprops={
            "arrowstyle": "-|>", "color": "#e07000", "lw": 2.4, "shrinkA": 5, "shrinkB": 5,
            "connectionstyle": "arc3,rad=0.12"}, zorder=5)
        mx, my = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
        ax.text(mx, my, str(i + 1), fontsize=8, color="white", ha="center", va="center",
                bbox={"boxstyle": "circle,pad=0.2", "fc": "#e07000", "ec": "none"}, zorder=6)
    ax.set_title(title if title is not None else world.name)
    if out is not None:
        try:
            save_figure(ax.figure, out, force)
        finally:
            if fig is not None:
                plt.close(fig)
    return ax


def write_gif(world: World, trajectories: Sequence[tuple[Any, Any]], out: str | Path,
              force: bool = False, cell_px: int = 12, fps: int = 8) -> None:
    """Animate one episode as a GIF (one frame per step, looping).

    :param world: the world.
    :param trajectories: ``(agent cell, obstacle cells)`` per step, e.g. a recorded
        :class:`~moprl.control.controller.Simulation`'s ``trajectories``.
    :param out: the GIF path (written by :func:`moprl.io.output_open`).
    :param force: replace an existing file at ``out`` that moprl did not write.
    :param cell_px: pixels per cell.
    :param fps: frames per second.
    """
    from PIL import Image

    if not trajectories:
        raise ValueError("no recorded steps to animate")
    base = cell_colors(world)
    frames = [Image.fromarray(rgb_array(world, a, o, cell_px=cell_px, base=base))
              for a, o in trajectories]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=round(1000 / fps), loop=0)
    with output_open(out, "wb", force) as fh:
        fh.write(buf.getvalue())


#: One character per room in :func:`room_overlay` (they repeat past the 61st room).
ROOM_SYMBOLS = "123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"


def room_overlay(world: World) -> list[str]:
    """The map's rows with each room's cells as its symbol (:data:`ROOM_SYMBOLS`,
    repeating past the 61st room), ``+`` on doors and ``#`` on walls."""
    symbols = np.array(list(ROOM_SYMBOLS + "+#"))
    codes = np.where(world.room >= 0, world.room % len(ROOM_SYMBOLS), len(ROOM_SYMBOLS))
    codes = np.where(world.wall, len(ROOM_SYMBOLS) + 1, codes)
    return ["".join(row) for row in symbols[codes]]


def world_summary(world: World, obstacles: Any = ()) -> dict[str, Any]:
    """The world as a JSON-ready record (``moprl show --json``): size, start, rooms
    with their cells, bounding box and obstacle count, labelled cells, letters and
    the obstacle cells given (e.g. one spawn)."""
    return {
        "name": world.name, "width": world.width, "height": world.height,
        "start": list(world.start), "rooms": {
            lab: {"cells": len(world.room_cells(lab)), "area": list(world.room_bbox(lab)),
                  "obstacles": world.obstacle_counts.get(lab, 0)}
            for lab in world.room_labels},
        "labelled_cells": [{"cell": list(c), "labels": list(labs), "room": world.room_of(c)}
                           for c, labs in world.labelled_cells.items()],
        "letters": sorted(sorted(lt) for lt in world.letters),
        "obstacles": np.asarray(obstacles, dtype=np.int64).reshape(-1, 2).tolist()}
