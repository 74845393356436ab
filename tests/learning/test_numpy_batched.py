"""The numpy learner: the batched learner's loss and gradient (checked against torch's
autograd in float64), its Adam and clipping, its exported SB3 policy, determinism,
independence of its batch mates, no torch in its workers, and as good as the torch
learner."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")

import torch

from moprl.learning.config import PpoConfig
from moprl.learning.features import SCORE_GAIN, crop_features, padded_distances
from moprl.learning.numpy_batched import (
    NumpyStack,
    _Adam,
    estimate_stacked,
    export_state,
    gae_returns,
    import_state,
    ppo_loss_grad,
    train_stacked,
)
from moprl.learning.ppo import estimate, make_policy, pick_mode
from moprl.learning.train import train_run
from moprl.subtasks import generate
from moprl.subtasks.env import SubtaskBatch
from moprl.world import load_world

WORLD = load_world("four-rooms")
SUBS = {s.name: s for s in generate(WORLD)}
CFG = PpoConfig(learner="numpy")


def _reference_loss(model: NumpyStack, x: np.ndarray, mask: np.ndarray, act: np.ndarray,
                    old: np.ndarray, adv: np.ndarray, ret: np.ndarray, clip: float,
                    ent: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The loss written with torch operations in float64 (as the torch learner writes
    it), for autograd to differentiate."""
    p = {k: torch.tensor(np.ascontiguousarray(v), dtype=torch.float64, requires_grad=True)
         for k, v in model.p.items()}
    k, b = x.shape[:2]
    xt = torch.tensor(x, dtype=torch.float64)
    first = torch.tanh(xt @ p["w0"] + p["b0"])
    h0 = model.hidden[0]
    h, u = first[..., :h0], first[..., h0:]
    for j in range(1, len(model.hidden)):
        h = torch.tanh(h @ p[f"pi_w{j}"] + p[f"pi_b{j}"])
        u = torch.tanh(u @ p[f"vf_w{j}"] + p[f"vf_b{j}"])
    feats = xt[..., -16:].reshape(k, b, 4, 4)
    logits = h @ p["act_w"] + p["act_b"] + torch.einsum(
        "kbaf,kf->kba", feats, SCORE_GAIN * p["score"][:, 0])
    if model.shield:
        logits = logits + torch.tensor(mask, dtype=torch.float64)
    values = (u @ p["val_w"] + p["val_b"])[..., 0]
    logp_all = torch.log_softmax(logits, -1)
    logp = logp_all.gather(-1, torch.tensor(act)[..., None])[..., 0]
    entropy = -(logp_all.exp() * logp_all).sum(-1)
    a = torch.tensor(adv, dtype=torch.float64)
    a = (a - a.mean(1, keepdim=True)) / (a.std(1, keepdim=True) + 1e-8)
    ratio = torch.exp(logp - torch.tensor(old, dtype=torch.float64))
    surrogate = torch.min(a * ratio, a * ratio.clamp(1 - clip, 1 + clip))
    value_loss = ((torch.tensor(ret, dtype=torch.float64) - values) ** 2).mean(1)
    loss = (-surrogate.mean(1) - ent * entropy.mean(1) + 0.5 * value_loss).sum()
    return loss, p


@settings(max_examples=40, deadline=None)
@given(hidden=st.lists(st.integers(1, 24), min_size=1, max_size=3),
       k=st.integers(1, 3), b=st.integers(2, 40), shield=st.booleans(),
       clip=st.floats(0.05, 0.4), ent=st.floats(0.0, 0.1), seed=st.integers(0, 2**31))
