"""PPO for one subtask (stable-baselines3) and batched estimation of its policy.

Policy (default, :class:`ActionScorerPolicy`): SB3's actor-critic on the features
of :class:`OneHotCrop`: the one-hot agent-centred 5 x 5 window and, per action,
four numbers computed from the crop and the subtask's static map (risk of meeting
an obstacle, progress in obstacle-free distance to the goal, blocked by a wall,
leaving the area). The action head adds to the MLP's logits one score per action
from that action's features with weights shared by the four actions. Training
runs on :class:`~moprl.learning.vecenv.SubtaskVecEnv` with the reward
:data:`~moprl.subtasks.env.DEFAULT_REWARDS` (goal +1, collision -1, leaving -1, step -0.01, plus
potential-based shaping 0.3 x (gamma phi(s') - phi(s)), phi = -distance to the
goal, zero after reaching the goal: Ng, Harada & Russell, ICML 1999; failure
transitions get no shaping term, so a failure earns exactly its penalty and
success is always preferred). After training, greedy and sampled execution are
compared on 300 held-apart episodes each and the better one is estimated and
used by the controller (:func:`pick_mode`).

Rollouts: 16 parallel episodes x 16 steps (256 samples per update, about 20
updates in 5,000 steps), minibatches of 64, 10 epochs, learning rate 2e-3 falling
linearly over the rollouts (the last update uses 1/20 of it at 5,000 steps),
gamma 0.99. Torch uses one thread per worker process.

What each lever gave (four-room small set, 5,000 steps, 600 estimation episodes;
"mean/worst" = mean and worst subtask success; seeds as noted):

- earlier learner (one-hot crop + window, thesis rewards, sampled): 0.77-0.91,
  about 8% of runs collapsed to <= 0.1;
- the rollouts above instead of SB3's 1 x 2,048: 0.83 -> 0.92 (six subtasks);
  window radius 1 / 2 / 3: 0.84 / 0.89 / 0.75; gamma 0.99 over 0.97;
- shaping 0.1 with the crop: no collapse in 60 runs, 0.90-0.92 (worst 0.81);
- + the per-action features in the MLP input only (seeds 0-2): 0.918-0.926
  sampled, 0.941-0.949 greedy, worst 0.80;
- + the shared action scorer, gain 1 / 5 / 20 (r2's six subtasks, seeds 0-2):
  worst 0.84 / 0.84 / 0.89; larger collision penalties (-3, -5) taught waiting
  at walls (collapses to 0); clip 0.4 or 8-step rollouts: collapses; no entropy
  bonus: worse;
- + dropping the one-hot crop (window and action features only): r2 subtasks
  0.963-0.976 (worst 0.91); all 20, seeds 0-4: 0.961-0.976 best-of-modes,
  one subtask 0.57 (seed 0) and one 0.89 (seed 4); gain 40: collapses (0.03);
- shaping 0.3: 0.973-0.980 best-of-modes, worst 0.858 (seed 0), 0.915-0.950 on
  seeds 1-4. Greedy alone can loop (0.00 seen), which the per-subtask mode
  choice catches;
- room subtasks with their other waypoints excluded, same learner: 0.911-0.976,
  one collapse (d1->d2, seed 3, 0.000: it learned to step out of its start door,
  which pure potential shaping pays -1 + 0.3 x 8 = +1.4 at once);
- no shaping on failure transitions: 0.978-0.982, worst 0.892 (seed 2), no
  collapse in 100 runs; that run 0.997. With the batched learner (same algorithm,
  another random stream): 0.968-0.982, worst 0.823 (g->d4, seed 2: its last
  updates undid a good policy, 0.83 sampled and 0.00 greedy);
- the step size falling linearly to 1/20 over the rollouts (the default, both
  learners): seeds 0-4 0.979-0.983, worst 0.918; seeds 5-9 0.972-0.982, worst
  0.908 (batched learner); that run 0.993 greedy.
- the risk shield (``PpoConfig.shield``; on by default since 0.2, the figures above
  are without it). Found by training to 0.995 without it (seed 1: 620,000
  steps, 7 subtasks at their 50,000-step cap, worst 0.988) and replaying the capped
  subtasks' greedy policies for 20,000 episodes each: every failure a collision,
  40-70% of them into a cell an obstacle held (risk 0: the one-step risk ignored a
  neighbour taking the vacated cell), the rest a move of risk 0.25-0.5 taken for
  progress while a risk-free one existed (a state too rare for PPO to correct).
  The occupied-cell risk alone: 560,000 steps, 4 at the cap, worst 0.992; with the
  mask too: 105,000 steps, none at the cap, worst 0.997. As finally built (leaving
  also masked), seeds 0-4 at the thesis's 5,000 steps: 0.9993-0.9999, worst
  0.995 (without: 0.979-0.983, worst 0.918), task 5 measured 0.993-0.997 (without:
  0.84-0.88), training no slower (6-7 s).

The thesis's setup stays available as ``PpoConfig.preset("thesis")``
(``moprl train --preset thesis``): the text's rewards (+1 / -1 / -1 / -0.03), the
one-hot crop and window, no action features, sampled execution.

Reference: Schulman et al., "Proximal Policy Optimization Algorithms", 2017;
Raffin et al., "Stable-Baselines3", JMLR 2021; Ng, Harada & Russell, "Policy
invariance under reward transformations", ICML 1999.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from torch import nn

from moprl import numerics
from moprl.defaults import SUBTASK_STEPS
from moprl.learning.blas import use_openblas
from moprl.learning.config import PpoConfig, lr_fraction
from moprl.learning.curves import curve_row
from moprl.learning.features import (
    ACTION_FEATURES,
    MASKED,
    SCORE_GAIN,
    crop_distances,
    crop_features,
)
from moprl.learning.store import SubtaskStats, greedy_wins
from moprl.learning.vecenv import BatchVecEnv, SubtaskVecEnv
from moprl.subtasks.env import (
    NUM_CODES,
    SubtaskBatch,
)
from moprl.subtasks.spec import Subtask
from moprl.world.spec import Cell, World

numerics.configure_torch()  # pinned numerics: one torch thread, no oneDNN


class OneHotCrop(BaseFeaturesExtractor):
    """One-hot codes of every crop cell, an agent-centred window and, optionally,
    four features per action.

    Features: the one-hot crop (where things are in the area) and the one-hot
    ``(2r+1) x (2r+1)`` window around the agent, walls beyond the crop (what is
    next to the agent, the same pattern wherever it stands). With ``distance``
    (the obstacle-free distance of every crop cell to the goal), per action
    (up, right, down, left) also: the *risk*, the probability that the target
    cell holds an obstacle after the obstacles' move (an obstacle there with no
    free neighbour stays; one next to it enters with 1 / its number of free
    neighbours; summed, capped at 1); the *progress*, the target's distance
    decrease, clipped to [-1, 1]; *blocked* (a wall: the agent stays); *leave*
    (the target is outside the crop or an excluded cell: the episode fails). All are fixed
    functions of the observation and of the subtask's static map, so a small
    network learns obstacle avoidance and the way to the goal once instead of
    once per cell.

    :param observation_space: the crop's Box space.
    :param num_codes: number of cell codes.
    :param radius: window radius ``r`` (0 disables the window).
    :param distance: row-major distances to the goal of the crop's cells
        (``inf`` where unreachable), or ``None`` for no action features.
    :param crop: include the one-hot crop (``False``: only the window and the
        action features).
    :param shield: the shield's risk (:func:`~moprl.learning.features.crop_features`);
        the policy's action head (:class:`ActionScorerPolicy`) then masks the risky
        moves.
    """

    def __init__(self, observation_space: spaces.Box, num_codes: int = NUM_CODES,
                 radius: int = 2, distance: Sequence[float] | None = None,
                 crop: bool = True, shield: bool = False) -> None:
        h, w = observation_space.shape
        window = (2 * radius + 1) ** 2 if radius > 0 else 0
        extra = 4 * ACTION_FEATURES if distance is not None else 0
        cells = h * w if crop else 0
        super().__init__(observation_space, features_dim=(cells + window) * num_codes + extra)
        self.crop = crop
        self.num_codes = num_codes
        self.radius = radius
        self.action_features = distance is not None
        self.shield = shield and self.action_features
        if distance is not None:
            d = torch.as_tensor(np.asarray(distance, dtype=np.float32).reshape(h, w))
            far = float(d[torch.isfinite(d)].max()) + 1.0 if torch.isfinite(d).any() else 1.0
            d = torch.where(torch.isfinite(d), d, torch.full_like(d, far))
            self.register_buffer("distance", nn.functional.pad(d, (1, 1, 1, 1), value=far + 1))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        dist: torch.Tensor | None = self.distance if self.action_features else None  # type: ignore[assignment]
        return torch.from_numpy(crop_features(
            observations.detach().numpy().astype(np.int64), num_codes=self.num_codes,
            radius=self.radius, distance=None if dist is None else dist.numpy(),
            crop=self.crop, shield=self.shield))


def shield_logits(feats: torch.Tensor) -> torch.Tensor:
    """The shield's mask as logits to add: :data:`MASKED` for every move whose chance
    of failing at once (its risk; 1 for a move that leaves the area) is above the
    least among the four, 0 for the others; at least one move always stays open.

    :param feats: ``(..., 4, ACTION_FEATURES)`` per-action features (risk first,
        leave last).
    :return: ``(..., 4)``.
    """
    fail = torch.maximum(feats[..., 0], feats[..., 3])
    least = fail.min(dim=-1, keepdim=True).values
    return torch.where(fail > least + 1e-6, MASKED, 0.0)


class _SkipMlpExtractor(nn.Module):
    """SB3's MLP extractor whose actor latent also carries the last ``skip`` input
    features unchanged (the per-action features, for :class:`_ActionScorer`)."""

    def __init__(self, feature_dim: int, net_arch: Any, activation_fn: type[nn.Module],
                 skip: int, device: torch.device | str) -> None:
        super().__init__()
        self.inner = MlpExtractor(feature_dim, net_arch, activation_fn, device)
        self.skip = skip
        self.latent_dim_pi = self.inner.latent_dim_pi + skip
        self.latent_dim_vf = self.inner.latent_dim_vf

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.inner.forward_actor(features), features[:, -self.skip:]], dim=1)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.inner.forward_critic(features)
        return out


class _ActionScorer(nn.Module):
    """Action logits: a linear map of the MLP latent plus one score per action from
    that action's own features, with weights shared by the four actions (moving
    up next to an obstacle is as bad as moving left next to one)."""

    def __init__(self, latent: int, per_action: int, n_actions: int = 4,
                 gain: float = SCORE_GAIN, shield: bool = False) -> None:
        super().__init__()
        self.gain = gain
        self.latent = latent
        self.shape = (n_actions, per_action)
        self.shield = shield
        self.linear = nn.Linear(latent, n_actions)
        self.score = nn.Parameter(torch.zeros(per_action))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = x[:, self.latent:].reshape(-1, *self.shape)
        out: torch.Tensor = self.linear(x[:, :self.latent]) + feats @ (self.gain * self.score)
        if self.shield:
            out = out + shield_logits(feats)
        return out


class ActionScorerPolicy(ActorCriticPolicy):
    """SB3's actor-critic policy with :class:`_ActionScorer` as the action head: the
    per-action features at the end of :class:`OneHotCrop`'s output score each
    action directly, next to the MLP (same PPO, same value network). It takes the
    arguments of :class:`~stable_baselines3.common.policies.ActorCriticPolicy`.
    """

    def _build_mlp_extractor(self) -> None:
        extractor = _SkipMlpExtractor(self.features_dim, self.net_arch, self.activation_fn,
                                      4 * ACTION_FEATURES, self.device)
        self.mlp_extractor = extractor  # type: ignore[assignment]

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)
        extractor = self.mlp_extractor
        assert isinstance(extractor, _SkipMlpExtractor)
        shield = bool(getattr(self.features_extractor, "shield", False))
        self.action_net = _ActionScorer(extractor.inner.latent_dim_pi, ACTION_FEATURES,
                                        shield=shield)
        if self.ortho_init:
            self.action_net.linear.apply(partial(self.init_weights, gain=0.01))
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


def observation_space(subtask: Subtask) -> spaces.Box:
    """The crop space of a subtask."""
    _, _, w, h = subtask.area
    return spaces.Box(0, NUM_CODES - 1, (h, w), dtype=np.uint8)


def extractor_kwargs(world: World, subtask: Subtask, config: PpoConfig,
                     avoid: frozenset[Cell] = frozenset(), *, loading: bool = False,
                     ) -> dict[str, Any]:
    """Keyword arguments of :class:`OneHotCrop` for a subtask under ``config``.

    :param loading: the weights are loaded next, and with them the distance map the
        policy was trained with (a buffer of the state dict), so a placeholder of the
        crop's size stands in for it (computing it builds the world's tables: about
        10 ms a policy).
    """
    out: dict[str, Any] = {"radius": config.window, "crop": config.crop_features,
                           "num_codes": config.codes}
    if config.action_features:
        _, _, w, h = subtask.area
        out["distance"] = [0.0] * (w * h) if loading else crop_distances(world, subtask, avoid)
        if config.shield:
            out["shield"] = True
    return out


def make_policy(world: World, subtask: Subtask, config: PpoConfig, *, loading: bool = False,
                ) -> ActorCriticPolicy:
    """A fresh policy network of the architecture PPO trains (for loading weights),
    its products by OpenBLAS (:func:`~moprl.learning.blas.use_openblas`).

    :param loading: a state dict is loaded into it next (:func:`extractor_kwargs`).
    """
    cls = ActionScorerPolicy if config.action_features else ActorCriticPolicy
    policy = cls(observation_space(subtask), spaces.Discrete(4),
                 lr_schedule=lambda _: config.learning_rate, net_arch=list(config.net_arch),
                 features_extractor_class=OneHotCrop,
                 features_extractor_kwargs=extractor_kwargs(world, subtask, config,
                                                            loading=loading))
    use_openblas(policy)
    return policy


class _Progress(BaseCallback):
    """Reports (steps, episodes, successes) after each rollout and, with ``curve``,
    appends a learning-curve row (:mod:`moprl.learning.curves`); reads only what SB3
    computes anyway."""

    def __init__(self, report: Callable[[int, int, int], None] | None,
                 curve: list[dict[str, float]] | None = None) -> None:
        super().__init__()
        self.report = report
        self.curve = curve
        self._return: NDArray[np.float64] | None = None
        self._ended = self._succeeded = 0
        self._ended_return = 0.0

    def _on_step(self) -> bool:
        if self.curve is not None:
            rewards = np.asarray(self.locals["rewards"], dtype=np.float64)
            dones = np.asarray(self.locals["dones"], dtype=bool)
            if self._return is None:
                self._return = np.zeros_like(rewards)
            self._return += rewards
            self._ended_return += float(self._return[dones].sum())
            self._return[dones] = 0.0
        return True

    def _on_rollout_end(self) -> None:
        env = self.training_env
        assert isinstance(env, BatchVecEnv)
        if self.report is not None:
            self.report(int(self.num_timesteps), env.episodes_done, env.episode_successes)
        if self.curve is not None:
            logged = self.model.logger.name_to_value
            nan = math.nan
            self.curve.append(curve_row(
                int(self.num_timesteps), env.episodes_done, env.episodes_done - self._ended,
                env.episode_successes - self._succeeded, self._ended_return,
                float(logged.get("train/policy_gradient_loss", nan)),
                float(logged.get("train/value_loss", nan)),
                -float(logged.get("train/entropy_loss", nan))))
            self._ended, self._succeeded = env.episodes_done, env.episode_successes
            self._ended_return = 0.0


#: The optimizer settings of every SB3 PPO model moprl trains (``policy_kwargs``'
#: ``optimizer_kwargs``): SB3's PPO default, Adam with epsilon 1e-5, computed by torch's
#: fused CPU kernel (``torch.optim.Adam(fused=True)``, the batched learner's too). The
#: default single-tensor Adam takes ``sqrt`` of the second moment through torch's vector
#: math, which on x86 is Intel MKL's: in the pinned numerics' ``COMPATIBLE`` branch that
#: ``sqrt`` is not correctly rounded (about one result in five one unit off), and its
#: rounding is not the same on every CPU (measured: this machine's AVX-512 Xeon against
#: an emulated Haswell, the same gradients gave other weights after the first step), so
#: the SB3 learners' seeds gave other policies on another CPU. The fused kernel's
#: arithmetic is exactly rounded and gave the same weights on both (docs/numerics.md).
SB3_ADAM: dict[str, Any] = {"eps": 1e-5, "fused": True}


def sb3_optimizer_kwargs() -> dict[str, Any]:
    """A fresh copy of :data:`SB3_ADAM` (SB3 keeps the dict it is given)."""
    return dict(SB3_ADAM)


def learn(model: PPO, steps: int, callback: BaseCallback | None = None) -> None:
    """``model.learn(steps)`` with an in-memory logger.

    Left to itself, SB3 configures a logger at the start of every ``learn`` that
    creates an empty ``SB3-<date>`` folder in the system's temporary directory even
    when it writes nothing (one per subtask trained: thousands on a large run). The
    logger set here records the same values (the learning curves read them from
    ``model.logger.name_to_value``) and writes no file.
    """
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=steps, callback=callback)


def sb3_learning_rate(config: PpoConfig, steps: int) -> Callable[[float], float]:
    """``config``'s step-size schedule as SB3 takes it: a function of the remaining
    progress, which SB3 computes as ``1 - timesteps / steps`` after each rollout of
    ``n_envs x n_steps`` (mapped back to the rollout's index for
    :func:`~moprl.learning.config.lr_fraction`)."""
    size = config.n_envs * config.n_steps
    rollouts = max(1, math.ceil(steps / size))

    def learning_rate(remaining: float) -> float:
        done = max(0, round((1.0 - remaining) * steps / size) - 1) if steps else 0
        return config.learning_rate * lr_fraction(config, done, rollouts)

    return learning_rate


def train_policy(world: World, subtask: Subtask, steps: int, seed: int,
                 config: PpoConfig | None = None,
                 report: Callable[[int, int, int], None] | None = None,
                 avoid: frozenset[Cell] = frozenset(),
                 curve: list[dict[str, float]] | None = None,
                 init: dict[str, torch.Tensor] | None = None) -> ActorCriticPolicy:
    """Train a PPO policy for ``subtask`` for ``steps`` environment steps.

    :param world: the world.
    :param subtask: the subtask.
    :param steps: training budget in environment steps.
    :param seed: seed of PPO and of the environments.
    :param config: hyper-parameters (default: :class:`PpoConfig`'s defaults).
    :param report: called after each rollout with (steps, episodes, successes).
    :param avoid: cells that end a training episode as a failure.
    :param curve: if given, receives a learning-curve row per rollout
        (:mod:`moprl.learning.curves`).
    :param init: a stored policy's state dict to start from (training to a target
        continues a subtask this way).
    :return: the trained policy.
    """
    config = config if config is not None else PpoConfig()
    torch.set_num_threads(1)
    rewards = replace(config.rewards, gamma=config.gamma)
    env = SubtaskVecEnv(world, subtask, config.n_envs, seed=seed, max_steps=config.max_steps,
                        rewards=rewards, avoid=avoid)
    n_steps = config.n_steps
    batch = min(config.batch_size, n_steps * config.n_envs)
    policy_class = ActionScorerPolicy if config.action_features else ActorCriticPolicy
    model = PPO(policy_class, env, n_steps=n_steps, batch_size=batch, n_epochs=config.n_epochs,
                learning_rate=sb3_learning_rate(config, steps), gamma=config.gamma,
                gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
                clip_range=config.clip_range, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(config.net_arch),
                               "optimizer_kwargs": sb3_optimizer_kwargs(),
                               "features_extractor_class": OneHotCrop,
                               "features_extractor_kwargs": extractor_kwargs(
                                   world, subtask, config, avoid)})
    use_openblas(model.policy)
    if init is not None:
        model.policy.load_state_dict(init)
    if steps > 0:
        learn(model, steps, _Progress(report, curve))
    policy: ActorCriticPolicy = model.policy
    policy.set_training_mode(False)
    return policy


@torch.no_grad()
def policy_actions(policy: ActorCriticPolicy, obs: np.ndarray, deterministic: bool,
                   ) -> np.ndarray:
    """Actions of ``policy`` for a batch of crops (stochastic unless deterministic).

    For a discrete policy this is SB3's ``get_distribution(obs).get_actions()``
    computed without building the distribution object (its argument checks cost as
    much as the network): the same normalised logits, probabilities and
    ``torch.multinomial`` draw, so the same actions and the same random stream
    (``tests/learning/test_ppo.py`` compares them).
    """
    tensor = torch.as_tensor(obs, dtype=torch.float32)
    if not isinstance(policy.action_dist, CategoricalDistribution):
        dist = policy.get_distribution(tensor)
        out: np.ndarray = dist.get_actions(deterministic=deterministic).numpy()
        return out.astype(np.int64)
    features = BaseModel.extract_features(policy, tensor, policy.pi_features_extractor)
    logits = policy.action_net(policy.mlp_extractor.forward_actor(features))
    probs = torch.softmax(logits - logits.logsumexp(dim=-1, keepdim=True), dim=-1)
    chosen = probs.argmax(dim=1) if deterministic else torch.multinomial(probs, 1, True)[:, 0]
    actions: np.ndarray = chosen.numpy()
    return actions.astype(np.int64)


def estimate(policy: ActorCriticPolicy, world: World, subtask: Subtask, episodes: int,
             seed: int, *, max_steps: int = SUBTASK_STEPS, deterministic: bool = False,
             avoid: frozenset[Cell] = frozenset()) -> SubtaskStats:
    """Run ``episodes`` episodes of the policy at once and estimate its performance.

    Success = the goal is reached; p̂ = successes / episodes; cost = mean steps of
    the successful episodes (``nan`` with no success) and their standard deviation.

    :param policy: the trained policy.
    :param world: the world.
    :param subtask: the subtask.
    :param episodes: number of episodes (the thesis: 600).
    :param seed: seed of the episodes and of the action sampling.
    :param max_steps: episode cap (the thesis: 100).
    :param deterministic: greedy actions instead of sampling.
    :param avoid: cells that end an episode as a failure.
    """
    torch.manual_seed(seed)
    batch = SubtaskBatch(world, subtask, episodes, seed=seed, max_steps=max_steps,
                         avoid=avoid)
    batch.reset()
    active = np.ones(episodes, dtype=bool)
    success = np.zeros(episodes, dtype=bool)
    steps = np.zeros(episodes, dtype=np.int64)
    view, core = batch.view, batch.core
    actions = np.zeros(episodes, dtype=np.int64)
    while active.any():
        live = np.flatnonzero(active)  # finished episodes need no policy call
        actions[live] = policy_actions(policy, view.observe(core, live), deterministic)
        res = batch.step(actions, active)
        done = res.done & active
        success |= res.reached & active
        steps[done] = batch.core.steps[done]
        active &= ~done
    return SubtaskStats.from_episodes(success, steps, deterministic, max_steps)


def pick_mode(policy: ActorCriticPolicy, world: World, subtask: Subtask, episodes: int,
              seed: int, max_steps: int = SUBTASK_STEPS,
              avoid: frozenset[Cell] = frozenset()) -> bool:
    """Whether greedy execution beats sampling for this policy, on ``episodes``
    episodes of each kept apart from the estimate (another seed): greedy when its
    success is higher, or equal at a lower mean cost."""
    greedy = estimate(policy, world, subtask, episodes, seed, max_steps=max_steps,
                      deterministic=True, avoid=avoid)
    sampled = estimate(policy, world, subtask, episodes, seed, max_steps=max_steps,
                       deterministic=False, avoid=avoid)
    return greedy_wins(greedy, sampled)
