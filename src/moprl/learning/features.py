"""The grid policies' observation features, computed where they are read.

:class:`~moprl.learning.ppo.OneHotCrop` (the SB3 policies) and the batched learner
(:mod:`moprl.learning.batched`) turn a subtask's crop of cell codes into the same
features: optionally the one-hot crop, the one-hot ``(2r+1) x (2r+1)`` window around
the agent (walls beyond the crop) and, per action (up, right, down, left), *risk*,
*progress*, *blocked* and *leave* (their meaning: :class:`~moprl.learning.ppo.OneHotCrop`).

The risk of a move is defined over the whole crop (how many free neighbours every
obstacle has, what each could move into), but a move's target is next to the agent,
so only the cells within three steps of the agent enter it: the target, its
neighbours (the obstacles that could enter it) and theirs (where those obstacles
could go instead). This module gathers those 25 cells and the window for every crop
of a batch at once and computes the features on them alone, with the arithmetic of
the whole-crop definition in its order (every sum of neighbours up, down, left,
right; the same float32 operations), so the features are bit for bit those of the
definition (``tests/learning/test_features.py`` holds it and compares). A policy
call spent about half of its time in the whole-crop version (the pair measurement of
a 10 x 10-room world, 2,400 episodes a step).

Numpy only: the training workers and the controller call it on every step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from moprl.subtasks.env import goal_distances, in_area_mask
from moprl.subtasks.spec import Subtask
from moprl.world.core import MOVES, CellCode, WorldBatch
from moprl.world.spec import Cell, World

__all__ = ["ACTION_FEATURES", "MASKED", "SCORE_GAIN", "crop_distances", "crop_features",
           "padded_distances", "shield_mask"]

#: Features per action (risk, progress, blocked, leave).
ACTION_FEATURES = 4
#: Gain of the shared per-action score weights: Adam moves a weight by about the
#: learning rate per update whatever its scale, so the gain sets how fast the
#: per-action features can become decisive.
SCORE_GAIN = 20.0
#: What the shield adds to a masked move's logit (:func:`shield_mask`): its
#: probability becomes 0 in float32 (the log-probabilities and the entropy stay finite).
MASKED = -1e4
#: The code of a cell beyond the crop in the padded crops (no cell code has it).
_BEYOND = 255
#: Offsets of a cell's neighbours in the order the risk sums them: up, down, left,
#: right (``(dy, dx)``).
_CROSS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def _diamond(radius: int) -> list[tuple[int, int]]:
    """The ``(dy, dx)`` offsets within ``radius`` steps (Manhattan), row-major."""
    return [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)
            if abs(dy) + abs(dx) <= radius]


_CELLS = _diamond(3)  # every cell a move's risk reads
_AT = {c: i for i, c in enumerate(_CELLS)}
_NEAR = _diamond(2)  # cells whose free neighbours are counted
_NEAR_AT = {c: i for i, c in enumerate(_NEAR)}
#: For each near cell, the positions (in ``_CELLS``) of its neighbours, up/down/left/right.
_NEAR_NBRS = np.array([[_AT[(y + dy, x + dx)] for dy, dx in _CROSS] for y, x in _NEAR])
_NEAR_IN_CELLS = np.array([_AT[c] for c in _NEAR])
#: The targets of the moves (``MOVES`` is ``(dx, dy)``), as ``(dy, dx)``.
_TARGETS = [(dy, dx) for dx, dy in MOVES]
_TARGET_IN_CELLS = np.array([_AT[t] for t in _TARGETS])
_TARGET_IN_NEAR = np.array([_NEAR_AT[t] for t in _TARGETS])
#: For each target, the positions (in ``_NEAR``) of its neighbours, up/down/left/right.
_TARGET_NBRS = np.array([[_NEAR_AT[(y + dy, x + dx)] for dy, dx in _CROSS]
                         for y, x in _TARGETS])


def _cross_sum(values: NDArray[np.float32], nbrs: NDArray[np.int64]) -> NDArray[np.float32]:
    """``values[:, nbrs[:, 0]] + ... + values[:, nbrs[:, 3]]``, summed left to right
    (up, down, left, right: the whole-crop definition's order)."""
    out: NDArray[np.float32] = values[:, nbrs[:, 0]] + values[:, nbrs[:, 1]]
    out += values[:, nbrs[:, 2]]
    out += values[:, nbrs[:, 3]]
    return out


def crop_features(codes: NDArray[np.integer], *, num_codes: int, radius: int,
                  distance: NDArray[np.float32] | None = None, crop: bool = False,
                  shield: bool = False) -> NDArray[np.float32]:
    """The features of a batch of crops, as one float32 row per crop.

    :param codes: ``(N, h, w)`` cell codes (:class:`~moprl.world.core.CellCode`;
        codes above ``num_codes - 1`` count as ``num_codes - 1``, as any integer
        values do after clamping).
    :param num_codes: the one-hot width.
    :param radius: the window's radius ``r`` (0: no window).
    :param distance: the ``(h + 2, w + 2)`` padded distances to the goal
        (:func:`~moprl.learning.batched.padded_distances`), one map for all crops, or
        ``(N, h + 2, w + 2)``, one per crop; ``None``: no per-action features.
    :param crop: include the one-hot crop.
    :param shield: the shield's risk (:class:`~moprl.learning.config.PpoConfig`'s
        ``shield``): a cell an obstacle holds now also has the chance that it moves away
        and a neighbouring obstacle enters it (half of each neighbour's
        ``1 / (free neighbours + 1)``: the order in which the obstacles move is not
        observed, and the neighbour enters only if it moves second). Without it such a
        cell has risk 0 unless its obstacle cannot move, and a policy trained to a target
        spends most of its failures there (four rooms, seed 1: 40-70% of the collisions
        of the subtasks at their cap).
    :return: ``(N, (h*w if crop) * num_codes + (2r+1)^2 * num_codes + 16 if distance)``:
        the one-hot crop (cell-major, code-minor), the one-hot window (row-major), then
        per action risk, progress, blocked, leave.
    """
    n, h, w = codes.shape
    idx = np.clip(codes, 0, num_codes - 1).astype(np.uint8)
    parts: list[NDArray[np.float32]] = []
    one_hot = np.eye(num_codes, dtype=np.float32)  # row c: code c
    if crop:
        parts.append(np.take(one_hot, idx.reshape(n, h * w), axis=0).reshape(n, -1))
    if radius <= 0 and distance is None:
        return np.concatenate(parts, axis=1) if parts else np.zeros((n, 0), np.float32)
    pad = max(3, radius)
    wide = w + 2 * pad
    padded = np.full((n, h + 2 * pad, wide), _BEYOND, dtype=np.uint8)
    padded[:, pad:pad + h, pad:pad + w] = idx
    flat = padded.reshape(n, -1)
    agent = (idx.reshape(n, -1) == int(CellCode.AGENT)).argmax(axis=1)  # 0 without one
    ay, ax = agent // w, agent % w
    centre = (ay + pad) * wide + ax + pad
    if radius > 0:
        offsets = np.array([dy * wide + dx for dy in range(-radius, radius + 1)
                            for dx in range(-radius, radius + 1)])
        window = np.take_along_axis(flat, centre[:, None] + offsets, axis=1)
        window[window == _BEYOND] = int(CellCode.WALL)
        parts.append(np.take(one_hot, window, axis=0).reshape(n, -1))
    if distance is not None:
        parts.append(_action_features(flat, centre, wide, ay, ax, distance, shield))
    return np.concatenate(parts, axis=1)


def _action_features(flat: NDArray[np.uint8], centre: NDArray[np.int64], wide: int,
                     ay: NDArray[np.int64], ax: NDArray[np.int64],
                     distance: NDArray[np.float32], shield: bool) -> NDArray[np.float32]:
    """Risk, progress, blocked and leave of the four moves from the cells around each
    agent (``flat``: the padded crops, rows ``wide`` long; ``centre``: the agent's
    padded cell)."""
    n = flat.shape[0]
    offsets = np.array([dy * wide + dx for dy, dx in _CELLS])
    cells = np.take_along_axis(flat, centre[:, None] + offsets, axis=1)  # (n, 25)
    floor = (cells == int(CellCode.FLOOR)).astype(np.float32)
    obstacle = (cells == int(CellCode.OBSTACLE)).astype(np.float32)
    free = _cross_sum(floor, _NEAR_NBRS)  # free neighbours of the near cells
    near_obstacle = obstacle[:, _NEAR_IN_CELLS]
    moves_in = np.where(free > 0, near_obstacle / np.maximum(free, np.float32(1.0)),
                        np.float32(0.0))
    t_free = free[:, _TARGET_IN_NEAR]
    t_obstacle = obstacle[:, _TARGET_IN_CELLS]
    stays = t_obstacle * (t_free == 0).astype(np.float32)
    risk = floor[:, _TARGET_IN_CELLS] * _cross_sum(moves_in, _TARGET_NBRS) + stays
    if shield:
        leaving = near_obstacle / (free + np.float32(1.0))
        vacated = np.float32(0.5) * _cross_sum(leaving, _TARGET_NBRS)
        risk = risk + t_obstacle * (np.float32(1.0) - stays) * np.minimum(vacated,
                                                                          np.float32(1.0))
    risk = np.minimum(risk, np.float32(1.0))
    target = cells[:, _TARGET_IN_CELLS]
    blocked = (target == int(CellCode.WALL)).astype(np.float32)
    leave = ((target == int(CellCode.OUTSIDE)) | (target == _BEYOND)).astype(np.float32)
    dist = distance.reshape(-1, distance.shape[-2] * distance.shape[-1])  # (1 or n, cells)
    dwide = distance.shape[-1]
    moves = np.array([dy * dwide + dx for dy, dx in _TARGETS])
    here_at = (ay + 1) * dwide + ax + 1
    rows = np.arange(n) if dist.shape[0] > 1 else np.zeros(n, dtype=np.int64)
    here = dist[rows, here_at][:, None]
    there = np.where(blocked > 0, here, dist[rows[:, None], here_at[:, None] + moves])
    progress = (np.clip(here - there, np.float32(-1.0), np.float32(1.0))
                * (np.float32(1.0) - leave) - leave)
    out = np.stack([risk, progress, blocked, leave], axis=2)  # (n, move, feature)
    return out.reshape(n, 4 * ACTION_FEATURES).astype(np.float32, copy=False)


def crop_distances(world: World, subtask: Subtask, avoid: frozenset[Cell] = frozenset(),
                   ) -> list[float]:
    """Obstacle-free distance to the goal of every cell of the subtask's crop
    (row-major; ``inf`` where the goal cannot be reached inside the area)."""
    core = WorldBatch(world, 1, 0)
    inside = in_area_mask(world, core, subtask, avoid)
    dist = goal_distances(inside, core.open_cells, core.neighbours, core.flat(subtask.goal))
    x0, y0, w, h = subtask.area
    ys, xs = np.mgrid[y0:y0 + h, x0:x0 + w]
    flat = ((ys + 1) * core.pw + xs + 1).ravel()
    return [float(v) for v in dist[flat]]


def padded_distances(world: World, subtask: Subtask) -> NDArray[np.float32]:
    """The ``(h + 2, w + 2)`` float32 distance map the per-action features read
    (:class:`~moprl.learning.ppo.OneHotCrop` keeps it as its buffer): the crop's
    distances to the goal, an unreachable cell one more than the farthest reachable
    one, the border one more again."""
    _, _, w, h = subtask.area
    d = np.asarray(crop_distances(world, subtask), dtype=np.float32).reshape(h, w)
    finite = np.isfinite(d)
    far = float(d[finite].max()) + 1.0 if finite.any() else 1.0
    d = np.where(finite, d, np.float32(far)).astype(np.float32)
    return np.pad(d, 1, constant_values=np.float32(far + 1))


def shield_mask(feats: NDArray[np.float32]) -> NDArray[np.float32]:
    """The shield's mask as logits to add: :data:`MASKED` for every move whose chance
    of failing at once (its risk; 1 for a move that leaves the area) is above the
    least among the four, 0 for the others; at least one move always stays open.

    :param feats: ``(..., 4, ACTION_FEATURES)`` per-action features (risk first,
        leave last).
    :return: ``(..., 4)`` float32.
    """
    fail = np.maximum(feats[..., 0], feats[..., 3])
    least = fail.min(axis=-1, keepdims=True)
    return np.where(fail > least + np.float32(1e-6), np.float32(MASKED),
                    np.float32(0.0)).astype(np.float32)
