"""The batched learner: same features and network as the SB3 learner, exported as
its policy, deterministic, independent of its batch mates, and as good."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")

import torch

from moprl.learning.batched import (
    _Adam,
    _Stacked,
    batched_features,
    estimate_stacked,
    padded_distances,
    train_batched,
    train_stacked,
)
from moprl.learning.config import PpoConfig
from moprl.learning.ppo import (
    OneHotCrop,
    estimate,
    extractor_kwargs,
    observation_space,
    pick_mode,
    train_policy,
)
from moprl.learning.train import train_run
from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskBatch
from moprl.world import load_world

WORLD = load_world("four-rooms")
SUBS = {s.name: s for s in generate(WORLD)}
CFG = PpoConfig(learner="batched")


def _states(name: str, n: int = 48, steps: int = 6) -> torch.Tensor:
    batch = SubtaskBatch(WORLD, SUBS[name], n, seed=2)
    batch.reset()
    rng = np.random.default_rng(1)
    for _ in range(steps):
        res = batch.step(rng.integers(0, 4, n))
        batch.reset(indices=res.done)
    return torch.as_tensor(batch.observe())


@pytest.mark.parametrize("shield", [False, True])
@pytest.mark.parametrize("name", ["start->d2", "d1->p", "d3->g", "g->d4"])
def test_features_equal_the_sb3_extractor(name: str, shield: bool) -> None:
    """Exactly OneHotCrop's output, excluded cells and obstacles included."""
    obs = _states(name)
    sub = SUBS[name]
    cfg = replace(CFG, shield=shield)
    ref = OneHotCrop(observation_space(sub), **extractor_kwargs(WORLD, sub, cfg))(obs.float())
    dist = padded_distances(WORLD, sub).expand(obs.shape[0], -1, -1)
    got = batched_features(obs, dist, cfg.window, cfg.codes, shield)
    assert torch.equal(ref, got)
    assert got[:, -16:].abs().sum() > 0  # the per-action features are not all zero


@pytest.mark.parametrize("shield", [False, True])
def test_exported_policy_acts_as_the_stacked_model(shield: bool) -> None:
    """Each exported SB3 policy computes its slice's logits and values (with the
    shield: its mask too)."""
    names = ["start->d1", "d1->p", "d3->g"]
    cfg = replace(CFG, shield=shield)
    policies = train_batched(WORLD, [SUBS[n] for n in names], 256, [5, 6, 7], cfg)
    model = _Stacked(3, 216, cfg.net_arch, [5, 6, 7], shield)
    # rebuild the stack from the exports and compare both ways on real states
    for i, (n, pol) in enumerate(zip(names, policies, strict=True)):
        obs = _states(n)
        sd = pol.state_dict()
        with torch.no_grad():
            for j in range(2):
                model.pi_w[j][i] = sd[f"mlp_extractor.inner.policy_net.{2 * j}.weight"].T
                model.pi_b[j][i, 0] = sd[f"mlp_extractor.inner.policy_net.{2 * j}.bias"]
                model.vf_w[j][i] = sd[f"mlp_extractor.inner.value_net.{2 * j}.weight"].T
                model.vf_b[j][i, 0] = sd[f"mlp_extractor.inner.value_net.{2 * j}.bias"]
            model.act_w[i] = sd["action_net.linear.weight"].T
            model.act_b[i, 0] = sd["action_net.linear.bias"]
            model.score[i] = sd["action_net.score"]
            model.val_w[i] = sd["value_net.weight"].T
            model.val_b[i, 0] = sd["value_net.bias"]
            feats = batched_features(obs, padded_distances(WORLD, SUBS[n]).expand(
                obs.shape[0], -1, -1), cfg.window, cfg.codes, shield)
            x = torch.zeros(3, obs.shape[0], feats.shape[1])
            x[i] = feats
            logits, values = model(x)
            dist = pol.get_distribution(obs.float())
            ref_logits = dist.distribution.logits
            ref_values = pol.predict_values(obs.float())[:, 0]
        assert torch.allclose(torch.log_softmax(logits[i], -1), ref_logits, atol=1e-5)
        assert bool((ref_logits < -1000).any()) == shield  # some moves masked
        assert torch.allclose(values[i], ref_values, atol=1e-5)
        assert float(sd["action_net.score"].abs().sum()) > 0  # it was trained


