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
    # the newcomer's mistakes, each named at construction
    ({"atoms": "end"}, "not the string 'end'"),
    ({"label": lambda s: "end" if s.info["pos"] == 7 else ""}, r"label\(state\) is the string"),
    ({"label": 3}, "label must be a function"),
    ({"observe": "flat"}, "observe must be a function"),
    ({"regions": {}}, "regions is empty"),
    ({"regions": {"a": at(3), "end": "cell 7"}}, "region 'end' must be a function"),
    ({"regions": {"a": lambda s: np.array([True, False]), "end": at(7)}},
     "region 'a' answered ndarray"),
    ({"subtasks": []}, "non-empty list of GymSubtask"),
    ({"subtasks": GymSubtask("start", "a")}, "non-empty list of GymSubtask"),
    ({"subtasks": [GymSubtask("start", "a"), GymSubtask("start", "a")]},
     r"two subtasks are named 'start->a'.*GymSubtask\(name=\.\.\.\)"),
    ({"subtasks": [GymSubtask("start", "a", labels="a")]}, "labels is the string 'a'"),
    ({"observe": lambda s: np.array([np.nan])}, "NaN or infinite"),
    ({"actions": "01"}, "list of environment actions"),
    ({"areas": ["nowhere"]}, "are not regions"),
])
def test_bad_domains_are_refused_with_a_message(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(DomainError, match=message):
        line(**kw)


def test_make_env_must_make_an_environment() -> None:
    with pytest.raises(DomainError, match="make_env must be a function"):
        GymDomain(Line(), label=lambda s: set(), atoms=["a"], regions={"a": at(3)})  # type: ignore[arg-type]
    with pytest.raises(DomainError, match=r"make_env\(\) returned NoneType"):
        GymDomain(lambda: None, label=lambda s: set(), atoms=["a"],  # type: ignore[arg-type, return-value]
                  regions={"a": at(3)})


def test_an_observation_that_changes_shape_is_named() -> None:
    d = line(observe=lambda s: np.zeros(1 if s.info["pos"] == 1 else 2, dtype=np.float32))
    eps = d.episodes(1, 0)
    eps.reset()
    eps.step(np.array([1]), np.array([True]))  # pos 2: a two-element observation
    with pytest.raises(DomainError, match=r"shape \(2,\), at the first reset \(1,\)"):
        eps.observe(d.subtasks[0], np.array([0]))


def test_area_only_regions_are_left_out_of_generated_subtasks() -> None:
    d = line(subtasks=None, areas=["pit"])
    names = {s.name for s in d.subtasks}
    assert names == {"start->a", "start->end", "a->end", "end->a"}
    assert not any("pit" in n for n in names)
    # still usable as an operation area of a listed subtask
    d2 = line(subtasks=[GymSubtask("start", "a", area="pit")], areas=["pit"])
    assert d2.subtasks[0].area == "pit"


class Shifted(Line):
    """``Line`` with ``Discrete(3, start=1)``: actions 1 left, 2 right, 3 stay."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Discrete(3, start=1)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        assert self.action_space.contains(action), action
        return super().step(int(action) - 1)


def test_a_discrete_space_that_does_not_start_at_zero_is_mapped() -> None:
    d = GymDomain(Shifted, label=lambda s: set(), atoms=["a"], regions={"a": at(3)})
    space = d.action_space(d.subtasks[0])
    assert isinstance(space, spaces.Discrete) and space.n == 3 and int(space.start) == 0
    assert d.env_actions(np.array([0, 1, 2])).tolist() == [1, 2, 3]
    eps = d.episodes(1, 0)
    eps.reset()
    eps.step(np.array([1]), np.array([True]))  # policy action 1 = env action 2 = right
    assert eps.states[0] is not None and eps.states[0].info["pos"] == 2


class Keyed(gym.Env[dict[str, Any], int]):
    """``Line`` with a Dict observation: the cell and whether cell 3 was visited."""

    def __init__(self) -> None:
        self.observation_space = spaces.Dict({"pos": spaces.Discrete(8),
                                              "seen": spaces.MultiBinary(1)})
        self.action_space = spaces.Discrete(3)
        self.line = Line()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.line.reset(seed=seed)
        return {"pos": int(obs[0]), "seen": np.array([0], dtype=np.int8)}, info

    def step(self, action: int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.line.step(action)
        return ({"pos": int(obs[0]), "seen": np.array([int(obs[0] >= 3)], dtype=np.int8)},
                r, term, trunc, info)


def test_a_dict_observation_is_flattened_by_default() -> None:
    d = GymDomain(Keyed, label=lambda s: set(), atoms=["a"], regions={"a": at(3)})
    eps = d.episodes(1, 0)
    eps.reset()
    obs = eps.observe(d.subtasks[0], np.array([0]))
    # Discrete(8) one-hot (cell 1), then the MultiBinary bit
    assert obs.shape == (1, 9) and obs[0].tolist() == [0, 1, 0, 0, 0, 0, 0, 0, 0]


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
