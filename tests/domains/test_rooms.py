"""DiRL's rooms: the dynamics against the constants, and a fine-sampled reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from moprl.domains.base import Domain, Episodes, mask_letter
from moprl.domains.rooms import (
    PHI,
    ROOMS9,
    ROOMS16,
    ROOMS16_BLOCKED,
    RoomsDomain,
    clear,
    legal,
    room_subtasks,
)
from moprl.tasks import compile


def move(domain: RoomsDomain, start: tuple[float, float], action: tuple[float, float],
         ) -> tuple[float, float]:
    eps = domain.episodes(1, 0)
    eps.pos[0] = start
    eps.step(np.array([action]), np.ones(1, dtype=bool))
    return float(eps.pos[0, 0]), float(eps.pos[0, 1])


def action_for(dx: float, dy: float) -> tuple[float, float]:
    return math.hypot(dx, dy), math.atan2(dy, dx) / (math.pi / 2)


D16, BLOCKED = RoomsDomain(ROOMS16), RoomsDomain(ROOMS16_BLOCKED)


def test_layouts_have_dirls_doors() -> None:
    assert len(ROOMS16.doors) == 24 and len(ROOMS16_BLOCKED.doors) == 20
    assert len(ROOMS9.doors) == 9 and ROOMS9.door((2, 2), (1, 2))
    assert not ROOMS9.door((1, 1), (2, 1)) and not ROOMS9.door((0, 1), (1, 1))
    for a, b in [((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 3), (2, 3)), ((2, 2), (3, 2))]:
        assert ROOMS16.door(a, b) and not ROOMS16_BLOCKED.door(a, b)


def test_heading_and_speed() -> None:
    assert move(D16, (4, 4), (1, 0)) == pytest.approx((5, 4))        # along s0
    assert move(D16, (4, 4), (1, 1)) == pytest.approx((4, 5))        # heading pi/2: s1
    assert move(D16, (4, 4), (-1, 0)) == pytest.approx((3, 4))       # negative speed
    assert move(D16, (4, 4), (0.5, -1)) == pytest.approx((4, 3.5))
    assert move(D16, (4, 4), (3, 0)) == pytest.approx((5, 4))        # clipped to 1 unit


def test_doors_walls_and_the_grid_edge() -> None:
    assert move(D16, (7.6, 4), (1, 0)) == pytest.approx((8.6, 4))    # into the door passage
    assert move(D16, (9.5, 4), (1, 0)) == pytest.approx((10.5, 4))   # out into room (1, 0)
    assert move(D16, (7.6, 2), (1, 0)) == (7.6, 2)                   # wall beside the door
    assert move(D16, (7.6, 14), (1, 0)) == pytest.approx((8.6, 14))  # (0,1)-(1,1) open
    assert move(BLOCKED, (7.6, 14), (1, 0)) == (7.6, 14)             # ... closed
    assert move(D16, (0.5, 4), (-1, 0)) == (0.5, 4)                  # off the grid
    assert move(D16, (39.5, 4), (1, 0)) == (39.5, 4)
    # the end point is in the passage but the segment crosses the wall beside it
    assert move(D16, (7.8, 5.2), action_for(0.5, -0.3)) == (7.8, 5.2)
    assert move(D16, (7.8, 4.9), action_for(0.5, -0.3)) == pytest.approx((8.3, 4.6))


def test_clear_matches_a_fine_sampled_segment() -> None:
    """A move is allowed iff every point of its segment is in a room or an open door
    passage (checked at 401 points): the reference for the geometry."""
    rng = np.random.default_rng(0)
    for layout in (ROOMS16, ROOMS16_BLOCKED, ROOMS9):
        d = RoomsDomain(layout)
        size = np.array([layout.rows, layout.cols]) * 10.0
        s1 = rng.random((20_000, 2)) * size
        s1 = s1[legal(layout, s1, d.door_table)]
        step = rng.uniform(-1, 1, (s1.shape[0], 2))
        s2 = s1 + step
        ours = legal(layout, s2, d.door_table)
        ours[ours] = clear(s1[ours], s2[ours])
        t = np.linspace(0, 1, 401)
        pts = s1[:, None, :] + t[None, :, None] * step[:, None, :]
        ref = legal(layout, pts.reshape(-1, 2), d.door_table).reshape(pts.shape[:2]).all(axis=1)
        wrong = np.flatnonzero(ours != ref)
        assert wrong.size <= 2e-4 * s1.shape[0], (layout.name, wrong.size, s1[wrong[:3]])
        assert ours.any() and (~ours).any()


def test_episodes_regions_and_letters() -> None:
    d = RoomsDomain(ROOMS16)
    assert isinstance(d, Domain)
    eps = d.episodes(500, 3)
    assert isinstance(eps, Episodes)
    eps.reset()
    assert ((eps.pos >= 3) & (eps.pos <= 5)).all()       # the centre of room (0, 0)
    assert {mask_letter(d.atoms, int(m)) for m in eps.letters()} == {frozenset({"c00"})}
    sub = next(s for s in d.subtasks if s.name == "c00->c20@c10")
    assert sub.labels == {"c20"} and sub.possible == {"c00"}
    eps.pos[:3] = [(24, 4), (14, 4), (4, 14)]
    assert eps.reached(sub)[:3].tolist() == [True, False, False]
    assert eps.inside(sub)[:3].tolist() == [True, False, False]  # middle centre, other room
    eps.pos[0] = (9, 4)  # the passage between (0, 0) and (1, 0)
    assert eps.inside(sub)[0] and eps.letters()[0] == 0
    eps.pos[1:4] = [(12, 1), (16, 1), (24, 4)]  # room (1, 0) before / past its centre; goal
    assert eps.inside(sub)[1:4].all()
    dist = eps.distance(sub)
    # the shaping path passes beside (1, 0)'s centre at (14, 6.5), then the passage
    # (18, 4) -> (20, 4), then the goal centre (24, 4); past the side point along the
    # way it heads for the passage directly
    after_side = math.hypot(4, 2.5) + 2 + 4
    assert dist[1] == pytest.approx(math.hypot(2, 5.5) + after_side)
    assert dist[2] == pytest.approx(math.hypot(2, 3) + 2 + 4)
    assert dist[3] == pytest.approx(0)


def test_generated_subtasks() -> None:
    adjacent = room_subtasks(ROOMS16, longest=1)
    assert len(adjacent) == 48  # both directions of every door
    two = room_subtasks(ROOMS16, longest=2)
    assert len(two) == 48 + sum(len(ROOMS16.neighbours(m)) * (len(ROOMS16.neighbours(m)) - 1)
                                for m in ROOMS16.rooms)
    assert all(s.max_steps == 30 * (len(g.chain) - 1) for s, g in two)


@pytest.mark.parametrize("name", sorted(PHI))
def test_specifications_compile_and_avoid_bites(name: str) -> None:
    d = RoomsDomain(ROOMS16)
    dfa = compile(PHI[name], letters=d.letters)
    assert not dfa.accepts([{"c00"}])
    if name == "phi1":
        assert dfa.accepts([{"c00"}, set(), {"c20"}])
        assert not dfa.accepts([{"c00"}, {"c10"}, {"c20"}])  # the avoid part as written
        assert dfa.accepts([{"c00"}, {"c10"}, {"c02"}])
    if name == "phi5":
        trace = [{"c00"}, {"c02"}, {"c22"}, {"c32"}, {"c31"}, {"c33"}, {"c13"}, {"c03"},
                 {"c01"}]
        assert dfa.accepts(trace)
        assert not dfa.accepts([*trace[:5], {"c33"}, {"c23"}, {"c13"}, {"c03"}, {"c01"}])


def follow(eps: object, sub: object) -> np.ndarray:
    """Full speed toward the shaping path's next waypoint (a scripted policy)."""
    d = eps.waypoint(sub) - eps.pos  # type: ignore[attr-defined]
    theta = np.arctan2(d[:, 1], d[:, 0])
    v = np.minimum(1.0, np.linalg.norm(d, axis=1))
    back = np.abs(theta) > np.pi / 2  # headings are in [-pi/2, pi/2]: reverse instead
    theta = np.where(back, theta - np.sign(theta) * np.pi, theta)
    return np.stack([np.where(back, -v, v), theta / (np.pi / 2)], axis=1)


