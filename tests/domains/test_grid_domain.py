"""The grid as a domain: the interface gives the grid's own numbers."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from moprl.control.controller import simulate, simulate_domain
from moprl.domains.base import Domain, Episodes, LetterColumns, letter_mask
from moprl.domains.grid import GridDomain
from moprl.domains.subtask import SubtaskEpisodes
from moprl.planning.hlm import hlm_from_domain, hlm_from_world
from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskBatch
from moprl.tasks import compile
from moprl.world import load_world

WORLD = load_world("four-rooms")
SUBS = generate(WORLD)
BY_NAME = {s.name: s for s in SUBS}


def random_policy(seed: int) -> object:
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray, deterministic: bool) -> np.ndarray:
        return rng.integers(0, 4, len(obs))

    return act


def test_grid_domain_satisfies_the_protocols() -> None:
    d = GridDomain(WORLD, SUBS)
    assert isinstance(d, Domain)
    assert isinstance(d.episodes(3, 0), Episodes)
    assert d.start == WORLD.cell_name(WORLD.start)
    assert [s.name for s in d.subtasks] == [s.name for s in SUBS]
    # the letter codes decode to the cells' letters (a world may have any number of
    # atoms, more than a 64-bit mask holds)
    eps = d.episodes(5, 0)
    eps.reset()
    (letter,) = {eps.letter_of(int(m)) for m in eps.letters()}
    assert letter == WORLD.letter(WORLD.start)


def test_domain_model_of_a_grid_is_the_grid_model() -> None:
    """hlm_from_domain over the grid domain = hlm_from_world: same vertices, letters."""
    stats = {s.name: (0.5 + 0.01 * i, 3.0 + i) for i, s in enumerate(SUBS)}
    a = hlm_from_world(WORLD, SUBS, stats)
    b = hlm_from_domain(GridDomain(WORLD, SUBS), stats)
    assert a.start == b.start and a.start_letter == b.start_letter
    strip = [(e.name, e.source, e.target, e.completion, e.before, e.possible, e.success, e.cost)
             for e in a.edges]
    assert strip == [(e.name, e.source, e.target, e.completion, e.before, e.possible,
                      e.success, e.cost) for e in b.edges]


@given(st.integers(0, 2**31 - 1), st.sampled_from(["F g", "F p & G !r3", "F (g & F p)"]))
def test_controller_over_the_interface_equals_the_grid_controller(seed: int, task: str) -> None:
    path = [BY_NAME["start->d2"], BY_NAME["d2->d4"], BY_NAME["d4->g"]]
    dfa = compile(task, letters=WORLD.letters)
    a = simulate(WORLD, path, [random_policy(seed)] * 3, dfa, 40, seed, max_steps=60,
                 subtask_caps=[20, 20, 20])
    d = GridDomain(WORLD, path)
    b = simulate_domain(d, list(d.subtasks), [random_policy(seed)] * 3, dfa, 40, seed,
                        max_steps=60, subtask_caps=[20, 20, 20])
    assert a.cause == b.cause
    assert np.array_equal(a.steps, b.steps) and np.array_equal(a.stage, b.stage)
    assert np.array_equal(a.success, b.success)


@given(st.integers(0, 2**31 - 1), st.sampled_from(sorted(BY_NAME)))
def test_generic_subtask_rules_equal_the_grid_batch(seed: int, name: str) -> None:
    """SubtaskEpisodes over the grid domain steps like SubtaskBatch: same goals,
    collisions, leaving, truncation and rewards for the same actions."""
    sub = BY_NAME[name]
    d = GridDomain(WORLD, [sub])
    grid = SubtaskBatch(WORLD, sub, 16, seed=seed, max_steps=12)
    generic = SubtaskEpisodes(d, d.subtasks[0], 16, seed, max_steps=12)
    grid.reset()
    generic.reset()
    rng = np.random.default_rng(seed)
    events = 0
    for _ in range(40):
        actions = rng.integers(0, 4, 16)
        a, b = grid.step(actions), generic.step(actions)
        for field in ("reward", "reached", "collided", "left", "truncated"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert np.array_equal(grid.observe(), generic.observe())
        events += int(a.done.sum())
        grid.reset(a.done)
        generic.reset(b.done)
    assert events > 0


def test_letter_columns_map_masks_to_the_dfa() -> None:
    d = GridDomain(WORLD, SUBS)
    dfa = compile("F (g & F p)", letters=WORLD.letters)
    cols = LetterColumns(d.atoms, dfa.column)
    masks = np.array([letter_mask(d.atoms, lt) for lt in WORLD.letters], dtype=np.uint64)
    want = [dfa.column(lt) for lt in WORLD.letters]
    assert cols(masks).tolist() == want
    assert cols(masks[::-1]).tolist() == want[::-1]


def test_the_exact_optimum_exists_only_for_the_grid() -> None:
    import pytest

    from moprl.domains.base import DomainError
    from moprl.domains.grid import domain_optimum
    from moprl.subtasks.optimal import optimum

    d = GridDomain(WORLD, [BY_NAME["start->d1"]], caps={"start->d1": 40})
    got = domain_optimum(d, d.subtasks[0])
    want = optimum(WORLD, BY_NAME["start->d1"], 40)
    assert (got.success, got.cost) == (want.success, want.cost)

    class Sampled:
        name = "sampled"

    with pytest.raises(DomainError, match="known finite model"):
        domain_optimum(Sampled(), d.subtasks[0])
