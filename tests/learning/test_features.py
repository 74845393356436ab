"""The policies' features from the cells around the agent equal the whole-crop definition,
bit for bit, on any crop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from moprl.learning.features import crop_features  # noqa: E402
from moprl.world.core import MOVES, CellCode  # noqa: E402


def reference(idx: torch.Tensor, dist: torch.Tensor | None, radius: int, num_codes: int,
              crop: bool, shield: bool) -> torch.Tensor:
    """The features as defined over the whole crop (the implementation before the
    features were computed around the agent; ``OneHotCrop``'s docstring in words)."""
    idx = idx.long().clamp(0, num_codes - 1)
    b, _, w = idx.shape
    feats = [nn.functional.one_hot(idx, num_codes).flatten(1).float()] if crop else []
    agent = (idx == int(CellCode.AGENT)).flatten(1).float().argmax(dim=1)
    if radius > 0:
        r = radius
        padded = nn.functional.pad(idx, (r, r, r, r), value=int(CellCode.WALL))
        offsets = torch.arange(2 * r + 1)
        ys = (agent // w)[:, None, None] + offsets[None, :, None]
        xs = (agent % w)[:, None, None] + offsets[None, None, :]
        window = padded[torch.arange(b)[:, None, None], ys, xs].reshape(b, -1)
        feats.append(nn.functional.one_hot(window, num_codes).flatten(1).float())
    if dist is None:
        return torch.cat(feats, dim=1)

    def cross(x: torch.Tensor) -> torch.Tensor:  # the four neighbours, zero beyond
        p = nn.functional.pad(x, (1, 1, 1, 1))
        return p[:, :-2, 1:-1] + p[:, 2:, 1:-1] + p[:, 1:-1, :-2] + p[:, 1:-1, 2:]

    obstacle = (idx == int(CellCode.OBSTACLE)).float()
    enterable = (idx == int(CellCode.FLOOR)).float()
    free_nbrs = cross(enterable)
    moves_in = torch.where(free_nbrs > 0, obstacle / free_nbrs.clamp(min=1.0), 0.0)
    stays = obstacle * (free_nbrs == 0).float()
    risk = enterable * cross(moves_in) + stays
    if shield:
        vacated = 0.5 * cross(obstacle / (free_nbrs + 1.0))
        risk = risk + obstacle * (1.0 - stays) * vacated.clamp(max=1.0)
    risk = nn.functional.pad(risk.clamp(max=1.0), (1, 1, 1, 1))
    wall = nn.functional.pad((idx == int(CellCode.WALL)).float(), (1, 1, 1, 1))
    outside = nn.functional.pad((idx == int(CellCode.OUTSIDE)).float(), (1, 1, 1, 1),
                                value=1.0)
    rows = torch.arange(b)

    def at(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return dist[rows, y, x] if dist.dim() == 3 else dist[y, x]

    ay, ax = agent // w + 1, agent % w + 1
    here = at(ay, ax)
    out = []
    for dx, dy in MOVES:
        ty, tx = ay + dy, ax + dx
        blocked, leave = wall[rows, ty, tx], outside[rows, ty, tx]
        there = torch.where(blocked > 0, here, at(ty, tx))
        progress = (here - there).clamp(-1.0, 1.0) * (1.0 - leave) - leave
        out.append(torch.stack([risk[rows, ty, tx], progress, blocked, leave], dim=1))
    feats.append(torch.cat(out, dim=1))
    return torch.cat(feats, dim=1)


#: Code mixes of crops: rooms (mostly floor, walls, excluded cells, the goal, labels; 9,
#: beyond every code, stands for a caller's out-of-range value) and crowds of obstacles
#: among floor cells, where a cell's risk sums fractions whose float32 sum depends on
#: their order (1/2 + 1/3 + 1/4 ...).
MIXES = ([0] * 8 + [4] * 5 + [1] * 3 + [7] * 2 + [2, 3, 6, 9], [0] * 5 + [4] * 5 + [1])


@st.composite
def crops(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, bool]:
    n = draw(st.integers(1, 6))
    h, w = draw(st.integers(1, 9)), draw(st.integers(1, 9))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    codes = rng.choice(MIXES[draw(st.integers(0, 1))], size=(n, h, w)).astype(np.uint8)
    for i in range(n):
        if draw(st.integers(0, 9)) > 0:  # a crop without its agent now and then
            y, x = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
            codes[i][codes[i] == int(CellCode.AGENT)] = 0
            codes[i, y, x] = int(CellCode.AGENT)
    per_crop = draw(st.booleans())
    shape = (n, h + 2, w + 2) if per_crop else (h + 2, w + 2)
    # distances with ties, steps of one and far values, as goal distances have
    dist = (rng.integers(0, 12, size=shape) + rng.choice([0.0, 0.0, 0.5, 20.0], size=shape))
    return codes, dist.astype(np.float32), per_crop


@settings(max_examples=300, deadline=None)
@given(crops(), st.integers(0, 3), st.booleans(), st.booleans(), st.booleans(),
       st.sampled_from([8, 7, 5]))
def test_features_equal_the_whole_crop_definition(case: tuple[np.ndarray, np.ndarray, bool],
                                                  radius: int, with_dist: bool, crop: bool,
                                                  shield: bool, num_codes: int) -> None:
    codes, dist, _ = case
    assume(radius > 0 or with_dist or crop)
    got = crop_features(codes, num_codes=num_codes, radius=radius,
                        distance=dist if with_dist else None, crop=crop,
                        shield=shield and with_dist)
    want = reference(torch.as_tensor(codes.astype(np.int64)),
                     torch.as_tensor(dist) if with_dist else None, radius, num_codes, crop,
                     shield and with_dist).numpy()
    assert got.dtype == np.float32 and got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def test_a_risky_neighbourhood_by_hand() -> None:
    """Risk reads cells three steps away: an obstacle two cells right of the agent with
    one free neighbour (hemmed in by walls and another obstacle) enters the cell next to
    the agent for sure; an obstacle on the target with no free neighbour stays there."""
    f, o, a, x = int(CellCode.FLOOR), int(CellCode.OBSTACLE), int(CellCode.AGENT), \
        int(CellCode.WALL)
    codes = np.array([[[x, x, x, x, x],
                       [f, a, f, o, x],
                       [x, x, x, o, x]]], dtype=np.uint8)
    dist = np.zeros((5, 7), dtype=np.float32)
    risk = crop_features(codes, num_codes=8, radius=0, distance=dist)[0, 0::4]
    # up: wall; right (1, 2): floor, its right neighbour an obstacle whose only free
    # neighbour is (1, 2): enters with probability 1; down: wall; left: floor, none near
    assert risk.tolist() == [0.0, 1.0, 0.0, 0.0]
    codes[0, 1, 2] = o  # the target holds an obstacle with no free neighbour: it stays
    risk = crop_features(codes, num_codes=8, radius=0, distance=dist, shield=True)[0, 0::4]
    assert risk[1] == 1.0


@pytest.mark.parametrize("shield", [False, True])
def test_crowded_crops_equal_the_definition_bit_for_bit(shield: bool) -> None:
    """50,000 crowded crops around the agent: a floor cell with three or four obstacle
    neighbours of different free counts has a risk whose float32 sum depends on the
    order of its terms (about one crop in a thousand here), so summing the neighbours in
    any other order than the definition's fails."""
    rng = np.random.default_rng(0)
    codes = rng.choice([0] * 5 + [4] * 5 + [1], size=(50_000, 5, 5)).astype(np.uint8)
    codes[:, 2, 2] = int(CellCode.AGENT)
    dist = rng.integers(0, 6, size=(7, 7)).astype(np.float32)
    got = crop_features(codes, num_codes=8, radius=2, distance=dist, shield=shield)
    want = reference(torch.as_tensor(codes.astype(np.int64)), torch.as_tensor(dist), 2, 8,
                     False, shield).numpy()
    np.testing.assert_array_equal(got, want)