def test_adam_is_torch_adam() -> None:
    """The fused Adam takes the steps ``torch.optim.Adam`` takes."""
    gen = torch.Generator().manual_seed(0)
    start = [torch.randn(3, 5, 4, generator=gen), torch.randn(3, 1, 4, generator=gen)]
    ours = [torch.nn.Parameter(t.clone()) for t in start]
    ref = [torch.nn.Parameter(t.clone()) for t in start]
    opt, ref_opt = _Adam(ours, lr=2e-3, eps=1e-5), torch.optim.Adam(ref, lr=2e-3, eps=1e-5)
    for step in range(30):
        grads = [torch.randn(t.shape, generator=gen) * (step + 1) for t in start]
        for p, q, g in zip(ours, ref, grads, strict=True):
            p.grad, q.grad = g.clone(), g.clone()
        opt.step()
        ref_opt.step()
    for p, q, t in zip(ours, ref, start, strict=True):
        assert not torch.equal(p, t)
        assert torch.allclose(p, q, rtol=1e-6, atol=1e-7)


def test_stacked_estimate_is_the_policy_estimate() -> None:
    """Greedy estimation of the whole stack at once gives what ``estimate`` gives
    each exported policy with the same seed (the same episodes and actions); sampled
    estimation is the same in distribution."""
    names = ["start->d1", "d1->p", "d3->g"]
    subs = [SUBS[n] for n in names]
    model = train_stacked(WORLD, subs, 2048, [5, 6, 7], CFG)
    policies = train_batched(WORLD, subs, 2048, [5, 6, 7], CFG)
    greedy = estimate_stacked(model, WORLD, subs, 200, [11, 12, 13], [True] * 3, CFG)
    sampled = estimate_stacked(model, WORLD, subs, 400, [11, 12, 13], [False] * 3, CFG)
    for i, (sub, pol) in enumerate(zip(subs, policies, strict=True)):
        ref = estimate(pol, WORLD, sub, 200, 11 + i, deterministic=True)
        assert greedy[i].successes == ref.successes and greedy[i].cost == ref.cost
        assert greedy[i].deterministic and not sampled[i].deterministic
        ref = estimate(pol, WORLD, sub, 400, 11 + i, deterministic=False)
        assert abs(sampled[i].success - ref.success) < 0.08
        assert sampled[i].episodes == 400 and sampled[i].max_steps == CFG.max_steps
    assert {round(st.success, 2) for st in greedy} != {0.0}  # they learned something
    # a part of the stack estimated alone: each policy's numbers as with all of them
    for which in ([2], [0, 2], [1]):
        part = estimate_stacked(model, WORLD, [subs[i] for i in which], 200,
                                [11 + i for i in which], [True] * len(which), CFG,
                                slices=which)
        assert part == [greedy[i] for i in which]
        part = estimate_stacked(model, WORLD, [subs[i] for i in which], 400,
                                [11 + i for i in which], [False] * len(which), CFG,
                                slices=which)
        assert part == [sampled[i] for i in which]


def test_deterministic_and_independent_of_batch_mates() -> None:
    """The same seeds give the same weights; a policy trained next to other
    subtasks is the one trained next to different ones (one seed per slice)."""
    a, b, c = (SUBS[n] for n in ("d1->p", "d3->g", "g->d4"))
    first = train_batched(WORLD, [a, b, c], 512, [1, 2, 3], CFG)
    again = train_batched(WORLD, [a, b, c], 512, [1, 2, 3], CFG)
    other = train_batched(WORLD, [SUBS["p->d3"], b, c], 512, [9, 2, 3], CFG)
    for x, y in zip(first, again, strict=True):
        assert all(torch.equal(v, y.state_dict()[k]) for k, v in x.state_dict().items())
    for x, y in zip(first[1:], other[1:], strict=True):
        assert all(torch.equal(v, y.state_dict()[k]) for k, v in x.state_dict().items())
    assert not torch.equal(first[0].state_dict()["action_net.score"],
                           other[0].state_dict()["action_net.score"])