def test_the_gradient_is_autograds(hidden: list[int], k: int, b: int, shield: bool,
                                   clip: float, ent: float, seed: int) -> None:
    """The hand-written gradient of the PPO loss (every parameter: the fused first
    layer, the hidden layers, both heads, the shared action score) is what torch's
    autograd gives for the torch learner's loss, on minibatches where the ratio is
    clipped on both sides and the shield masks moves."""
    rng = np.random.default_rng(seed)
    n_feat = 40 + 16
    model = NumpyStack(k, n_feat, hidden, list(range(k)), shield)
    model.flat[:] = rng.normal(0, 0.3, model.flat.shape).astype(np.float32)
    x = (rng.random((k, b, n_feat)) < 0.2).astype(np.float32)
    x[:, :, -16:] = rng.random((k, b, 16)).astype(np.float32)
    x[:, :, -16::4] = rng.choice([0.0, 0.3, 1.0], (k, b, 4))  # risks: some moves masked
    mask = model.mask(x)
    logits, values, acts = model.forward(x, mask)
    open_moves = mask == 0
    act = np.array([[rng.choice(np.flatnonzero(o)) for o in row] for row in open_moves])
    logp_all = logits - np.log(np.exp(logits - logits.max(-1, keepdims=True)).sum(
        -1, keepdims=True)) - logits.max(-1, keepdims=True)
    old = np.take_along_axis(logp_all, act[..., None], -1)[..., 0] \
        + rng.normal(0, 0.5, (k, b)).astype(np.float32)  # ratios well outside the clip
    adv = rng.normal(size=(k, b)).astype(np.float32)
    ret = rng.normal(size=(k, b)).astype(np.float32)
    losses, g_logits, g_values = ppo_loss_grad(logits, values, act, old, adv, ret, clip, ent)
    model.backward(x, acts, g_logits, g_values)
    loss, params = _reference_loss(model, x, mask, act, old, adv, ret, clip, ent)
    loss.backward()
    total = float(loss.detach())
    ours = float((losses[0] - ent * losses[2] + 0.5 * losses[1]).sum())
    assert abs(total - ours) < 1e-4 * max(1.0, abs(total))
    for name, ref in params.items():
        assert ref.grad is not None
        want = ref.grad.numpy()
        np.testing.assert_allclose(model.g[name], want, rtol=1e-3,
                                   atol=1e-5 * max(1.0, float(np.abs(want).max())),
                                   err_msg=name)


def test_adam_with_clipping_is_torchs() -> None:
    """The optimiser's steps are ``clip_grad_norm_`` per policy then
    ``torch.optim.Adam``'s (eps 1e-5), with gradients above and below the norm."""
    rng = np.random.default_rng(0)
    model = NumpyStack(3, 20, (6,), [1, 2, 3])
    model.flat[:] = rng.normal(size=model.flat.shape).astype(np.float32)
    ref = torch.nn.Parameter(torch.tensor(model.flat.copy()))
    ours = _Adam(model, lr=2e-3, eps=1e-5, max_norm=0.5)
    opt = torch.optim.Adam([ref], lr=2e-3, eps=1e-5)
    for step in range(30):
        grad = rng.normal(size=model.flat.shape).astype(np.float32)
        grad[1] *= 1e-3  # policy 1 never clipped, the others always
        grad *= (step + 1)
        model.grad[:] = grad
        ours.step()
        g = torch.tensor(grad)
        norms = torch.linalg.vector_norm(g, dim=1, keepdim=True)
        ref.grad = g * (0.5 / (norms + 1e-6)).clamp(max=1.0)
        opt.step()
    np.testing.assert_allclose(model.flat, ref.detach().numpy(), rtol=1e-5, atol=1e-6)
    assert not np.allclose(model.flat, rng.normal(size=model.flat.shape))


@settings(max_examples=30, deadline=None)
@given(t=st.integers(1, 12), n=st.integers(1, 5), seed=st.integers(0, 2**32 - 1),
       gamma=st.floats(0.5, 1.0), lam=st.floats(0.0, 1.0))
def test_advantages_are_the_torch_learners(t: int, n: int, seed: int, gamma: float,
                                           lam: float) -> None:
    """GAE and returns as the torch learner's ``gae_returns`` (itself checked against
    stable-baselines3's buffer)."""
    from moprl.learning.batched import gae_returns as torch_gae

    rng = np.random.default_rng(seed)
    rewards, values = (rng.normal(size=(t, n)).astype(np.float32) for _ in range(2))
    starts = (rng.random((t, n)) < 0.3).astype(np.float32)
    last_values = rng.normal(size=n).astype(np.float32)
    last_dones = (rng.random(n) < 0.4).astype(np.float32)
    adv, ret = gae_returns(rewards, values, starts, last_values, last_dones, gamma, lam)
    ref_adv, ref_ret = torch_gae(*(torch.as_tensor(a) for a in (rewards, values, starts,
                                                                 last_values, last_dones)),
                                 gamma, lam)
    np.testing.assert_allclose(adv, ref_adv.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret.numpy(), rtol=1e-5, atol=1e-5)