@pytest.mark.parametrize("layout", [ROOMS16, ROOMS16_BLOCKED, ROOMS9], ids=lambda x: x.name)
def test_every_generated_subtask_is_completed_by_following_its_path(layout: object) -> None:
    """The shaping path of every subtask (one or two doors) leads a scripted policy to
    its goal inside its area within its cap, and the distance falls along the way."""
    from moprl.domains.subtask import SubtaskEpisodes

    d = RoomsDomain(layout)  # type: ignore[arg-type]
    for sub in d.subtasks:
        b = SubtaskEpisodes(d, sub, 20, 0)
        b.reset()
        done = np.zeros(20, dtype=bool)
        reached = np.zeros(20, dtype=bool)
        last = b.eps.distance(sub)
        while not done.all():
            res = b.step(follow(b.eps, sub), ~done)
            now = b.eps.distance(sub)
            assert (now[~done] <= last[~done] + 1e-9).all(), sub.name
            last = now
            reached |= res.reached
            done |= res.done
        assert reached.all(), (sub.name, b.eps.pos[~reached][:2])


def test_atoms_are_unique_for_any_layout_size() -> None:
    """``c{r}{c}`` would name (1, 11) and (11, 1) alike: rows or columns from 10 on
    are written with a separator, the small layouts keep DiRL's names."""
    from moprl.domains.rooms import atom

    assert atom((1, 2)) == "c12" and atom((1, 11)) == "c1_11" and atom((11, 1)) == "c11_1"
    rooms = [(r, c) for r in range(12) for c in range(12)]
    assert len({atom(x) for x in rooms}) == len(rooms)