def test_train_run_batched_same_for_any_workers_and_resumes(tmp_path: Path) -> None:
    subs = [SUBS[n] for n in ("start->d1", "d1->p", "d3->g")]
    cfg = replace(CFG, group=2)  # two groups: {start->d1, d1->p}, {d3->g}
    one = train_run(WORLD, subs, tmp_path / "one", 256, 30, workers=1, seed=4, config=cfg)
    two = train_run(WORLD, subs, tmp_path / "two", 256, 30, workers=2, seed=4, config=cfg)
    assert {k: v.to_json() for k, v in one.statistics.items()} == \
        {k: v.to_json() for k, v in two.statistics.items()}
    again = train_run(WORLD, subs, tmp_path / "one", 256, 30, workers=1, seed=4, config=cfg)
    assert again.trained == [] and sorted(again.skipped) == sorted(s.name for s in subs)


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_batched_matches_the_sb3_learner() -> None:
    """On r2's and r4's subtasks at the thesis's 5,000 steps, seeds 0-2: every
    batched policy reaches 0.9, and its mean is within 0.03 of the SB3 learner's."""
    names = ["p->d3", "d3->p", "d3->g", "g->d4"]
    batched, sb3 = [], []
    for seed in (0, 1, 2):
        seeds = [100 * seed + i for i in range(len(names))]
        pols = train_batched(WORLD, [SUBS[n] for n in names], 5000, seeds, CFG)
        for n, pol, sd in zip(names, pols, seeds, strict=True):
            greedy = pick_mode(pol, WORLD, SUBS[n], 300, sd + 2)
            st = estimate(pol, WORLD, SUBS[n], 600, sd + 1, deterministic=greedy)
            assert st.success >= 0.9, (n, seed, st.success)
            batched.append(st.success)
            ref = train_policy(WORLD, SUBS[n], 5000, sd, PpoConfig())
            greedy = pick_mode(ref, WORLD, SUBS[n], 300, sd + 2)
            sb3.append(estimate(ref, WORLD, SUBS[n], 600, sd + 1,
                                deterministic=greedy).success)
    assert np.mean(batched) >= np.mean(sb3) - 0.03, (np.mean(batched), np.mean(sb3))


@settings(max_examples=50, deadline=None)
@given(t=st.integers(1, 12), n=st.integers(1, 5), seed=st.integers(0, 2**32 - 1),
       gamma=st.floats(0.5, 1.0), lam=st.floats(0.0, 1.0))
def test_advantages_match_stable_baselines3(t: int, n: int, seed: int, gamma: float,
                                            lam: float) -> None:
    """GAE and returns of the batched learner against stable-baselines3's
    ``RolloutBuffer.compute_returns_and_advantage`` on the same rewards, values and
    episode starts (episodes that end inside the rollout and at its end)."""
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    from moprl.learning.batched import gae_returns

    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(t, n)).astype(np.float32)
    values = rng.normal(size=(t, n)).astype(np.float32)
    starts = (rng.random((t, n)) < 0.3).astype(np.float32)
    starts[0] = rng.random(n) < 0.5
    last_values = rng.normal(size=n).astype(np.float32)
    last_dones = (rng.random(n) < 0.4).astype(np.float32)
    buf = RolloutBuffer(t, spaces.Box(0, 1, (1,)), spaces.Discrete(4), device="cpu",
                        gae_lambda=lam, gamma=gamma, n_envs=n)
    buf.rewards[:], buf.values[:], buf.episode_starts[:] = rewards, values, starts
    buf.compute_returns_and_advantage(torch.as_tensor(last_values), last_dones)
    adv, ret = gae_returns(torch.as_tensor(rewards), torch.as_tensor(values),
                           torch.as_tensor(starts), torch.as_tensor(last_values),
                           torch.as_tensor(last_dones), gamma, lam)
    np.testing.assert_allclose(adv.numpy(), buf.advantages, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret.numpy(), buf.returns, rtol=1e-5, atol=1e-5)