def _states(name: str, n: int = 48, steps: int = 6) -> np.ndarray:
    batch = SubtaskBatch(WORLD, SUBS[name], n, seed=2)
    batch.reset()
    rng = np.random.default_rng(1)
    for _ in range(steps):
        res = batch.step(rng.integers(0, 4, n))
        batch.reset(indices=res.done)
    return batch.observe()


@pytest.mark.parametrize("shield", [False, True])
def test_the_exported_policy_acts_as_the_stack(shield: bool) -> None:
    """Each exported state dict loads into the SB3 policy ``make_policy`` builds, which
    then computes its slice's logits and values (the shield's mask included); and
    importing it back gives the same stack."""
    names = ["start->d1", "d1->p", "d3->g"]
    cfg = replace(CFG, shield=shield)
    subs = [SUBS[n] for n in names]
    model = train_stacked(WORLD, subs, 256, [5, 6, 7], cfg)
    again = NumpyStack(3, model.n_features, cfg.net_arch, [0, 0, 0], shield)
    for i, sub in enumerate(subs):
        state = export_state(model, i, WORLD, sub)
        policy = make_policy(WORLD, sub, cfg, loading=True)
        policy.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()})
        obs = _states(sub.name)
        feats = crop_features(obs, num_codes=cfg.codes, radius=cfg.window,
                              distance=padded_distances(WORLD, sub), shield=shield)
        x = np.zeros((3, obs.shape[0], feats.shape[1]), np.float32)
        x[i] = feats
        logits, values, _ = model.forward(x)
        with torch.no_grad():
            obs_t = torch.as_tensor(obs).float()
            ref_logits = policy.get_distribution(obs_t).distribution.logits.numpy()
            ref_values = policy.predict_values(obs_t)[:, 0].numpy()
        lp = logits[i] - logits[i].max(-1, keepdims=True)
        lp = lp - np.log(np.exp(lp).sum(-1, keepdims=True))
        np.testing.assert_allclose(lp, ref_logits, atol=1e-4)
        np.testing.assert_allclose(values[i], ref_values, atol=1e-5)
        assert bool((ref_logits < -1000).any()) == shield  # some moves masked
        import_state(again, i, state)
    assert np.array_equal(again.flat, model.flat)
    assert float(np.abs(model.p["score"]).sum()) > 0  # it was trained


def test_stacked_estimate_is_the_policy_estimate() -> None:
    """Greedy estimation of the stack gives what ``estimate`` gives each exported
    SB3 policy with the same seed (the same episodes and actions); a part of the stack
    estimated alone gives each policy the numbers it gets with all."""
    names = ["start->d1", "d1->p", "d3->g"]
    subs = [SUBS[n] for n in names]
    model = train_stacked(WORLD, subs, 2048, [5, 6, 7], CFG)
    greedy = estimate_stacked(model, WORLD, subs, 200, [11, 12, 13], [True] * 3, CFG)
    sampled = estimate_stacked(model, WORLD, subs, 400, [11, 12, 13], [False] * 3, CFG)
    for i, sub in enumerate(subs):
        policy = make_policy(WORLD, sub, CFG, loading=True)
        policy.load_state_dict({k: torch.from_numpy(v) for k, v in
                                export_state(model, i, WORLD, sub).items()})
        ref = estimate(policy, WORLD, sub, 200, 11 + i, deterministic=True)
        assert greedy[i].successes == ref.successes and greedy[i].cost == ref.cost
        ref = estimate(policy, WORLD, sub, 400, 11 + i, deterministic=False)
        assert abs(sampled[i].success - ref.success) < 0.08
    assert {round(st.success, 2) for st in greedy} != {0.0}  # they learned something
    part = estimate_stacked(model, WORLD, [subs[2]], 400, [13], [False], CFG, slices=[2])
    assert part == [sampled[2]]