@pytest.mark.parametrize(("kw", "message"), [
    ({"chains": [[(0, 0), (0, 2)]]}, r"no door joins \(0, 0\) and \(0, 2\)"),
    ({"chains": [[(0, 0), (0, 4)]]}, r"room \(0, 4\) is outside"),
    ({"chains": [[(0, 0)]]}, "at least two rooms"),
    ({"chains": [[(0, 0), (0, 1), (0, 0)]]}, "none twice"),
    ({"chains": [[(0, 0), (0, 1)], [(0, 0), (0, 1)]]}, r"c00->c01 given more than once"),
    ({"chains": ["c00c01"]}, "sequence of \\(row, column\\) rooms"),
    ({"only": "c00->c01"}, "not the string 'c00->c01'"),
    ({"only": ["c00->c99"]}, "no subtask named 'c00->c99'"),
])
def test_bad_rooms_arguments_are_refused(kw: dict[str, object], message: str) -> None:
    from moprl.domains.base import DomainError

    with pytest.raises(DomainError, match=message):
        RoomsDomain(ROOMS16, **kw)  # type: ignore[arg-type]
    assert RoomsDomain(ROOMS16, only=["c00->c01"]).subtasks[0].name == "c00->c01"


def test_map_free_sees_position_and_goal_only() -> None:
    """The map-free variant: 4 numbers (the position from the start room's corner and
    the goal vector, as the default's first four), shaping by the straight distance;
    its own fingerprint, the default's unchanged."""
    plain, free = RoomsDomain(ROOMS16), RoomsDomain(ROOMS16, map_free=True)
    assert plain.fingerprint() == RoomsDomain(ROOMS16, map_free=False).fingerprint()
    assert free.fingerprint() != plain.fingerprint()
    sub = next(s for s in free.subtasks if s.name == "c00->c02@c01")  # two doors
    assert free.observation_space(sub).shape == (4,)
    a, b = plain.episodes(64, 3), free.episodes(64, 3)
    a.reset(sub)
    b.reset(sub)
    idx = np.arange(64)
    seen, full = b.observe(sub, idx), a.observe(sub, idx)
    assert seen.shape == (64, 4) and np.array_equal(seen, full[:, :4])
    goal = np.array([4.0, 24.0])  # the centre of room (0, 2)
    assert np.allclose(b.distance(sub), np.linalg.norm(goal - b.pos, axis=1))
    assert (a.distance(sub) > b.distance(sub) + 1.0).all()  # the way round the walls
