"""PPO for many subtasks at once: one batched model, one optimiser step for all (in
torch; 0.2's default learner, ``PpoConfig(learner="batched")``; the default since 0.3
is the same learner in numpy, :mod:`moprl.learning.numpy_batched`).

The SB3 learner (:mod:`moprl.learning.ppo`) trains each subtask's policy with
stable-baselines3, where nearly all the time goes into per-minibatch overhead of
tiny networks (``benchmarks/learning_profile.py``). This module trains ``K``
subtask policies of one run in one process with the same algorithm and the same
architecture, stacked: every layer holds ``K`` weight matrices and runs as one
batched matrix product, so each rollout step and each optimiser step serves all
``K`` subtasks. The observation features (:class:`~moprl.learning.ppo.OneHotCrop`'s
agent window and per-action features, fixed functions of the crop) are computed
once per sample at rollout time and reused by every epoch.

What stays the same as SB3's PPO with :class:`~moprl.learning.ppo.PpoConfig`:
rollouts of ``n_envs x n_steps`` per policy, GAE, ``n_epochs`` passes in
minibatches of ``batch_size`` with advantages normalised per minibatch, the
clipped surrogate, value loss weight 0.5, the entropy bonus, Adam (eps 1e-5),
gradient clipping at norm 0.5 *per policy*, orthogonal initialisation (gain
sqrt 2; 0.01 for the action head, 1 for the value head), and bootstrapping at
truncation. Each policy's parameters, environment seeds, action sampling and
minibatch order come from its own seed, so a policy does not depend on which
other subtasks share its batch. Trained policies are exported as the same SB3
policy :func:`~moprl.learning.ppo.make_policy` builds (estimation, the controller
and the stored weights are unchanged).

Reference: Schulman et al., "Proximal Policy Optimization Algorithms", 2017; the
CleanRL single-file PPO (Huang et al., JMLR 2022) for the structure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from moprl.errors import MoprlError
from moprl.learning.blas import stacked_affine
from moprl.learning.config import PpoConfig, lr_fraction
from moprl.learning.curves import curve_row
from moprl.learning.features import ACTION_FEATURES, SCORE_GAIN, crop_features
from moprl.learning.features import padded_distances as padded_distances_np
from moprl.learning.numpy_batched import estimate_logits
from moprl.learning.ppo import make_policy, shield_logits
from moprl.learning.store import SubtaskStats
from moprl.subtasks.env import SubtaskBatch
from moprl.subtasks.spec import Subtask
from moprl.world.spec import World

#: Adam's epsilon and the other SB3 PPO defaults the default learner relies on.
ADAM_EPS = 1e-5
VF_COEF = 0.5
MAX_GRAD_NORM = 0.5


def batched_features(obs: NDArray[np.uint8] | torch.Tensor, dist: torch.Tensor, radius: int,
                     num_codes: int, shield: bool = False) -> torch.Tensor:
    """:class:`~moprl.learning.ppo.OneHotCrop`'s features (window and per-action
    features, no crop) for crops of one shape with one distance map per crop
    (:func:`~moprl.learning.features.crop_features`).

    :param obs: ``(N, h, w)`` cell codes.
    :param dist: ``(N, h + 2, w + 2)`` padded distances to each crop's goal.
    :param radius: window radius.
    :param num_codes: one-hot width.
    :param shield: the shield's risk (``PpoConfig.shield``).
    :return: ``(N, (2r+1)^2 * num_codes + 16)`` float features.
    """
    return torch.from_numpy(crop_features(np.asarray(obs), num_codes=num_codes,
                                          radius=radius, distance=dist.numpy(),
                                          shield=shield))


def padded_distances(world: World, subtask: Subtask) -> torch.Tensor:
    """The ``(h + 2, w + 2)`` distance map :class:`~moprl.learning.ppo.OneHotCrop`
    keeps as its buffer (:func:`~moprl.learning.features.padded_distances`)."""
    return torch.from_numpy(padded_distances_np(world, subtask))


class _Stacked(nn.Module):
    """``K`` copies of the default policy's networks, one slice per subtask.

    Shapes (``F`` features, ``H`` hidden units): actor ``F -> H -> H`` (tanh),
    then logits = ``H -> 4`` plus the shared per-action score of the last 16
    features; critic ``F -> H -> H -> 1``.
    """

    def __init__(self, k: int, n_features: int, hidden: Sequence[int],
                 seeds: Sequence[int], shield: bool = False) -> None:
        super().__init__()
        self.k = k
        self.shield = shield
        dims = [n_features, *hidden]
        self.pi_w = nn.ParameterList()
        self.pi_b = nn.ParameterList()
        self.vf_w = nn.ParameterList()
        self.vf_b = nn.ParameterList()
        for a, b in itertools.pairwise(dims):
            for ws, bs in ((self.pi_w, self.pi_b), (self.vf_w, self.vf_b)):
                ws.append(nn.Parameter(torch.zeros(k, a, b)))
                bs.append(nn.Parameter(torch.zeros(k, 1, b)))
        last = dims[-1]
        self.act_w = nn.Parameter(torch.zeros(k, last, 4))
        self.act_b = nn.Parameter(torch.zeros(k, 1, 4))
        self.score = nn.Parameter(torch.zeros(k, ACTION_FEATURES))
        self.val_w = nn.Parameter(torch.zeros(k, last, 1))
        self.val_b = nn.Parameter(torch.zeros(k, 1, 1))
        with torch.no_grad():
            for i, seed in enumerate(seeds):  # each slice from its own seed
                gen = torch.Generator().manual_seed(int(seed))
                for w in list(self.pi_w) + list(self.vf_w):
                    w[i] = _orthogonal(w.shape[1], w.shape[2], math.sqrt(2), gen)
                self.act_w[i] = _orthogonal(last, 4, 0.01, gen)
                self.val_w[i] = _orthogonal(last, 1, 1.0, gen)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """``x``: ``(K, B, F)`` -> action logits ``(K, B, 4)`` (the actor only)."""
        h = x
        for w, b in zip(self.pi_w, self.pi_b, strict=True):
            h = torch.tanh(stacked_affine(b, h, w))
        feats = x[:, :, -4 * ACTION_FEATURES:].reshape(self.k, x.shape[1], 4, ACTION_FEATURES)
        out: torch.Tensor = stacked_affine(self.act_b, h, self.act_w) + torch.einsum(
            "kbaf,kf->kba", feats, SCORE_GAIN * self.score)
        if self.shield:
            out = out + shield_logits(feats)
        return out

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x``: ``(K, B, F)`` -> logits ``(K, B, 4)``, values ``(K, B)``."""
        logits = self.logits(x)
        v = x
        for w, b in zip(self.vf_w, self.vf_b, strict=True):
            v = torch.tanh(stacked_affine(b, v, w))
        values = stacked_affine(self.val_b, v, self.val_w).squeeze(-1)
        return logits, values


