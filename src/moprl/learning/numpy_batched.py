"""The batched learner in numpy: PPO for many subtasks at once, without torch.

The same algorithm, network, features, seeds' roles and exported policy as
:mod:`moprl.learning.batched` (``PpoConfig(learner="batched")``), written out in
numpy with its gradient by hand, so that a training worker never imports torch (about
2 s of every worker's start, the larger part of a small run's wall time) and every
step is a few numpy calls instead of a graph of torch operations and autograd's
engine over it (about a third of the torch learner's time). The default preset's
learner since 0.3 (``PpoConfig().learner == "numpy"``; ``moprl train --learner
batched`` trains with the torch one).

What it computes, per policy ``k`` of the ``K`` in the stack (``F`` features, ``H``
hidden units per layer, ``B`` samples of a minibatch):

* actor: ``h = tanh(x W + b)`` per hidden layer; logits ``= h W_a + b_a +
  SCORE_GAIN * feats . score`` (the last 16 features, 4 per action, scored by 4
  shared weights) ``+ mask`` (the shield's, a constant of ``x``);
* critic: ``u = tanh(x V + c)`` per hidden layer, value ``= u V_v + c_v``;
* the first layers of the actor and the critic are one ``(F, 2H)`` product (the
  same numbers as two, one matrix product fewer);
* loss: ``-mean(min(A r, A clip(r, 1 - eps, 1 + eps))) - ent_coef * mean(entropy)
  + 0.5 * mean((R - v)^2)`` with ``r = exp(log p(a) - log p_old(a))`` and ``A``
  the advantages normalised per minibatch; its gradient by hand (below), every
  policy's clipped to norm 0.5 on its own, then Adam (eps 1e-5).

Differences from the torch learner are rounding only (float32 throughout; numpy's
``tanh``, ``exp`` and ``log``, which the pinned numerics hold to one code path on
every AVX2 CPU, :mod:`moprl.numerics`): the same seed gives another, equally good
policy (``benchmarks/README.md``, "The numpy learner"), so the learner is part of a
run's settings and a run resumes with the learner it was trained with.

Reference: Schulman et al., "Proximal Policy Optimization Algorithms", 2017; the
CleanRL single-file PPO (Huang et al., JMLR 2022) for the structure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import blas

from moprl.errors import MoprlError
from moprl.learning.config import PpoConfig, lr_fraction
from moprl.learning.curves import curve_row
from moprl.learning.features import (
    ACTION_FEATURES,
    SCORE_GAIN,
    crop_features,
    padded_distances,
    shield_mask,
)
from moprl.learning.store import SubtaskStats
from moprl.subtasks.env import SubtaskBatch
from moprl.subtasks.spec import Subtask
from moprl.world.spec import World

__all__ = ["NumpyStack", "estimate_logits", "estimate_stacked", "export_state",
           "import_state", "train_stacked"]

#: Adam's epsilon and the other SB3 PPO defaults the batched learners rely on.
ADAM_EPS = 1e-5
VF_COEF = 0.5
MAX_GRAD_NORM = 0.5
#: The per-action features at the end of a feature row (4 actions).
_TAIL = 4 * ACTION_FEATURES

F32 = NDArray[np.float32]


class NumpyStack:
    """``K`` copies of the default policy's networks in one float32 array.

    Every parameter is a view ``(K, rows, cols)`` into one ``(K, P)`` array (and its
    gradient into another), so clipping and Adam are a few passes over the whole.

    :param k: policies in the stack.
    :param n_features: ``F``.
    :param hidden: hidden units per layer (``PpoConfig.net_arch``).
    :param seeds: one seed per policy (its initial weights).
    :param shield: add the shield's mask to the logits.
    """

    def __init__(self, k: int, n_features: int, hidden: Sequence[int], seeds: Sequence[int],
                 shield: bool = False) -> None:
        if not hidden:
            raise MoprlError("the batched learner needs at least one hidden layer")
        self.k, self.n_features, self.hidden = k, n_features, tuple(int(h) for h in hidden)
        self.shield = shield
        h0, last = self.hidden[0], self.hidden[-1]
        shapes: dict[str, tuple[int, int]] = {"w0": (n_features, 2 * h0), "b0": (1, 2 * h0)}
        for j, (a, b) in enumerate(itertools.pairwise(self.hidden), start=1):
            shapes |= {f"pi_w{j}": (a, b), f"pi_b{j}": (1, b), f"vf_w{j}": (a, b),
                       f"vf_b{j}": (1, b)}
        shapes |= {"act_w": (last, 4), "act_b": (1, 4), "score": (1, ACTION_FEATURES),
                   "val_w": (last, 1), "val_b": (1, 1)}
        size = sum(r * c for r, c in shapes.values())
        self.flat = np.zeros((k, size), np.float32)
        self.grad = np.zeros((k, size), np.float32)
        self.p: dict[str, F32] = {}
        self.g: dict[str, F32] = {}
        at = 0
        for name, (r, c) in shapes.items():
            self.p[name] = self.flat[:, at:at + r * c].reshape(k, r, c)
            self.g[name] = self.grad[:, at:at + r * c].reshape(k, r, c)
            at += r * c
        for i, seed in enumerate(seeds):  # each slice from its own seed
            rng = np.random.default_rng([int(seed), 13])
            gain = math.sqrt(2)
            self.p["w0"][i, :, :h0] = _orthogonal(n_features, h0, gain, rng)
            self.p["w0"][i, :, h0:] = _orthogonal(n_features, h0, gain, rng)
            for j, (a, b) in enumerate(itertools.pairwise(self.hidden), start=1):
                self.p[f"pi_w{j}"][i] = _orthogonal(a, b, gain, rng)
                self.p[f"vf_w{j}"][i] = _orthogonal(a, b, gain, rng)
            self.p["act_w"][i] = _orthogonal(last, 4, 0.01, rng)
            self.p["val_w"][i] = _orthogonal(last, 1, 1.0, rng)

    def layers(self, part: str) -> list[tuple[F32, F32]]:
        """The ``(weight, bias)`` of each hidden layer of ``"pi"`` (the actor) or
        ``"vf"`` (the critic), as views (the first layer's half of the fused one)."""
        h0 = self.hidden[0]
        half = slice(0, h0) if part == "pi" else slice(h0, 2 * h0)
        out = [(self.p["w0"][:, :, half], self.p["b0"][:, :, half])]
        out += [(self.p[f"{part}_w{j}"], self.p[f"{part}_b{j}"])
                for j in range(1, len(self.hidden))]
        return out

    def logits(self, x: F32, mask: F32 | None = None) -> F32:
        """``x``: ``(K, B, F)`` -> action logits ``(K, B, 4)`` (the actor only).

        :param mask: the shield's mask of ``x`` if already known (``(K, B, 4)``).
        """
        h = x
        for w, b in self.layers("pi"):
            h = _tanh_affine(h, w, b)
        return self._head(h, x, mask)

    def _head(self, h: F32, x: F32, mask: F32 | None) -> F32:
        k, n = x.shape[0], x.shape[1]
        feats = x[:, :, -_TAIL:].reshape(k, n * 4, ACTION_FEATURES)
        score = np.matmul(feats, (SCORE_GAIN * self.p["score"]).transpose(0, 2, 1))
        out: F32 = np.matmul(h, self.p["act_w"])
        out += self.p["act_b"]
        out += score.reshape(k, n, 4)
        if self.shield:
            out += mask if mask is not None else self.mask(x)
        return out

    def mask(self, x: F32) -> F32:
        """The shield's mask of ``x`` (``(K, B, 4)``)."""
        k, n = x.shape[0], x.shape[1]
        return shield_mask(x[:, :, -_TAIL:].reshape(k, n, 4, ACTION_FEATURES))

    def forward(self, x: F32, mask: F32 | None = None) -> tuple[F32, F32, list[F32]]:
        """``x``: ``(K, B, F)`` -> logits ``(K, B, 4)``, values ``(K, B)`` and what
        :meth:`~moprl.learning.numpy_batched.NumpyStack.backward` needs (every layer's
        output, the fused first one whole)."""
        first = _tanh_affine(x, self.p["w0"], self.p["b0"])
        h0 = self.hidden[0]
        pi, vf = [first], [first]
        h, u = first[:, :, :h0], first[:, :, h0:]
        for j in range(1, len(self.hidden)):
            h = _tanh_affine(h, self.p[f"pi_w{j}"], self.p[f"pi_b{j}"])
            u = _tanh_affine(u, self.p[f"vf_w{j}"], self.p[f"vf_b{j}"])
            pi.append(h)
            vf.append(u)
        logits = self._head(h, x, mask)
        values = np.matmul(u, self.p["val_w"])
        values += self.p["val_b"]
        return logits, values[:, :, 0], pi + vf[1:]

    def backward(self, x: F32, acts: list[F32], g_logits: F32, g_values: F32) -> None:
        """Write the gradient of the loss into ``grad``, from the loss's gradient
        with respect to the logits and the values (``(K, B, 4)``, ``(K, B)``) and
        :meth:`~moprl.learning.numpy_batched.NumpyStack.forward`'s layer outputs for ``x``."""
        n_hidden, g, h0 = len(self.hidden), self.g, self.hidden[0]
        pi, vf = acts[:n_hidden], [acts[0], *acts[n_hidden:]]
        k, n = x.shape[0], x.shape[1]
        # the heads
        h_last = pi[-1] if n_hidden > 1 else pi[0][:, :, :h0]
        u_last = vf[-1] if n_hidden > 1 else vf[0][:, :, h0:]
        np.matmul(h_last.transpose(0, 2, 1), g_logits, out=g["act_w"])
        np.sum(g_logits, axis=1, keepdims=True, out=g["act_b"])
        feats = x[:, :, -_TAIL:].reshape(k, n * 4, ACTION_FEATURES)
        np.matmul(g_logits.reshape(k, 1, n * 4), feats, out=g["score"])
        g["score"] *= np.float32(SCORE_GAIN)
        gv = g_values[:, :, None]
        np.matmul(u_last.transpose(0, 2, 1), gv, out=g["val_w"])
        np.sum(gv, axis=1, keepdims=True, out=g["val_b"])
        g_h = np.matmul(g_logits, self.p["act_w"].transpose(0, 2, 1))
        g_u = gv * self.p["val_w"].transpose(0, 2, 1)
        # the hidden layers above the first, actor and critic
        for j in range(n_hidden - 1, 0, -1):
            for part, outs, grad_out in (("pi", pi, g_h), ("vf", vf, g_u)):
                below = outs[j - 1]
                below = below if j > 1 else (below[:, :, :h0] if part == "pi"
                                             else below[:, :, h0:])
                gz = _tanh_grad(outs[j], grad_out)
                np.matmul(below.transpose(0, 2, 1), gz, out=g[f"{part}_w{j}"])
                np.sum(gz, axis=1, keepdims=True, out=g[f"{part}_b{j}"])
                back = np.matmul(gz, self.p[f"{part}_w{j}"].transpose(0, 2, 1))
                if part == "pi":
                    g_h = back
                else:
                    g_u = back
        # the fused first layer
        first = acts[0]
        gz0 = _tanh_grad(first, np.concatenate([g_h, g_u], axis=2))
        np.matmul(x.transpose(0, 2, 1), gz0, out=g["w0"])
        np.sum(gz0, axis=1, keepdims=True, out=g["b0"])


class _Adam:
    """Adam (Kingma & Ba, ICLR 2015) over a stack's flat parameters, no weight decay,
    each policy's gradient clipped to norm ``max_norm`` on the way in (as SB3 clips
    before its optimiser steps): with ``g`` the clipped gradient,
    ``m <- b1 m + (1 - b1) g``, ``v <- b2 v + (1 - b2) g^2``,
    ``p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)``.

    :param stack: the parameters (its ``flat``) and their gradient (``grad``).
    :param lr: step size.
    :param eps: the denominator's epsilon.
    :param max_norm: the most a policy's gradient norm may be.
    :param betas: decay rates of the first and second moments.
    """

    def __init__(self, stack: NumpyStack, lr: float, eps: float, max_norm: float,
                 betas: tuple[float, float] = (0.9, 0.999)) -> None:
        self.stack, self.lr, self.eps, self.betas = stack, lr, eps, betas
        self.max_norm = max_norm
        self.m = np.zeros_like(stack.flat)
        self.v = np.zeros_like(stack.flat)
        self.tmp = np.zeros_like(stack.flat)
        self.t = 0
        self.rows = [tuple(a[i] for a in (stack.flat, stack.grad, self.m, self.v, self.tmp))
                     for i in range(stack.flat.shape[0])]

    def step(self) -> None:
        self.t += 1
        b1, b2 = self.betas
        most, tiny, one = np.float32(self.max_norm), np.float32(1e-6), np.float32(1.0)
        root = math.sqrt(1 - b2 ** self.t)  # p -= lr/bc1/root * m / (sqrt(v) + eps*root)
        eps = np.float32(self.eps * root)
        rate = -self.lr / (1 - b1 ** self.t) * root
        # one policy's row at a time: its five rows stay in a core's cache, and every
        # call sees a row of the same length wherever the policy sits in the stack, so
        # its steps do not depend on its group (BLAS's scal and axpy: one pass each);
        # the squared gradient serves both the row's norm (float32, numpy's pairwise
        # sum) and its second moment
        for p, g, m, v, tmp in self.rows:
            np.multiply(g, g, out=tmp)
            c = float(min(most / (np.sqrt(tmp.sum()) + tiny), one))
            blas.sscal(b1, m)
            blas.saxpy(g, m, a=(1 - b1) * c)
            blas.sscal(b2, v)
            blas.saxpy(tmp, v, a=(1 - b2) * c * c)
            np.sqrt(v, out=tmp)
            tmp += eps
            np.divide(m, tmp, out=tmp)
            blas.saxpy(tmp, p, a=rate)


def _tanh_affine(x: F32, w: F32, b: F32) -> F32:
    """``tanh(x @ w + b)`` per stack slice, in the product's array (no temporaries;
    the same numbers as the expression)."""
    z: F32 = np.matmul(x, w)
    z += b
    return np.tanh(z, out=z)


def _tanh_grad(h: F32, grad: F32) -> F32:
    """``grad * (1 - h * h)``, the gradient through ``h = tanh(z)`` with respect to
    ``z``, in one new array (the same numbers as the expression)."""
    out: F32 = np.multiply(h, h)
    np.subtract(np.float32(1.0), out, out=out)
    out *= grad
    return out


def _orthogonal(rows: int, cols: int, gain: float, rng: np.random.Generator) -> F32:
    """An orthogonal ``(rows, cols)`` matrix times ``gain`` (as ``nn.init.orthogonal_``
    on the transposed SB3 weight), drawn from ``rng``."""
    a = rng.standard_normal((max(rows, cols), min(rows, cols)))
    q, r = np.linalg.qr(a)
    q = q * np.sign(np.diagonal(r))
    m = q if rows >= cols else q.T
    out: F32 = (gain * m[:rows, :cols]).astype(np.float32)
    return out


def _log_softmax(logits: F32) -> tuple[F32, F32]:
    """Log-probabilities and probabilities over the last axis."""
    shifted = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(shifted)
    total = e.sum(axis=-1, keepdims=True)
    return shifted - np.log(total), e / total


def ppo_loss_grad(logits: F32, values: F32, actions: NDArray[np.int64], old_logp: F32,
                  advantages: F32, returns: F32, clip_range: float, ent_coef: float,
                  ) -> tuple[F32, F32, F32]:
    """The PPO loss of each policy and its gradient with respect to the logits and the
    values (what :meth:`~moprl.learning.numpy_batched.NumpyStack.backward` takes), for
    one minibatch.

    The loss of policy ``k`` is ``-mean(min(A r, A clip(r, 1 - c, 1 + c))) - ent_coef
    * mean(H) + 0.5 * mean((R - v)^2)``, ``A`` the advantages normalised over the
    minibatch (``std`` with Bessel's correction, ``+ 1e-8``), ``r = exp(log p(a) -
    log p_old(a))``, ``H`` the entropy. Its gradient: ``d/d log p(a) = -A r [A r <=
    A clip(r)] / B`` (the clipped branch is flat where it is the smaller),
    ``d/d log p_j = ent_coef p_j (log p_j + 1) / B`` for the entropy, through the
    log-softmax ``g - p sum(g)``; ``d/dv = (v - R) / B`` (``2 * 0.5``).

    :param logits: ``(K, B, 4)``.
    :param values: ``(K, B)``.
    :param actions: ``(K, B)`` the actions taken.
    :param old_logp: ``(K, B)`` their log-probabilities when taken.
    :param advantages: ``(K, B)``, before normalisation.
    :param returns: ``(K, B)``.
    :param clip_range: PPO's ``c``.
    :param ent_coef: the entropy bonus.
    :return: ``(3, K)`` policy loss, value loss and mean entropy; the gradients with
        respect to the logits ``(K, B, 4)`` and the values ``(K, B)``.
    """
    n = logits.shape[1]
    logp_all, p = _log_softmax(logits)
    logp = np.take_along_axis(logp_all, actions[..., None], axis=-1)[..., 0]
    entropy = -(p * logp_all).sum(axis=-1)
    a = (advantages - advantages.mean(axis=1, keepdims=True)) \
        / (advantages.std(axis=1, ddof=1, keepdims=True) + np.float32(1e-8))
    ratio = np.exp(logp - old_logp)
    unclipped = a * ratio
    clipped = a * np.clip(ratio, np.float32(1 - clip_range), np.float32(1 + clip_range))
    surrogate = np.minimum(unclipped, clipped)
    err = values - returns
    losses = np.stack([-surrogate.mean(axis=1), (err * err).mean(axis=1),
                       entropy.mean(axis=1)])
    scale = np.float32(1.0 / n)
    g_logp = np.where(unclipped <= clipped, -unclipped * scale, np.float32(0.0))
    g_all = p * (logp_all + np.float32(1.0)) * np.float32(ent_coef / n)
    np.put_along_axis(g_all, actions[..., None],
                      np.take_along_axis(g_all, actions[..., None], axis=-1)
                      + g_logp[..., None], axis=-1)
    g_logits = g_all - p * g_all.sum(axis=-1, keepdims=True)
    g_values = err * np.float32(2 * VF_COEF / n)
    return losses.astype(np.float32), g_logits.astype(np.float32), g_values.astype(np.float32)


def gae_returns(rewards: F32, values: F32, starts: F32, last_values: F32, last_dones: F32,
                gamma: float, lam: float) -> tuple[F32, F32]:
    """Generalised advantage estimates and returns of one rollout, as
    :func:`moprl.learning.batched.gae_returns` (the computation of stable-baselines3's
    ``RolloutBuffer.compute_returns_and_advantage``), in float32 numpy.

    :return: advantages and returns (``advantages + values``), shape ``(T, ...)``.
    """
    t = rewards.shape[0]
    adv = np.zeros_like(rewards)
    gae = np.zeros_like(last_values)
    g, gl = np.float32(gamma), np.float32(gamma * lam)
    for step in reversed(range(t)):
        nonterminal = np.float32(1.0) - (last_dones if step == t - 1 else starts[step + 1])
        nxt = last_values if step == t - 1 else values[step + 1]
        delta = rewards[step] + g * nxt * nonterminal - values[step]
        gae = delta + gl * nonterminal * gae
        adv[step] = gae
    return adv, adv + values


def train_stacked(world: World, subtasks: Sequence[Subtask], steps: int, seeds: Sequence[int],
                  config: PpoConfig,
                  report: Callable[[str, int, int, int], None] | None = None,
                  curves: list[list[dict[str, float]]] | None = None,
                  init: Sequence[Mapping[str, NDArray[np.float32]] | None] | None = None,
                  ) -> NumpyStack:
    """Train one policy per subtask in one stack: slice ``i`` is subtask ``i``'s
    policy (:func:`export_state` gives its SB3 weights).

    :param world: the world.
    :param subtasks: the subtasks (crops of one shape).
    :param steps: training budget per subtask (environment steps).
    :param seeds: one seed per subtask (weights, environments, actions, minibatches).
    :param config: hyper-parameters (``action_features`` on, ``crop_features`` off).
    :param report: called after each rollout with (subtask, steps, episodes, successes).
    :param curves: if given, one list per subtask receives a row per rollout
        (:data:`moprl.learning.curves.COLUMNS`); recording changes no number.
    :param init: per subtask, weights to start from (a stored policy's state dict, as
        :func:`export_state` gives it) instead of a fresh initialisation.
    """
    if not config.action_features or config.crop_features:
        raise MoprlError("the batched learner needs action features and no one-hot crop")
    shapes = {s.area[2:] for s in subtasks}
    if len(shapes) != 1:
        raise MoprlError("the batched learner trains subtasks with crops of one shape")
    k, e, t = len(subtasks), config.n_envs, config.n_steps
    rewards = replace(config.rewards, gamma=config.gamma)
    envs = [SubtaskBatch(world, s, e, seed=sd, max_steps=config.max_steps, rewards=rewards)
            for s, sd in zip(subtasks, seeds, strict=True)]
    for env in envs:
        env.reset()
    dist_rows = np.repeat(np.stack([padded_distances(world, s) for s in subtasks]), e, axis=0)
    rngs = [np.random.default_rng([int(sd), 7]) for sd in seeds]

    def features() -> F32:  # every env slot's observation -> (K, E, F)
        obs = np.concatenate([env.observe() for env in envs])
        f = crop_features(obs, num_codes=config.codes, radius=config.window,
                          distance=dist_rows, shield=config.shield)
        return f.reshape(k, e, -1)

    obs_now = features()
    n_feat = obs_now.shape[-1]
    model = NumpyStack(k, n_feat, config.net_arch, seeds, config.shield)
    for i, state in enumerate(init or []):
        if state is not None:
            import_state(model, i, state)
    optim = _Adam(model, lr=config.learning_rate, eps=ADAM_EPS, max_norm=MAX_GRAD_NORM)
    n_rollouts = max(1, math.ceil(steps / (e * t))) if steps > 0 else 0
    batch = min(config.batch_size, e * t)
    episodes = np.zeros(k, dtype=np.int64)
    successes = np.zeros(k, dtype=np.int64)
    gamma, lam = config.gamma, config.gae_lambda
    last_done = np.ones((k, e), np.float32)  # every slot starts an episode
    ep_return = np.zeros((k, e), dtype=np.float64)  # the running training return per slot
    rows = np.arange(k)[:, None]
    for rollout in range(n_rollouts):
        roll_eps = np.zeros(k, dtype=np.int64)
        roll_succ = np.zeros(k, dtype=np.int64)
        roll_ret = np.zeros(k, dtype=np.float64)
        losses = np.zeros((3, k), np.float64)  # policy, value, entropy: summed
        n_mb = 0
        optim.lr = config.learning_rate * lr_fraction(config, rollout, n_rollouts)
        buf_obs = np.zeros((t, k, e, n_feat), np.float32)
        buf_mask = np.zeros((t, k, e, 4), np.float32)
        buf_act = np.zeros((t, k, e), np.int64)
        buf_logp = np.zeros((t, k, e), np.float32)
        buf_val = np.zeros((t, k, e), np.float32)
        buf_rew = np.zeros((t, k, e), np.float32)
        buf_start = np.zeros((t, k, e), np.float32)  # the step starts a new episode
        starts = last_done
        for step in range(t):
            mask = model.mask(obs_now) if config.shield else np.zeros((k, e, 4), np.float32)
            logits, values, _ = model.forward(obs_now, mask)
            noise = np.stack([g.gumbel(size=(e, 4)) for g in rngs])
            actions = (logits + noise).argmax(axis=-1)  # Gumbel-max: a sample per policy
            logp_all, _ = _log_softmax(logits)
            logp = np.take_along_axis(logp_all, actions[..., None], axis=-1)[..., 0]
            rew = np.zeros((k, e), dtype=np.float64)
            done = np.zeros((k, e), dtype=bool)
            trunc = np.zeros((k, e), dtype=bool)
            reached = np.zeros((k, e), dtype=bool)
            for i, env in enumerate(envs):
                res = env.step(actions[i].astype(np.int64))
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
            r = rew.astype(np.float32)
            if trunc.any():  # bootstrap truncated episodes with V(last observation)
                _, v, _ = model.forward(features())
                r[trunc] += np.float32(gamma) * v[trunc]
            for i, env in enumerate(envs):
                if done[i].any():
                    env.reset(indices=done[i])
            buf_obs[step], buf_mask[step], buf_act[step] = obs_now, mask, actions
            buf_logp[step], buf_val[step], buf_rew[step] = logp, values, r
            buf_start[step] = starts
            starts = done.astype(np.float32)
            obs_now = features()
        last_done = starts
        _, last_val, _ = model.forward(obs_now)
        adv, ret = gae_returns(buf_rew, buf_val, buf_start, last_val, last_done, gamma, lam)
        f_obs, f_mask, f_act, f_logp, f_adv, f_ret = (
            _by_policy(x) for x in (buf_obs, buf_mask, buf_act, buf_logp, adv, ret))
        for _ in range(config.n_epochs):
            order = np.stack([g.permutation(t * e) for g in rngs])
            for lo in range(0, t * e, batch):
                mb = order[:, lo:lo + batch]
                x = f_obs[rows, mb]
                logits, values, acts = model.forward(x, f_mask[rows, mb])
                mb_losses, g_logits, g_values = ppo_loss_grad(
                    logits, values, f_act[rows, mb], f_logp[rows, mb], f_adv[rows, mb],
                    f_ret[rows, mb], config.clip_range, config.ent_coef)
                if curves is not None:
                    losses += mb_losses
                    n_mb += 1
                model.backward(x, acts, g_logits, g_values)
                optim.step()  # clips each policy's gradient, then steps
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


def _by_policy(x: NDArray[Any]) -> NDArray[Any]:
    """A rollout buffer ``(T, K, E, ...)`` as ``(K, T * E, ...)`` (each policy's samples
    in the torch learner's order)."""
    t, k, e = x.shape[:3]
    return np.ascontiguousarray(x.transpose(1, 0, 2, *range(3, x.ndim))).reshape(
        k, t * e, *x.shape[3:])


def estimate_stacked(model: NumpyStack, world: World, subtasks: Sequence[Subtask],
                     episodes: int, seeds: Sequence[int], deterministic: Sequence[bool],
                     config: PpoConfig, slices: Sequence[int] | None = None,
                     ) -> list[SubtaskStats]:
    """:func:`~moprl.learning.ppo.estimate` for every policy of a stack at once
    (:func:`estimate_logits` with the stack's actor).

    :param model: the trained stack (slice ``i``: ``subtasks[i]``, or ``slices[i]``).
    :param world: the world.
    :param subtasks: the subtasks.
    :param episodes: episodes per subtask.
    :param seeds: one seed per subtask (episodes and action sampling).
    :param deterministic: per subtask, greedy instead of sampled actions.
    :param config: the hyper-parameters (step cap, window, codes).
    :param slices: the model slice of each subtask (default: ``0, 1, ...``).
    :return: one estimate per subtask.
    """
    return estimate_logits(model.logits, model.k, world, subtasks, episodes, seeds,
                           deterministic, config, slices)


def estimate_logits(logits_of: Callable[[F32], NDArray[np.floating[Any]]], k_model: int,
                    world: World, subtasks: Sequence[Subtask], episodes: int,
                    seeds: Sequence[int], deterministic: Sequence[bool], config: PpoConfig,
                    slices: Sequence[int] | None = None) -> list[SubtaskStats]:
    """Estimate every policy of a stack at once, given the stack's actor: ``episodes``
    episodes of each subtask (``SubtaskBatch`` seeded with its seed, as
    :func:`~moprl.learning.ppo.estimate` does), each step one batched call of
    ``logits_of`` on the features of the unfinished episodes of all subtasks (rows of
    slice ``i`` padded with zeros to the longest); sampled actions by Gumbel-max from a
    numpy Generator per subtask, greedy ones the logits' argmax. Both batched learners
    estimate with it.

    :param logits_of: ``(K, B, F)`` float32 features -> ``(K, B, 4)`` logits.
    :param k_model: ``K``, the policies in the stack.
    :param world: the world.
    :param subtasks: the subtasks.
    :param episodes: episodes per subtask.
    :param seeds: one seed per subtask (episodes and action sampling).
    :param deterministic: per subtask, greedy instead of sampled actions.
    :param config: the hyper-parameters (step cap, window, codes, shield).
    :param slices: the stack slice of each subtask (default: ``0, 1, ...``): a part of
        the stack estimated alone gives each policy the numbers it gets with all.
    :return: one estimate per subtask, as ``estimate`` returns it.
    """
    k = len(subtasks)
    rows = list(range(k)) if slices is None else [int(i) for i in slices]
    if len(rows) != k:
        raise ValueError("one model slice per subtask")
    row_of = np.asarray(rows)
    batches = [SubtaskBatch(world, s, episodes, seed=sd, max_steps=config.max_steps)
               for s, sd in zip(subtasks, seeds, strict=True)]
    for b in batches:
        b.reset()
    rngs = [np.random.default_rng([int(sd), 11]) for sd in seeds]
    dist = np.stack([padded_distances(world, s) for s in subtasks])
    active = np.ones((k, episodes), dtype=bool)
    success = np.zeros((k, episodes), dtype=bool)
    steps = np.zeros((k, episodes), dtype=np.int64)
    actions = np.zeros(episodes, dtype=np.int64)
    while active.any():
        live = [np.flatnonzero(a) for a in active]
        counts = np.array([x.size for x in live])
        owner = np.repeat(np.arange(k), counts)
        slot = np.concatenate([np.arange(c) for c in counts])
        obs = np.concatenate([b.view.observe(b.core, x) for b, x in zip(batches, live,
                                                                         strict=True)])
        feats = crop_features(obs, num_codes=config.codes, radius=config.window,
                              distance=dist[owner], shield=config.shield)
        padded = np.zeros((k_model, int(counts.max()), feats.shape[1]), np.float32)
        padded[row_of[owner], slot] = feats  # padding rows are ignored
        logits = logits_of(padded)
        for i, (b, x) in enumerate(zip(batches, live, strict=True)):
            if not x.size:
                continue
            lg: NDArray[np.floating[Any]] = logits[rows[i], :x.size]
            if not deterministic[i]:
                lg = lg + rngs[i].gumbel(size=lg.shape)
            actions[:] = 0
            actions[x] = lg.argmax(axis=1)
            res = b.step(actions, active[i])
            done = res.done & active[i]
            success[i] |= res.reached & active[i]
            steps[i, done] = b.core.steps[done]
            active[i] &= ~done
    return [SubtaskStats.from_episodes(success[i], steps[i], deterministic[i],
                                       config.max_steps) for i in range(k)]


def _named(model: NumpyStack, i: int) -> dict[str, F32]:
    """Policy ``i``'s parameters under the SB3 policy's state-dict keys (weights
    transposed to SB3's ``(out, in)``)."""
    state: dict[str, F32] = {}
    for part, net in (("pi", "policy_net"), ("vf", "value_net")):
        for j, (w, b) in enumerate(model.layers(part)):
            state[f"mlp_extractor.inner.{net}.{2 * j}.weight"] = w[i].T
            state[f"mlp_extractor.inner.{net}.{2 * j}.bias"] = b[i, 0]
    state["action_net.score"] = model.p["score"][i, 0]
    state["action_net.linear.weight"] = model.p["act_w"][i].T
    state["action_net.linear.bias"] = model.p["act_b"][i, 0]
    state["value_net.weight"] = model.p["val_w"][i].T
    state["value_net.bias"] = model.p["val_b"][i, 0]
    return state


def export_state(model: NumpyStack, i: int, world: World, subtask: Subtask,
                 ) -> dict[str, F32]:
    """Policy ``i`` of the stack as the state dict (numpy arrays) of the SB3 policy
    :func:`~moprl.learning.ppo.make_policy` builds: what a run stores, loadable by
    the torch side unchanged."""
    dist = padded_distances(world, subtask)
    state: dict[str, F32] = {f"{part}features_extractor.distance": dist.copy()
                             for part in ("", "pi_", "vf_")}
    state |= {key: np.ascontiguousarray(v, dtype=np.float32)
              for key, v in _named(model, i).items()}
    return state


def import_state(model: NumpyStack, i: int, state: Mapping[str, NDArray[np.float32]]) -> None:
    """Set policy ``i`` of the stack from a stored policy's state dict (the inverse of
    :func:`export_state`; the batched learners' weights are the same SB3 policy, so
    either learner's stored policies continue here)."""
    for key, view in _named(model, i).items():
        view[...] = np.asarray(state[key], dtype=np.float32).reshape(view.shape)
