"""Learning curves: one row per PPO rollout of a subtask, kept in its run directory.

Training writes ``curves/<subtask>.csv`` beside the weights (both learners, every run;
recording changes no number), and with ``log="tensorboard"`` (``moprl train --log
tensorboard``, the ``tensorboard`` extra) TensorBoard event files under
``tensorboard/<subtask>/`` as well (``tensorboard --logdir RUN/tensorboard``).

Columns (:data:`COLUMNS`), one row per rollout:

- ``steps``: environment steps of this subtask so far (after the rollout);
- ``episodes``: training episodes finished so far;
- ``rollout_episodes``: episodes that ended in this rollout;
- ``success``: the fraction of those that reached the goal (empty when none ended);
- ``return``: their mean training return (the learner's rewards, shaping included);
- ``policy_loss``, ``value_loss``, ``entropy``: means over the rollout's minibatch
  updates (the batched learner: of this rollout's update; the SB3 learner: SB3's
  ``train/policy_gradient_loss``, ``train/value_loss`` and ``-train/entropy_loss`` of
  the update before the rollout, so empty on the first row).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

from moprl.io import atomic_write_text
from moprl.learning.store import weights_file

__all__ = ["COLUMNS", "CURVES_DIR", "curve_file", "curve_row", "read_curves", "write_curves",
           "write_tensorboard"]

#: The columns of a curve file, in order.
COLUMNS = ("steps", "episodes", "rollout_episodes", "success", "return", "policy_loss",
           "value_loss", "entropy")

#: The folder of the curve files inside a run directory.
CURVES_DIR = "curves"


def curve_file(name: str) -> str:
    """The curve file of subtask ``name``, relative to the run directory (the stem of
    its weights file: names with characters a file name cannot hold stay apart)."""
    return f"{CURVES_DIR}/{Path(weights_file(name)).stem}.csv"


def curve_row(steps: int, episodes: int, rollout_episodes: int, rollout_successes: int,
              rollout_return: float, policy_loss: float, value_loss: float,
              entropy: float) -> dict[str, float]:
    """One row: totals so far and this rollout's means (NaN where nothing ended).

    :param rollout_return: the summed training return of the episodes that ended.
    """
    ended = max(rollout_episodes, 0)
    return {"steps": steps, "episodes": episodes, "rollout_episodes": ended,
            "success": rollout_successes / ended if ended else math.nan,
            "return": rollout_return / ended if ended else math.nan,
            "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy}


def _cell(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return "" if math.isnan(value) else f"{value:.6g}"


def write_curves(run: str | Path, name: str, rows: Sequence[dict[str, float]]) -> Path:
    """Write subtask ``name``'s curve into run directory ``run`` (atomically)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row[c]) for c in COLUMNS])
    path = Path(run) / curve_file(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, buf.getvalue())
    return path


def read_curves(run: str | Path, name: str) -> list[dict[str, float]]:
    """Subtask ``name``'s curve from run directory ``run`` (empty cells as NaN).

    :raises FileNotFoundError: when the run has no curve for it (trained before
        curves were kept, or not trained).
    """
    text = (Path(run) / curve_file(name)).read_text(encoding="utf-8")
    rows = list(csv.DictReader(io.StringIO(text)))
    return [{c: (float(r[c]) if r[c] != "" else math.nan) for c in COLUMNS} for r in rows]


def write_tensorboard(run: str | Path, name: str, rows: Sequence[dict[str, float]]) -> Path:
    """Write subtask ``name``'s curve as TensorBoard scalars under
    ``run/tensorboard/<subtask>/`` (x axis: ``steps``); needs the ``tensorboard``
    extra."""
    from torch.utils.tensorboard import SummaryWriter

    folder = Path(run) / "tensorboard" / Path(curve_file(name)).stem
    writer = SummaryWriter(log_dir=str(folder))
    try:
        for row in rows:
            for column in COLUMNS[3:]:
                if not math.isnan(row[column]):
                    writer.add_scalar(f"{name}/{column}", row[column], int(row["steps"]))
    finally:
        writer.close()
    return folder
