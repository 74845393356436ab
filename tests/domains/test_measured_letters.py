"""The completion letter from the labelling function: a key-and-door line where the
key is carried, so ``key->door`` completes with ``{door, key}``, which a task that
needs the key at the door depends on."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

pytest.importorskip("stable_baselines3")

LENGTH, KEY, DOOR = 8, 2, 6


class KeyLine(gym.Env[Any, Any]):
    """Cells 0-7 in a row, the agent starting on 0; 0 moves left, 1 right. Stepping on
    cell 2 picks up the key (carried from then on); cell 6 is the door."""

    observation_space = spaces.Box(0.0, 1.0, (LENGTH + 1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self) -> None:
        self.cell, self.key = 0, False

    def _obs(self) -> Any:
        out = np.zeros(LENGTH + 1, dtype=np.float32)
        out[self.cell] = 1.0
        out[LENGTH] = float(self.key)
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.cell, self.key = 0, False
        return self._obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self.cell = int(np.clip(self.cell + (1 if int(action) == 1 else -1), 0, LENGTH - 1))
        self.key = self.key or self.cell == KEY
        return self._obs(), 0.0, False, False, {}


def _cell(state: Any) -> int:
    return int(state.env.unwrapped.cell)


def _label(state: Any) -> set[str]:
    env = state.env.unwrapped
    return ({"key"} if env.key else set()) | ({"door"} if env.cell == DOOR else set())


def _place(env: Any, region: str, rng: np.random.Generator) -> tuple[Any, dict[str, Any]]:
    _, info = env.reset(seed=int(rng.integers(2**31 - 1)))
    inner = env.unwrapped
    inner.cell = KEY if region == "key" else DOOR
    inner.key = True  # both regions are reached carrying the key
    return inner._obs(), info


def _domain(**labels: Any) -> Any:
    from moprl.domains.gym import GymDomain, GymSubtask

    return GymDomain(
        KeyLine, label=_label, atoms=["key", "door"], place=_place, name="key-line",
        regions={"key": lambda s: _cell(s) == KEY, "door": lambda s: _cell(s) == DOOR},
        # what may hold on the way is named (the planner cannot learn that a letter
        # never occurs from episodes that did not show it); what holds at the end is not
        subtasks=[GymSubtask("start", "key", max_steps=20, possible=[]),
                  GymSubtask("key", "door", max_steps=20, possible=["key"], **labels)],
        distance=lambda s, sub: float(abs((KEY if sub.goal == "key" else DOOR) - _cell(s))))


TASK = "F door & G (door -> key)"


def test_the_completion_letter_is_measured(tmp_path: Path) -> None:
    from moprl.learning.domain import train_domain
    from moprl.learning.domain_run import load_domain_run
    from moprl.pipeline import evaluate_paths, plan_task, run_model

    domain = _domain()
    assert domain.measured_labels == {"start->key", "key->door"}
    spec = {s.name: s for s in domain.subtasks}
    assert spec["key->door"].labels == {"door"}  # the static default, before training
    run = train_domain(domain, tmp_path / "run", 3000, 0, episodes=100)
    assert run.statistics["key->door"].success == 1.0
    counts = json.loads((tmp_path / "run" / "manifest.json").read_text())["completion"]
    assert counts["key->door"] == {"key,door": 100} and counts["start->key"] == {"key": 100}
    assert run.completion_letters() == {"start->key": {"key"}, "key->door": {"key", "door"}}
    assert load_domain_run(domain, tmp_path / "run").completion == run.completion
    plan = plan_task(run, TASK, run_model(run))
    assert plan.satisfiable and list(plan.safest().subtasks) == ["start->key", "key->door"]
    (ev,) = evaluate_paths(run, plan, [plan.safest()], episodes=50, seed=0)
    assert ev.report.measured.success == 1.0

    # named labels win over the counts (kept, not used): {door} alone never satisfies it
    fixed = _domain(labels=["door"])
    assert fixed.measured_labels == {"start->key"}
    again = train_domain(fixed, tmp_path / "fixed", 3000, 0, episodes=100)
    assert again.completion["key->door"] == {"key,door": 100}
    assert "key->door" not in again.completion_letters()
    assert not plan_task(again, TASK, run_model(again)).satisfiable


def test_a_manifests_counts_are_checked(tmp_path: Path) -> None:
    from moprl.learning.config import PpoConfig
    from moprl.learning.domain_run import DomainRun, load_domain_run
    from moprl.learning.store import RunError

    domain = _domain()
    DomainRun(tmp_path, domain, 0, 10, 10, PpoConfig(shield=False),
              completion={"key->door": {"key,door": 3}}).save()
    path = tmp_path / "manifest.json"
    doc = json.loads(path.read_text())
    for bad in ({"key->door": {"key,door": -1}}, {"key->door": {"lock": 2}},
                {"key->door": ["key"]}):
        doc["completion"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(RunError, match="completion"):
            load_domain_run(domain, tmp_path)
