"""The default learner: its per-action features, the thesis preset, mode choice, quality."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")
import torch

from moprl.errors import MoprlError
from moprl.learning.config import PpoConfig, lr_fraction
from moprl.learning.features import crop_features
from moprl.learning.ppo import (
    ActionScorerPolicy,
    OneHotCrop,
    crop_distances,
    estimate,
    make_policy,
    observation_space,
    policy_actions,
    shield_logits,
    train_policy,
)
from moprl.subtasks import Subtask, builtin_set, generate
from moprl.subtasks.env import THESIS_REWARDS
from moprl.world import CellCode, load_world

WORLD = load_world("four-rooms")
SUBS = {s.name: s for s in generate(WORLD)}


def _features(sub: Subtask, crop: np.ndarray, shield: bool = False) -> np.ndarray:
    ext = OneHotCrop(observation_space(sub), distance=crop_distances(WORLD, sub), crop=False,
                     shield=shield)
    out = ext(torch.as_tensor(crop[None], dtype=torch.float32))[0, -16:]
    return out.reshape(4, 4).numpy()  # per action (up, right, down, left): risk, progress,
    # blocked, leave


def test_action_features_by_hand() -> None:
    sub = SUBS["d3->g"]  # area (7, 7, 8, 8), goal g at (13, 13) = local (6, 6)
    from moprl.subtasks.env import area_static_codes

    crop = area_static_codes(WORLD, sub).copy()
    crop[3, 3] = CellCode.AGENT  # world (10, 10)
    crop[3, 5] = CellCode.OBSTACLE  # two cells right of the agent: 4 free neighbours
    f = _features(sub, crop)
    np.testing.assert_allclose(f[:, 0], [0.0, 0.25, 0.0, 0.0])  # risk: only moving right
    np.testing.assert_allclose(f[:, 1], [-1.0, 1.0, 1.0, -1.0])  # right/down get closer
    np.testing.assert_allclose(f[:, 2:], 0.0)  # no wall, inside the area
    # an obstacle boxed in on the target cell stays there: certain collision
    crop = area_static_codes(WORLD, sub).copy()
    crop[1, 1] = CellCode.AGENT  # world (8, 8), next to the walls
    crop[0, 1] = CellCode.WALL  # (already a wall) up: blocked, no risk
    crop[1, 2] = CellCode.OBSTACLE
    crop[1, 3] = CellCode.OBSTACLE
    crop[2, 2] = CellCode.OBSTACLE
    f = _features(sub, crop)
    assert f[0, 2] == 1.0 and f[0, 0] == 0.0 and f[0, 1] == 0.0
    assert f[1, 0] == 1.0  # right: (9,8) boxed in by walls, obstacles and the agent


def test_shield_risk_of_an_occupied_cell_by_hand() -> None:
    """With the shield, a cell an obstacle holds now is entered by its neighbour with
    half of the neighbour's 1 / (free neighbours + 1): the first one moves away
    (it has two free cells), the second may take its place if it moves second."""
    sub = SUBS["d3->g"]
    from moprl.subtasks.env import area_static_codes

    crop = area_static_codes(WORLD, sub).copy()
    crop[3, 3] = CellCode.AGENT  # world (10, 10)
    crop[3, 4] = CellCode.OBSTACLE  # right of the agent: free (2, 4) and (4, 4)
    crop[3, 5] = CellCode.OBSTACLE  # its neighbour: free (2, 5), (4, 5), (3, 6)
    plain, shielded = _features(sub, crop), _features(sub, crop, shield=True)
    assert plain[1, 0] == 0.0  # the one-step risk misses the second obstacle
    assert shielded[1, 0] == pytest.approx(0.5 * 1 / (3 + 1))
    np.testing.assert_array_equal(np.delete(plain, 1, axis=0), np.delete(shielded, 1, axis=0))
    np.testing.assert_array_equal(plain[:, 1:], shielded[:, 1:])
    # boxed in on the target cell: certain collision either way
    crop[2, 4] = crop[4, 4] = CellCode.OBSTACLE
    assert _features(sub, crop, shield=True)[1, 0] == 1.0


def test_shield_logits_by_hand() -> None:
    # (risk, progress, blocked, leave) per move
    feats = torch.tensor([[[0.25, 1, 0, 0], [0.0, -1, 0, 0], [0.0, -1, 0, 0], [0.5, 1, 0, 0]],
                          [[0.0, -1, 0, 1], [0.5, 1, 0, 0], [0.25, 1, 0, 0], [0.5, 0, 1, 0]],
                          [[0.0, -1, 0, 1], [0.0, -1, 0, 1], [0.0, -1, 0, 1], [0.0, -1, 0, 1]]])
    mask = shield_logits(feats)
    assert (mask[0] < 0).tolist() == [True, False, False, True]
    # a move that leaves fails for sure: masked, and the least risk is 0.25
    assert (mask[1] < 0).tolist() == [True, True, False, True]
    assert (mask[2] == 0).all()  # every move leaves: none is masked


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_obstacles=st.integers(1, 6))
def test_the_shield_never_takes_a_riskier_move(seed: int, n_obstacles: int) -> None:
    """Greedy and sampled, a shielded policy whose risk weight favours risk takes only
    the least risky moves (leaving the area counts as certain failure); unshielded, it
    does not."""
    sub = SUBS["d3->g"]
    from moprl.subtasks.env import area_static_codes

    rng = np.random.default_rng(seed)
    static = area_static_codes(WORLD, sub)
    free = np.argwhere(static == CellCode.FLOOR)
    crops = []
    for _ in range(64):
        crop = static.copy()
        cells = free[rng.choice(len(free), n_obstacles + 1, replace=False)]
        crop[tuple(cells[0])] = CellCode.AGENT
        for c in cells[1:]:
            crop[tuple(c)] = CellCode.OBSTACLE
        crops.append(crop)
    obs = np.stack(crops)
    torch.manual_seed(seed % 1000)
    taken = {}
    for shield in (False, True):
        policy = make_policy(WORLD, sub, replace(PpoConfig(), shield=shield))
        with torch.no_grad():
            policy.action_net.score.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))  # seeks risk
        f = _features_batch(sub, obs, shield=True)
        fail = np.maximum(f[..., 0], f[..., 3])  # leaving the area fails for sure
        least = fail.min(axis=1)
        for deterministic in (True, False):
            a = policy_actions(policy, obs, deterministic)
            taken[shield, deterministic] = fail[np.arange(len(a)), a] <= least + 1e-6
    assert taken[True, True].all() and taken[True, False].all()
    assert not taken[False, True].all()  # the test can tell


@pytest.mark.parametrize("shield", [False, True])
def test_policy_actions_are_sb3s_distribution_draws(shield: bool) -> None:
    """``policy_actions`` takes the actions SB3's ``get_distribution().get_actions()``
    takes, sampled and greedy, and leaves torch's random stream where SB3 leaves it
    (the controller's later draws depend on it); the thesis policy (no action head)
    too."""
    sub = SUBS["d3->g"]
    rng = np.random.default_rng(4)
    from moprl.subtasks.env import area_static_codes

    crops = np.repeat(area_static_codes(WORLD, sub)[None], 400, axis=0)
    free = np.argwhere(crops[0] == int(CellCode.FLOOR))
    for crop in crops:
        cells = free[rng.choice(len(free), 6, replace=False)]
        crop[tuple(cells[0])] = CellCode.AGENT
        for c in cells[1:]:
            crop[tuple(c)] = CellCode.OBSTACLE
    for config in (replace(PpoConfig(), shield=shield), PpoConfig.preset("thesis")):
        torch.manual_seed(7)
        policy = make_policy(WORLD, sub, config)
        with torch.no_grad():  # logits far from uniform, some masked with the shield
            for p in policy.parameters():
                p.add_(torch.randn_like(p))
        for deterministic in (False, True):
            torch.manual_seed(11)
            with torch.no_grad():
                want = policy.get_distribution(torch.as_tensor(crops, dtype=torch.float32)
                                               ).get_actions(deterministic=deterministic)
            after = torch.rand(3)
            torch.manual_seed(11)
            got = policy_actions(policy, crops, deterministic)
            assert np.array_equal(got, want.numpy())
            assert torch.equal(torch.rand(3), after)
            assert len(set(got.tolist())) > 1


def _features_batch(sub: Subtask, crops: np.ndarray, shield: bool) -> np.ndarray:
    ext = OneHotCrop(observation_space(sub), distance=crop_distances(WORLD, sub), crop=False,
                     shield=shield)
    out = ext(torch.as_tensor(crops, dtype=torch.float32))[:, -16:]
    return out.reshape(-1, 4, 4).numpy()


def test_window_features_by_hand() -> None:
    """The one-hot window around the agent, cell by cell, walls beyond the crop."""
    rng = np.random.default_rng(3)
    idx = rng.choice([0, 1, 2, 3, 4, 6, 7], (5, 6, 7))  # every code but the agent's
    agents = [(0, 0), (5, 6), (2, 3), (0, 6), (4, 1)]  # corners, edges, inside
    for b, (y, x) in enumerate(agents):
        idx[b, y, x] = int(CellCode.AGENT)
    got = crop_features(idx, num_codes=8, radius=2).reshape(5, 5, 5, 8).argmax(-1)
    for b, (y, x) in enumerate(agents):
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                yy, xx = y + dy, x + dx
                want = int(idx[b, yy, xx]) if 0 <= yy < 6 and 0 <= xx < 7 \
                    else int(CellCode.WALL)
                assert int(got[b, dy + 2, dx + 2]) == want, (b, dy, dx)


def test_action_features_leave_the_area() -> None:
    sub = SUBS["d3->g"]
    from moprl.subtasks.env import area_static_codes

    crop = area_static_codes(WORLD, sub).copy()
    crop[0, 3] = CellCode.AGENT  # on door d3 (10, 7) at the area's top edge
    f = _features(sub, crop)
    assert f[0, 3] == 1.0 and f[0, 1] == -1.0  # up leaves the area
    assert f[2, 1] == 1.0  # down goes towards g


def test_default_and_thesis_presets() -> None:
    sub = SUBS["d3->d4"]
    thesis = PpoConfig.preset("thesis")
    assert thesis.rewards == THESIS_REWARDS and not thesis.action_features
    assert not thesis.pick_mode and thesis.crop_features
    default = PpoConfig()
    assert default.rewards.shaping > 0 and default.action_features
    assert isinstance(make_policy(WORLD, sub, default), ActionScorerPolicy)
    assert not isinstance(make_policy(WORLD, sub, thesis), ActionScorerPolicy)
    # manifests written before these settings existed read back as the thesis setup
    old = {k: v for k, v in default.to_json().items()
           if k not in ("action_features", "crop_features", "pick_mode", "learner", "codes",
                        "lr_schedule", "shield")}
    old["rewards"] = {"goal": 1.0, "collision": -1.0, "leave": -1.0, "step": -0.03}
    back = PpoConfig.from_json(old)
    assert not back.action_features and back.crop_features and not back.pick_mode
    assert not back.shield
    assert back.learner == "sb3" and back.codes == 7 and back.lr_schedule == "constant"
    assert default.lr_schedule == "linear" and thesis.lr_schedule == "constant"
    with pytest.raises(MoprlError, match="lr_schedule"):
        PpoConfig.from_json({**default.to_json(), "lr_schedule": "cosine"})
    assert default.learner == "numpy" and thesis.learner == "sb3"
    assert PpoConfig.from_json(default.to_json()) == default


def test_linear_step_size_in_both_learners(monkeypatch: pytest.MonkeyPatch) -> None:
    """The step size of each update: 1, 1 - 1/R, ..., 1/R of the setting over R
    rollouts with the linear schedule, in the SB3 learner as in the batched one."""
    from moprl.learning import ppo

    cfg = PpoConfig(learner="sb3")
    assert [lr_fraction(cfg, r, 5) for r in range(5)] == pytest.approx([1.0, 0.8, 0.6, 0.4, 0.2])
    assert lr_fraction(replace(cfg, lr_schedule="constant"), 4, 5) == 1.0
    seen: list[float] = []
    original = ppo.PPO.train

    def train(self: ppo.PPO) -> None:
        seen.append(self.lr_schedule(self._current_progress_remaining))
        original(self)

    monkeypatch.setattr(ppo.PPO, "train", train)
    train_policy(WORLD, SUBS["d3->d4"], 1200, 0, cfg)  # 5 rollouts of 256 steps
    assert seen == pytest.approx([cfg.learning_rate * f for f in (1.0, 0.8, 0.6, 0.4, 0.2)])


def test_thesis_preset_still_trains() -> None:
    sub = SUBS["d3->d4"]
    cfg = PpoConfig.preset("thesis")
    trained = train_policy(WORLD, sub, 5000, seed=1, config=cfg)
    untrained = train_policy(WORLD, sub, 0, seed=1, config=cfg)
    p_trained = estimate(trained, WORLD, sub, 300, seed=2).success
    p_untrained = estimate(untrained, WORLD, sub, 300, seed=2).success
    assert p_trained > p_untrained + 0.3, (p_trained, p_untrained)


def test_weights_round_trip_through_make_policy() -> None:
    sub = SUBS["d3->g"]
    trained = train_policy(WORLD, sub, 512, seed=3)
    fresh = make_policy(WORLD, sub, PpoConfig())
    fresh.load_state_dict({k: v.clone() for k, v in trained.state_dict().items()})
    a = estimate(trained, WORLD, sub, 100, seed=4, deterministic=True)
    b = estimate(fresh, WORLD, sub, 100, seed=4, deterministic=True)
    assert a == b


@pytest.mark.slow
@pytest.mark.timeout(1500)
@pytest.mark.parametrize("name", ["p->d3", "d3->g"])
def test_default_learner_quality(name: str) -> None:
    """At the thesis's 5,000 steps the default learner comes close to the exact
    optimum (1.00 within 100 steps) on three seeds; the thesis's setup does not."""
    from moprl.learning.ppo import pick_mode

    sub = SUBS[name]
    for seed in (0, 1, 2):
        policy = train_policy(WORLD, sub, 5000, seed=seed)
        greedy = pick_mode(policy, WORLD, sub, 300, seed + 100)
        st = estimate(policy, WORLD, sub, 600, seed + 200, deterministic=greedy)
        assert st.success >= 0.9, (name, seed, st.success)


def test_settings_resolve_preset_file_overrides(tmp_path: Path) -> None:
    """Preset, then file, then overrides, each checked (the message names them)."""
    from moprl.errors import MoprlError
    from moprl.learning.config import PpoConfig

    f = tmp_path / "ppo.toml"
    f.write_text("n_epochs = 4\n[rewards]\nstep = -0.02\n")
    cfg = PpoConfig.resolve("thesis", f, {"n_envs": 8})
    assert (cfg.n_epochs, cfg.rewards.step, cfg.n_envs, cfg.learner) == (4, -0.02, 8, "sb3")
    assert PpoConfig.resolve() == PpoConfig()
    with pytest.raises(MoprlError, match="--learner: learner must be"):
        PpoConfig.resolve("default", None, {"learner": "nope"}, "--learner")


def test_the_shield_is_on_by_default_unless_the_settings_say_otherwise(
        tmp_path: Path) -> None:
    assert PpoConfig().shield and PpoConfig.resolve().shield  # on since 0.2
    assert not PpoConfig.resolve(overrides={"shield": False}).shield
    assert PpoConfig.resolve(overrides={"target": 0.99}).shield
    # turning the action features off takes the shield with it (nothing to mask by)
    off = PpoConfig.resolve(overrides={"action_features": False, "crop_features": True,
                                       "learner": "sb3"})
    assert not off.action_features and not off.shield
    assert not PpoConfig.resolve(overrides={"target": 0.99, "shield": False}).shield
    assert PpoConfig.resolve(overrides={"shield": True}).shield
    f = tmp_path / "ppo.toml"
    f.write_text("target = 0.995\n")
    assert PpoConfig.resolve(file=f).shield  # a target in the file: on too
    f.write_text("target = 0.995\nshield = false\n")
    assert not PpoConfig.resolve(file=f).shield
    assert not PpoConfig.resolve(file=f, overrides={"target": 0.99}).shield
    # the thesis preset has no risk to shield: not turned on, refused when asked for
    assert not PpoConfig.resolve("thesis", overrides={"target": 0.99}).shield
    with pytest.raises(MoprlError, match="shield needs action_features"):
        PpoConfig.resolve("thesis", overrides={"shield": True}, where="--shield")
    assert not PpoConfig.preset("thesis").shield
    # the manifest: always written; a run written before 0.2 (no setting) has it off
    assert PpoConfig().to_json()["shield"] is True
    assert PpoConfig(shield=False).to_json()["shield"] is False
    on = PpoConfig.resolve(overrides={"target": 0.99})
    assert on.to_json()["shield"] is True and PpoConfig.from_json(on.to_json()) == on
    legacy = {k: v for k, v in on.to_json().items() if k != "shield"}
    assert not PpoConfig.from_json(legacy).shield


def test_training_leaves_no_folder_in_the_temporary_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # SB3's own logger makes an empty SB3-<date> folder per learn() call
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    trained = train_policy(WORLD, SUBS["d3->d4"], 512, seed=5)
    assert list(tmp_path.iterdir()) == []
    again = train_policy(WORLD, SUBS["d3->d4"], 512, seed=5)  # and the numbers stay
    for (k, a), b in zip(trained.state_dict().items(), again.state_dict().values(),
                         strict=True):
        assert torch.equal(a, b), k


def _sb3_models() -> list[tuple[str, Any]]:
    """Every SB3 model moprl trains, built at 0 steps: (name, its policy's optimizer)."""
    from moprl.baselines.product import train_product_policy
    from moprl.learning import domain
    from moprl.learning.ppo import train_policy
    from moprl.tasks import compile
    from tests.domains.test_examples import example

    world = load_world("four-rooms")
    sub = builtin_set("four-rooms/small", world)[0]
    corridor = example("corridor").Corridor()
    dsub = corridor.subtasks[0]
    out = [("subtask", train_policy(world, sub, 0, 0).optimizer),
           ("product", train_product_policy(world, compile("F g", letters=world.letters),
                                            0, 0, "spectrl").optimizer),
           ("domain", domain.train_policy(corridor, dsub, 0, 0, PpoConfig()).optimizer)]
    return out


def test_every_sb3_learner_steps_adam_by_the_fused_kernel() -> None:
    """SB3's default Adam takes sqrt through MKL's vector math, whose rounding differs
    by CPU (docs/numerics.md): every SB3 model moprl trains uses the fused kernel, with
    SB3's PPO epsilon."""
    from moprl.learning.ppo import SB3_ADAM

    assert SB3_ADAM == {"eps": 1e-5, "fused": True}
    for name, optim in _sb3_models():
        assert isinstance(optim, torch.optim.Adam), name
        assert optim.defaults["fused"] is True and optim.defaults["eps"] == 1e-5, name