def test_deterministic_and_independent_of_batch_mates() -> None:
    """The same seeds give the same weights; a policy trained next to other subtasks,
    or in a larger group, is the one trained next to different ones."""
    a, b, c = (SUBS[n] for n in ("d1->p", "d3->g", "g->d4"))
    first = train_stacked(WORLD, [a, b, c], 512, [1, 2, 3], CFG)
    again = train_stacked(WORLD, [a, b, c], 512, [1, 2, 3], CFG)
    others = [SUBS[n] for n in ("p->d3", "start->d1", "d2->d1", "d1->d2", "p->d1")]
    three = train_stacked(WORLD, [*others[:3], b, c], 512, [9, 8, 7, 2, 3], CFG)
    five = train_stacked(WORLD, [*others, b, c], 512, [9, 8, 7, 6, 5, 2, 3], CFG)
    assert np.array_equal(first.flat, again.flat)
    # rows at other offsets of other-sized arrays: every step is elementwise or per row
    assert np.array_equal(first.flat[1:], three.flat[3:])
    assert np.array_equal(first.flat[1:], five.flat[5:])
    assert not np.array_equal(first.flat[0], three.flat[0])


def test_train_run_without_torch_same_for_any_workers(tmp_path: Path) -> None:
    """``train_run`` with the numpy learner: the same run on one worker and on two, it
    resumes, its stored weights load as SB3 policies, and a job never imports torch."""
    from moprl.learning.export import load_policy, run_config
    from moprl.learning.store import load_grid_run

    subs = [SUBS[n] for n in ("start->d1", "d1->p", "d3->g")]
    cfg = replace(CFG, group=2)
    one = train_run(WORLD, subs, tmp_path / "one", 256, 30, workers=1, seed=4, config=cfg)
    two = train_run(WORLD, subs, tmp_path / "two", 256, 30, workers=2, seed=4, config=cfg)
    assert {k: v.to_json() for k, v in one.statistics.items()} == \
        {k: v.to_json() for k, v in two.statistics.items()}
    again = train_run(WORLD, subs, tmp_path / "one", 256, 30, workers=1, seed=4, config=cfg)
    assert again.trained == [] and sorted(again.skipped) == sorted(s.name for s in subs)
    run = load_grid_run(tmp_path / "one")
    assert run_config(run).learner == "numpy"
    policy = load_policy(run, "d1->p")
    assert estimate(policy, WORLD, SUBS["d1->p"], 50, 1).episodes == 50
    script = (
        "import sys\n"
        "from dataclasses import replace\n"
        "from moprl.learning.config import PpoConfig\n"
        "from moprl.learning.train import Job, run_job\n"
        "from moprl.world import load_world\n"

        "from moprl.subtasks import generate\n"
        "w = load_world('four-rooms'); s = [x for x in generate(w) if x.name == 'd1->p']\n"
        "cfg = PpoConfig(learner='numpy')\n"
        f"job = Job(w.to_toml(), (s[0].to_dict(),), 64, 10, (1,), cfg.to_json(), "
        f"{str(tmp_path / 'job')!r}, ('d1->p',), 'csv', ())\n"
        "import os; os.makedirs(job.out + '/policies', exist_ok=True)\n"
        "out = run_job(job)\n"
        "print(len(out), 'torch' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True)
    assert done.stdout.split() == ["1", "False"], done.stderr


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_the_numpy_learner_is_as_good_as_the_torch_learner() -> None:
    """On r2's and r4's subtasks at the thesis's 5,000 steps, seeds 0-2: every policy
    reaches 0.95, and the mean is within 0.01 of the torch learner's."""
    from moprl.learning.batched import train_batched

    names = ["p->d3", "d3->p", "d3->g", "g->d4"]
    ours, torch_side = [], []
    for seed in (0, 1, 2):
        seeds = [100 * seed + i for i in range(len(names))]
        subs = [SUBS[n] for n in names]
        model = train_stacked(WORLD, subs, 5000, seeds, CFG)
        ref = train_batched(WORLD, subs, 5000, seeds, PpoConfig(learner="batched"))
        for i, (sub, sd) in enumerate(zip(subs, seeds, strict=True)):
            policy = make_policy(WORLD, sub, CFG, loading=True)
            policy.load_state_dict({k: torch.from_numpy(v) for k, v in
                                    export_state(model, i, WORLD, sub).items()})
            for pol, out in ((policy, ours), (ref[i], torch_side)):
                greedy = pick_mode(pol, WORLD, sub, 300, sd + 2)
                out.append(estimate(pol, WORLD, sub, 600, sd + 1,
                                    deterministic=greedy).success)
            assert ours[-1] >= 0.95, (sub.name, seed, ours[-1])
    assert np.mean(ours) >= np.mean(torch_side) - 0.01, (np.mean(ours), np.mean(torch_side))