def test_advantages_by_hand() -> None:
    """Two steps, the first episode ends after step 0 (step 1 starts a new one):
    nothing flows back across the boundary."""
    from moprl.learning.batched import gae_returns

    r = torch.tensor([[1.0], [2.0]])
    v = torch.tensor([[0.5], [0.25]])
    starts = torch.tensor([[1.0], [1.0]])
    adv, ret = gae_returns(r, v, starts, torch.tensor([4.0]), torch.tensor([0.0]), 0.5, 0.5)
    # step 1: delta = 2 + 0.5 * 4 - 0.25 = 3.75; step 0: delta = 1 - 0.5 = 0.5 (terminal)
    assert adv[:, 0].tolist() == [0.5, 3.75] and ret[:, 0].tolist() == [1.0, 4.0]


def test_a_policy_is_the_same_in_a_group_of_any_size() -> None:
    """Groups are cut to keep the workers busy, so a policy must not depend on how
    many subtasks share its model (3 and 7 here; 17 measured on nine rooms)."""
    names = ["d1->p", "d3->g", "g->d4"]
    others = [n for n in SUBS if n not in names][:4]
    small = train_batched(WORLD, [SUBS[n] for n in names], 512, [1, 2, 3], CFG)
    big = train_batched(WORLD, [SUBS[n] for n in others + names], 512,
                        [7, 8, 9, 10, 1, 2, 3], CFG)
    for x, y in zip(small, big[4:], strict=True):
        assert all(torch.equal(v, y.state_dict()[k]) for k, v in x.state_dict().items())


def test_jobs_keep_every_worker_busy_and_never_lose_a_subtask() -> None:
    from moprl.learning.train import balanced_parts, make_jobs

    assert balanced_parts([68], 20, 2) == [4]      # nine rooms: 4 x 17
    assert balanced_parts([68], 10, 2) == [8]      # not 7 groups on two workers
    assert balanced_parts([20], 20, 2) == [2]      # four rooms: 2 x 10, not 1 x 20
    assert balanced_parts([3], 20, 4) == [1]       # never groups of one
    assert balanced_parts([1000], 20, 2) == [50]
    assert sum(balanced_parts([7, 30, 2], 10, 3)) % 3 == 0
    world = load_world("nine-rooms")
    subs = generate(world)
    cfg = PpoConfig()
    jobs = make_jobs(world, subs, subs[5:], steps=10, episodes=10, seed=0, config=cfg,
                     out=Path("/nonexistent"), workers=2)
    names = [n for j in jobs for n in j.save]
    assert sorted(names) == sorted(s.name for s in subs[5:]) and len(set(names)) == len(names)
    assert len(jobs) % 2 == 0 and max(len(j.subtasks) for j in jobs) <= cfg.group
    assert [len(j.subtasks) for j in jobs] == sorted((len(j.subtasks) for j in jobs),
                                                     reverse=True)


def test_a_run_resumes_with_another_group_size(tmp_path: Path) -> None:
    subs = [SUBS[n] for n in ("start->d1", "d1->p", "d3->g")]
    first = train_run(WORLD, subs[:2], tmp_path / "run", 256, 30, workers=1, seed=4,
                      config=replace(CFG, group=2))
    assert sorted(first.trained) == ["d1->p", "start->d1"]
    # another subtask set is another run; the same set with another group size resumes
    again = train_run(WORLD, subs[:2], tmp_path / "run", 256, 30, workers=1, seed=4,
                      config=replace(CFG, group=7))
    assert again.trained == [] and sorted(again.skipped) == ["d1->p", "start->d1"]
    with pytest.raises(Exception, match="other settings"):
        train_run(WORLD, subs[:2], tmp_path / "run", 256, 30, workers=1, seed=4,
                  config=replace(CFG, group=7, n_epochs=3))