class _Adam:
    """Adam (Kingma & Ba, ICLR 2015) without weight decay or AMSGrad, one fused pass
    over each parameter: ``m <- b1 m + (1 - b1) g``, ``v <- b2 v + (1 - b2) g^2``,
    ``p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)``, by the CPU
    kernel of ``torch.optim.Adam(fused=True)`` (``torch._fused_adam_``: ten times
    faster than the five elementwise passes of the single-tensor path on the batched
    learner's parameters). Called directly because constructing any ``torch.optim``
    optimizer imports ``torch._dynamo`` (about 1 s in every worker process).

    :param params: the parameters.
    :param lr: step size.
    :param eps: the denominator's epsilon.
    :param betas: decay rates of the first and second moments.
    """

    def __init__(self, params: Sequence[nn.Parameter], lr: float, eps: float,
                 betas: tuple[float, float] = (0.9, 0.999)) -> None:
        self.params = list(params)
        self.lr, self.eps, self.betas = lr, eps, betas
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]
        self.t = 0
        self.steps = [torch.zeros((), dtype=torch.float32) for _ in self.params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.t += 1
        live = [(p, g, m, v, t) for p, m, v, t in
                zip(self.params, self.m, self.v, self.steps, strict=True)
                if (g := p.grad) is not None]
        if not live:
            return
        for *_, t in live:
            t.fill_(float(self.t))
        params, grads, ms, vs, steps = (list(x) for x in zip(*live, strict=True))
        b1, b2 = self.betas
        torch._fused_adam_(params, grads, ms, vs, [], steps, lr=self.lr, beta1=b1,
                           beta2=b2, weight_decay=0.0, eps=self.eps, amsgrad=False,
                           maximize=False)


def _orthogonal(rows: int, cols: int, gain: float, gen: torch.Generator) -> torch.Tensor:
    """An orthogonal ``(rows, cols)`` matrix times ``gain`` (as ``nn.init.orthogonal_``
    on the transposed SB3 weight), drawn from ``gen``."""
    a = torch.randn(max(rows, cols), min(rows, cols), generator=gen)
    q, r = torch.linalg.qr(a)
    q = q * torch.sign(torch.diagonal(r))
    m: torch.Tensor = q if rows >= cols else q.T
    out: torch.Tensor = gain * m[:rows, :cols]
    return out


def train_batched(world: World, subtasks: Sequence[Subtask], steps: int, seeds: Sequence[int],
                  config: PpoConfig | None = None,
                  report: Callable[[str, int, int, int], None] | None = None,
                  ) -> list[Any]:
    """Train one policy per subtask, all in one batched model.

    :param world: the world.
    :param subtasks: the subtasks (crops of one shape).
    :param steps: training budget per subtask (environment steps).
    :param seeds: one seed per subtask.
    :param config: hyper-parameters (``action_features`` on, ``crop_features`` off).
    :param report: called after each rollout with (subtask, steps, episodes, successes).
    :return: one SB3 policy per subtask (as :func:`make_policy` builds), trained.
    """
    config = config if config is not None else PpoConfig(learner="batched")
    model = train_stacked(world, subtasks, steps, seeds, config, report)
    return [_export(model, i, world, s, config) for i, s in enumerate(subtasks)]


def train_stacked(world: World, subtasks: Sequence[Subtask], steps: int, seeds: Sequence[int],
                  config: PpoConfig,
                  report: Callable[[str, int, int, int], None] | None = None,
                  curves: list[list[dict[str, float]]] | None = None,
                  init: Sequence[dict[str, torch.Tensor] | None] | None = None) -> _Stacked:
    """:func:`train_batched`'s training: the trained stack itself (slice ``i`` is
    subtask ``i``'s policy; :func:`export_state` gives its SB3 weights).

    :param curves: if given, one list per subtask receives a row per rollout
        (:data:`moprl.learning.curves.COLUMNS`); recording changes no number.
    :param init: per subtask, weights to start from (a stored policy's state dict, as
        :func:`export_state` gives it) instead of a fresh initialisation; training to a
        target continues this way round after round.
    """
    if not config.action_features or config.crop_features:
        raise MoprlError("the batched learner needs action features and no one-hot crop")
    shapes = {s.area[2:] for s in subtasks}
    if len(shapes) != 1:
        raise MoprlError("the batched learner trains subtasks with crops of one shape")
    torch.set_num_threads(1)
    k, e, t = len(subtasks), config.n_envs, config.n_steps
    rewards = replace(config.rewards, gamma=config.gamma)
    envs = [SubtaskBatch(world, s, e, seed=sd, max_steps=config.max_steps, rewards=rewards)
            for s, sd in zip(subtasks, seeds, strict=True)]
    for env in envs:
        env.reset()
    dist = torch.stack([padded_distances(world, s) for s in subtasks])  # (K, h+2, w+2)
    dist_rows = dist.repeat_interleave(e, dim=0)  # one map per env slot
    rngs = [np.random.default_rng([int(sd), 7]) for sd in seeds]

    def features(obs: NDArray[np.uint8]) -> torch.Tensor:  # (K*E, h, w) -> (K, E, F)
        f = batched_features(obs, dist_rows, config.window, config.codes, config.shield)
        return f.reshape(k, e, -1)

    obs_now = features(np.concatenate([env.observe() for env in envs]))
    n_feat = obs_now.shape[-1]
    model = _Stacked(k, n_feat, config.net_arch, seeds, config.shield)
    for i, state in enumerate(init or []):
        if state is not None:
            import_state(model, i, state)
    optim = _Adam(list(model.parameters()), lr=config.learning_rate, eps=ADAM_EPS)
    n_rollouts = max(1, math.ceil(steps / (e * t))) if steps > 0 else 0
    batch = min(config.batch_size, e * t)
    episodes = np.zeros(k, dtype=np.int64)
    successes = np.zeros(k, dtype=np.int64)
    gamma, lam = config.gamma, config.gae_lambda
    last_done = torch.ones(k, e)  # every slot starts an episode
    ep_return = np.zeros((k, e), dtype=np.float64)  # the running training return per slot
    for rollout in range(n_rollouts):
        roll_eps = np.zeros(k, dtype=np.int64)
        roll_succ = np.zeros(k, dtype=np.int64)
        roll_ret = np.zeros(k, dtype=np.float64)
        losses = torch.zeros(3, k)  # policy, value, entropy: summed over minibatches
        n_mb = 0
        optim.lr = config.learning_rate * lr_fraction(config, rollout, n_rollouts)
        buf_obs = torch.zeros(t, k, e, n_feat)
        buf_act = torch.zeros(t, k, e, dtype=torch.long)
        buf_logp = torch.zeros(t, k, e)
        buf_val = torch.zeros(t, k, e)
        buf_rew = torch.zeros(t, k, e)
        buf_start = torch.zeros(t, k, e)  # the step starts a new episode
        starts = last_done
        for step in range(t):
            with torch.no_grad():
                logits, values = model(obs_now)
            noise = torch.as_tensor(np.stack([g.gumbel(size=(e, 4)) for g in rngs]),
                                    dtype=torch.float32)
            actions = (logits + noise).argmax(dim=-1)  # Gumbel-max: a sample per policy
            logp = torch.log_softmax(logits, dim=-1).gather(-1, actions[..., None])[..., 0]
            acts = actions.numpy()
            rew = np.zeros((k, e), dtype=np.float64)
            done = np.zeros((k, e), dtype=bool)
            trunc = np.zeros((k, e), dtype=bool)
            reached = np.zeros((k, e), dtype=bool)
            for i, env in enumerate(envs):
                res = env.step(acts[i].astype(np.int64))
                rew[i], done[i], reached[i] = res.reward, res.done, res.reached
                trunc[i] = res.truncated & ~res.terminated
                episodes[i] += int(res.done.sum())
                successes[i] += int(res.reached.sum())
            if curves is not None:
                ep_return += rew
                roll_eps += done.sum(axis=1)
                roll_succ += reached.sum(axis=1)
                roll_ret += np.where(done, ep_return, 0.0).sum(axis=1)
                ep_return[done] = 0.0
            r = torch.as_tensor(rew, dtype=torch.float32)
            if trunc.any():  # bootstrap truncated episodes with V(last observation)
                with torch.no_grad():
                    _, v = model(features(np.concatenate([env.observe() for env in envs])))
                mask = torch.as_tensor(trunc)
                r[mask] += gamma * v[mask]
            for i, env in enumerate(envs):
                if done[i].any():
                    env.reset(indices=done[i])
            buf_obs[step], buf_act[step], buf_logp[step] = obs_now, actions, logp
            buf_val[step], buf_rew[step], buf_start[step] = values, r, starts
            starts = torch.as_tensor(done, dtype=torch.float32)
            obs_now = features(np.concatenate([env.observe() for env in envs]))
        last_done = starts
        with torch.no_grad():
            _, last_val = model(obs_now)
        adv, ret = gae_returns(buf_rew, buf_val, buf_start, last_val, last_done, gamma, lam)
        flat = [x.transpose(0, 1).reshape(k, t * e, *x.shape[3:])
                for x in (buf_obs, buf_act, buf_logp, adv, ret)]
        f_obs, f_act, f_logp, f_adv, f_ret = flat
        rows = torch.arange(k)[:, None]
        for _ in range(config.n_epochs):
            order = torch.as_tensor(np.stack([g.permutation(t * e) for g in rngs]))
            for lo in range(0, t * e, batch):
                mb = order[:, lo:lo + batch]
                logits, values = model(f_obs[rows, mb])
                logp_all = torch.log_softmax(logits, dim=-1)
                logp = logp_all.gather(-1, f_act[rows, mb][..., None])[..., 0]
                entropy = -(logp_all.exp() * logp_all).sum(-1)
                a = f_adv[rows, mb]
                a = (a - a.mean(dim=1, keepdim=True)) / (a.std(dim=1, keepdim=True) + 1e-8)
                ratio = torch.exp(logp - f_logp[rows, mb])
                surrogate = torch.min(a * ratio, a * ratio.clamp(1 - config.clip_range,
                                                                 1 + config.clip_range))
                policy_loss = -surrogate.mean(dim=1)
                value_loss = ((f_ret[rows, mb] - values) ** 2).mean(dim=1)
                mean_entropy = entropy.mean(dim=1)
                loss = (policy_loss - config.ent_coef * mean_entropy
                        + VF_COEF * value_loss).sum()
                if curves is not None:
                    losses += torch.stack([policy_loss, value_loss, mean_entropy]).detach()
                    n_mb += 1
                optim.zero_grad()
                loss.backward()
                _clip_per_policy(model, MAX_GRAD_NORM)
                optim.step()
        if report is not None:
            for i, s in enumerate(subtasks):
                report(s.name, (rollout + 1) * e * t, int(episodes[i]), int(successes[i]))
        if curves is not None:
            mean_losses = (losses / max(1, n_mb)).tolist()
            for i in range(k):
                curves[i].append(curve_row(
                    (rollout + 1) * e * t, int(episodes[i]), int(roll_eps[i]),
                    int(roll_succ[i]), float(roll_ret[i]), mean_losses[0][i],
                    mean_losses[1][i], mean_losses[2][i]))
    return model


def gae_returns(rewards: torch.Tensor, values: torch.Tensor, starts: torch.Tensor,
                last_values: torch.Tensor, last_dones: torch.Tensor, gamma: float,
                lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimates and returns of one rollout (Schulman et al.
    2016; the computation of stable-baselines3's
    ``RolloutBuffer.compute_returns_and_advantage``).

    :param rewards: ``(T, ...)`` rewards (a truncated episode's last reward already
        holds ``gamma * V(last observation)``).
    :param values: ``(T, ...)`` value estimates of the observations.
    :param starts: ``(T, ...)`` 1 where the step's observation starts an episode.
    :param last_values: ``(...)`` values of the observations after the rollout.
    :param last_dones: ``(...)`` 1 where the rollout's last step ended an episode.
    :param gamma: discount.
    :param lam: the GAE parameter.
    :return: advantages and returns (``advantages + values``), shape ``(T, ...)``.
    """
    t = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    gae = torch.zeros_like(last_values)
    for step in reversed(range(t)):
        nonterminal = 1.0 - (last_dones if step == t - 1 else starts[step + 1])
        nxt = last_values if step == t - 1 else values[step + 1]
        delta = rewards[step] + gamma * nxt * nonterminal - values[step]
        gae = delta + gamma * lam * nonterminal * gae
        adv[step] = gae
    return adv, adv + values


@torch.no_grad()
def estimate_stacked(model: _Stacked, world: World, subtasks: Sequence[Subtask],
                     episodes: int, seeds: Sequence[int], deterministic: Sequence[bool],
                     config: PpoConfig, slices: Sequence[int] | None = None,
                     ) -> list[SubtaskStats]:
    """:func:`~moprl.learning.ppo.estimate` for every policy of a stack at once:
    ``episodes`` episodes of each subtask (``SubtaskBatch`` seeded with its seed, as
    ``estimate`` does), each step one batched forward pass over the unfinished
    episodes of all subtasks. Sampled actions come from a numpy Generator per
    subtask (Gumbel-max over the logits), greedy ones are the logits' argmax.

    :param model: the trained stack (slice ``i``: ``subtasks[i]``, or ``slices[i]``).
    :param world: the world.
    :param subtasks: the subtasks.
    :param episodes: episodes per subtask.
    :param seeds: one seed per subtask (episodes and action sampling).
    :param deterministic: per subtask, greedy instead of sampled actions.
    :param config: the hyper-parameters (step cap, window, codes).
    :param slices: the model slice of each subtask (default: ``0, 1, ...``): a part
        of the stack estimated alone gives each policy the numbers it gets with all.
    :return: one estimate per subtask, as ``estimate`` returns it.
    """
    def logits_of(padded: NDArray[np.float32]) -> NDArray[np.float32]:
        out: NDArray[np.float32] = model.logits(torch.from_numpy(padded)).numpy()
        return out

    return estimate_logits(logits_of, model.k, world, subtasks, episodes, seeds,
                           deterministic, config, slices)


def export_state(model: _Stacked, i: int, world: World, subtask: Subtask,
                 ) -> dict[str, torch.Tensor]:
    """Policy ``i`` of the stack as the state dict of the SB3 policy
    :func:`~moprl.learning.ppo.make_policy` builds (what a run stores)."""
    dist = padded_distances(world, subtask)
    state = {f"{part}features_extractor.distance": dist.clone()
             for part in ("", "pi_", "vf_")}
    with torch.no_grad():
        for j, (w, b) in enumerate(zip(model.pi_w, model.pi_b, strict=True)):
            state[f"mlp_extractor.inner.policy_net.{2 * j}.weight"] = w[i].T.clone()
            state[f"mlp_extractor.inner.policy_net.{2 * j}.bias"] = b[i, 0].clone()
        for j, (w, b) in enumerate(zip(model.vf_w, model.vf_b, strict=True)):
            state[f"mlp_extractor.inner.value_net.{2 * j}.weight"] = w[i].T.clone()
            state[f"mlp_extractor.inner.value_net.{2 * j}.bias"] = b[i, 0].clone()
        state["action_net.score"] = model.score[i].clone()
        state["action_net.linear.weight"] = model.act_w[i].T.clone()
        state["action_net.linear.bias"] = model.act_b[i, 0].clone()
        state["value_net.weight"] = model.val_w[i].T.clone()
        state["value_net.bias"] = model.val_b[i, 0].clone()
    return {k: v.contiguous() for k, v in state.items()}


def import_state(model: _Stacked, i: int, state: dict[str, torch.Tensor]) -> None:
    """Set policy ``i`` of the stack from a stored policy's state dict (the inverse of
    :func:`export_state`)."""
    with torch.no_grad():
        for j, (w, b) in enumerate(zip(model.pi_w, model.pi_b, strict=True)):
            w[i] = state[f"mlp_extractor.inner.policy_net.{2 * j}.weight"].T
            b[i, 0] = state[f"mlp_extractor.inner.policy_net.{2 * j}.bias"]
        for j, (w, b) in enumerate(zip(model.vf_w, model.vf_b, strict=True)):
            w[i] = state[f"mlp_extractor.inner.value_net.{2 * j}.weight"].T
            b[i, 0] = state[f"mlp_extractor.inner.value_net.{2 * j}.bias"]
        model.score[i] = state["action_net.score"]
        model.act_w[i] = state["action_net.linear.weight"].T
        model.act_b[i, 0] = state["action_net.linear.bias"]
        model.val_w[i] = state["value_net.weight"].T
        model.val_b[i, 0] = state["value_net.bias"]


def _clip_per_policy(model: _Stacked, max_norm: float) -> None:
    """Clip each policy's gradient to ``max_norm`` (its own total norm, as SB3)."""
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(model.k, -1), dim=1)
                         for g in grads])
    coef = (max_norm / (torch.linalg.vector_norm(norms, dim=0) + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.reshape(-1, *([1] * (g.dim() - 1))))


def _export(model: _Stacked, i: int, world: World, subtask: Subtask, config: PpoConfig,
            ) -> Any:
    """Policy ``i`` of the stack as the SB3 policy :func:`make_policy` builds."""
    policy = make_policy(world, subtask, config, loading=True)
    policy.load_state_dict(export_state(model, i, world, subtask))
    policy.set_training_mode(False)
    return policy
