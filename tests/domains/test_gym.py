"""The Gymnasium adapter: labels, regions, placement, ended episodes, fingerprints."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from moprl.control.controller import simulate_domain
from moprl.domains.base import Domain, DomainError, Episodes, mask_letter
from moprl.domains.gym import GymDomain, GymState, GymSubtask
from moprl.tasks import compile


class Line(gym.Env[np.ndarray, int]):
    """A line of 8 cells; 0 left, 1 right, 2 stay; the episode terminates at cell 7."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0, 7, (1,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.pos = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.pos = 1
        return np.array([self.pos], dtype=np.float32), {"pos": self.pos}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.pos = int(np.clip(self.pos + (1, -1, 0)[[1, 0, 2].index(int(action))], 0, 7))
        return (np.array([self.pos], dtype=np.float32), 0.0, self.pos == 7, False,
                {"pos": self.pos})


def at(cell: int) -> Any:
    return lambda s: s.info["pos"] == cell


def place(env: Any, region: str, rng: np.random.Generator) -> tuple[Any, dict[str, Any]]:
    env.pos = {"a": 3, "end": 7, "pit": 0}[region]
    return np.array([env.pos], dtype=np.float32), {"pos": env.pos}


def line(**kw: Any) -> GymDomain:
    args: dict[str, Any] = {
        "label": lambda s: {"a"} if s.info["pos"] == 3 else ({"end"} if s.info["pos"] == 7
                                                              else set()),
        "atoms": ["a", "end"], "regions": {"a": at(3), "end": at(7), "pit": at(0)},
        "subtasks": [GymSubtask("start", "a"), GymSubtask("a", "end")],
        "place": place, "failure": at(0), "name": "line"}
    args.update(kw)
    return GymDomain(Line, **args)


def test_adapter_satisfies_the_protocols_and_labels_states() -> None:
    d = line()
    assert isinstance(d, Domain)
    eps = d.episodes(4, 0)
    assert isinstance(eps, Episodes)
    eps.reset()
    assert d.start_letter == frozenset()
    eps.step(np.array([1, 1, 0, 2]), np.array([True, True, True, False]))
    assert [sorted(mask_letter(d.atoms, int(m))) for m in eps.letters()] == [[], [], [], []]
    failed = eps.step(np.array([1, 0, 0, 1]), np.array([True, False, True, False]))
    # episode 0 reached cell 3 (atom a); episode 2 fell into the pit (a failure)
    assert sorted(mask_letter(d.atoms, int(eps.letters()[0]))) == ["a"]
    assert failed.tolist() == [False, False, True, False]
    spec = d.subtasks[0]
    assert eps.reached(spec).tolist() == [True, False, False, False]
    assert eps.inside(spec).all()  # no area: everywhere


def test_placement_and_restricted_actions() -> None:
    d = line(actions=[1, 2])  # policy action 0 = right, 1 = stay
    assert d.action_space(d.subtasks[0]) == spaces.Discrete(2)
    eps = d.episodes(2, 0)
    eps.reset(d.subtasks[1])  # starts in region a
    assert d.subtasks[1].start == "a" and eps.reached(d.subtasks[0]).all()
    eps.step(np.array([0, 1]), np.ones(2, dtype=bool))
    assert [s.info["pos"] for s in eps.states if s is not None] == [4, 3]


def test_a_step_after_the_environment_ended_fails() -> None:
    d = line()
    eps = d.episodes(1, 0)
    eps.reset(d.subtasks[1])
    for _ in range(4):
        assert not eps.step(np.array([1]), np.ones(1, dtype=bool))[0]
    assert eps.reached(d.subtasks[1])[0] and eps.ended[0]
    assert eps.step(np.array([1]), np.ones(1, dtype=bool))[0]


def test_the_controller_runs_a_gym_domain_with_its_monitor() -> None:
    d = line()

    def right(obs: np.ndarray, deterministic: bool) -> np.ndarray:
        return np.ones(len(obs), dtype=np.int64)

    sim = simulate_domain(d, list(d.subtasks), [right, right], compile("F (a & F end)"), 5, 0)
    assert sim.successes == 5 and sim.steps.tolist() == [6] * 5  # 1 -> 7
    # the avoid part bites: "never a" fails at the first a
    sim = simulate_domain(d, list(d.subtasks), [right, right], compile("F end & G !a"), 5, 0)
    assert sim.successes == 0 and set(sim.cause) == {"task violated"}


@pytest.mark.parametrize(("kw", "message"), [
    ({"subtasks": [GymSubtask("start", "nowhere")]}, "goal 'nowhere' is not a region"),
    ({"subtasks": [GymSubtask("a", "end")], "place": None}, "needs a place= function"),
    ({"subtasks": [GymSubtask("start", "a", labels=["zzz"])]}, "atom 'zzz'"),
    ({"actions": [5]}, "not actions of the environment"),
    ({"regions": {"start": at(1)}}, "names the start vertex"),
    ({"atoms": ["a", "a"]}, "distinct"),
])
def test_bad_domains_are_refused_with_a_message(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(DomainError, match=message):
        line(**kw)


def test_fingerprint_is_the_same_in_every_process_and_changes_with_the_domain() -> None:
    code = ("import sys; sys.path.insert(0, 'tests/domains'); import test_gym as t; "
            "print(t.line().fingerprint())")
    prints = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={"PYTHONHASHSEED": str(h), "PATH": ""}, check=True,
                             cwd=".").stdout for h in (1, 2)}
    assert len(prints) == 1
    assert line().fingerprint() == prints.pop().strip()
    assert line().fingerprint() != line(subtasks=[GymSubtask("start", "end")]).fingerprint()
    assert line().fingerprint() != line(failure=at(1)).fingerprint()


def test_observation_is_the_flattened_observation_by_default() -> None:
    d = line()
    eps = d.episodes(2, 0)
    eps.reset()
    obs = eps.observe(d.subtasks[0], np.array([1]))
    assert obs.shape == (1, 1) and obs.dtype == np.float32 and obs[0, 0] == 1.0
    state = eps.states[0]
    assert isinstance(state, GymState) and state.info == {"pos": 1}


class Slide(gym.Env[np.ndarray, np.ndarray]):
    """A point on [0, 10] moved by a continuous action in [-1, 1]."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0, 10, (1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.x = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(0, 1))
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x = float(np.clip(self.x + float(np.clip(action[0], -1, 1)), 0, 10))
        return np.array([self.x], dtype=np.float32), 0.0, False, False, {}


def test_continuous_actions_reach_the_environment_and_resets_are_seeded() -> None:
    d = GymDomain(Slide, label=lambda s: {"far"} if s.obs[0] > 5 else set(), atoms=["far"],
                  regions={"far": lambda s: bool(s.obs[0] > 5)},
                  subtasks=[GymSubtask("start", "far")], name="slide")
    assert isinstance(d.action_space(d.subtasks[0]), spaces.Box)
    a, b = d.episodes(3, 7), d.episodes(3, 7)
    a.reset()
    b.reset()
    assert [s.obs[0] for s in a.states if s] == [s.obs[0] for s in b.states if s]
    assert len({float(s.obs[0]) for s in a.states if s}) == 3  # a seed per reset
    for _ in range(6):
        a.step(np.full((3, 1), 1.0, dtype=np.float32), np.ones(3, dtype=bool))
    assert a.reached(d.subtasks[0]).all()
    assert {mask_letter(d.atoms, int(m)) for m in a.letters()} == {frozenset({"far"})}
