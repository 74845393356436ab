"""Learning curves: written per subtask by both learners, one row per rollout, and
recording them changes no number of the training."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from moprl.learning.curves import COLUMNS, curve_file, read_curves, write_curves
from moprl.subtasks import builtin_set
from moprl.world import load_world

torch = pytest.importorskip("torch")

WORLD = load_world("four-rooms")
SUBS = [s for s in builtin_set("four-rooms/small", WORLD) if s.name in ("start->d1", "d1->p")]


def _check_rows(rows: list[dict[str, float]], rollout: int, steps: int) -> None:
    assert len(rows) == math.ceil(steps / rollout)
    assert [r["steps"] for r in rows] == [rollout * (i + 1) for i in range(len(rows))]
    episodes = [r["episodes"] for r in rows]
    assert episodes == sorted(episodes) and episodes[-1] > 0
    assert sum(r["rollout_episodes"] for r in rows) == episodes[-1]
    for r in rows:
        if r["rollout_episodes"]:
            assert 0.0 <= r["success"] <= 1.0 and math.isfinite(r["return"])
        else:
            assert math.isnan(r["success"])


def test_batched_curves_change_nothing() -> None:
    from moprl.learning.batched import train_stacked
    from moprl.learning.config import PpoConfig

    # without the shield: with it these two succeed in every episode from the second
    # rollout on, and the test would no longer see learning in the success column
    config = PpoConfig(shield=False)
    plain = train_stacked(WORLD, SUBS, 2048, [3, 4], config)
    curves: list[list[dict[str, float]]] = [[], []]
    recorded = train_stacked(WORLD, SUBS, 2048, [3, 4], config, curves=curves)
    for a, b in zip(plain.state_dict().values(), recorded.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    for rows in curves:
        _check_rows(rows, config.n_envs * config.n_steps, 2048)
        assert all(math.isfinite(r["value_loss"]) and r["entropy"] > 0 for r in rows)
    # learning shows in the curve: the last rollouts succeed more than the first
    assert np.nanmean([r["success"] for r in curves[0][-3:]]) > curves[0][0]["success"]


def test_sb3_curve_changes_nothing() -> None:
    from moprl.learning.config import PpoConfig
    from moprl.learning.ppo import train_policy

    config = PpoConfig(learner="sb3")
    plain = train_policy(WORLD, SUBS[0], 1024, 5, config)
    curve: list[dict[str, float]] = []
    recorded = train_policy(WORLD, SUBS[0], 1024, 5, config, curve=curve)
    for a, b in zip(plain.state_dict().values(), recorded.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    _check_rows(curve, config.n_envs * config.n_steps, 1024)
    assert math.isnan(curve[0]["value_loss"])          # SB3 logs the update before
    assert all(math.isfinite(r["value_loss"]) for r in curve[1:])


def test_training_writes_a_curve_per_subtask(tiny_run_dir: Path) -> None:
    for sub in SUBS:
        rows = read_curves(tiny_run_dir, sub.name)
        assert len(rows) == 1 and rows[0]["steps"] == 256   # 256 steps: one rollout
        assert (tiny_run_dir / curve_file(sub.name)).read_text().splitlines()[0] == \
            ",".join(COLUMNS)
    assert curve_file("a->b") != curve_file("a_>b")            # names stay apart


def test_curve_file_round_trip(tmp_path: Path) -> None:
    rows = [{"steps": 10, "episodes": 2, "rollout_episodes": 2, "success": 0.5,
             "return": -1.25, "policy_loss": 0.1, "value_loss": 0.2, "entropy": 1.3},
            {"steps": 20, "episodes": 2, "rollout_episodes": 0, "success": math.nan,
             "return": math.nan, "policy_loss": 0.0, "value_loss": 0.1, "entropy": 1.2}]
    write_curves(tmp_path, "x->y", rows)
    back = read_curves(tmp_path, "x->y")
    assert back[0] == pytest.approx(rows[0])
    assert math.isnan(back[1]["success"]) and back[1]["steps"] == 20


def test_tensorboard_event_files(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from moprl.learning.train import train_run

    train_run(WORLD, SUBS[:1], tmp_path / "run", 512, 20, workers=1, seed=0,
              log="tensorboard")
    folders = list((tmp_path / "run" / "tensorboard").iterdir())
    assert len(folders) == 1
    acc = EventAccumulator(str(folders[0]))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert f"{SUBS[0].name}/value_loss" in tags
    events = acc.Scalars(f"{SUBS[0].name}/value_loss")
    assert [e.step for e in events] == [256, 512]
    rows = read_curves(tmp_path / "run", SUBS[0].name)
    assert [e.value for e in events] == pytest.approx([r["value_loss"] for r in rows],
                                                      rel=1e-5)
