"""PPO for one subtask (stable-baselines3) and batched estimation of its policy.

Policy: SB3's ``ActorCriticPolicy`` on the operation-area crop, one-hot encoded
per cell by :class:`OneHotCrop` (the crop's integer codes are categories, not
magnitudes), then an MLP. Training runs on :class:`~moprl.learning.vecenv.SubtaskVecEnv`.

Hyper-parameters (:class:`PpoConfig`) are chosen for CPU throughput at the
thesis's small budgets (5,000 steps): 16 parallel episodes and 16-step rollouts
(256 samples per update, about 20 updates in 5,000 steps) instead of SB3's
1 x 2,048 (two updates), minibatches of 64 with 10 epochs, a larger learning rate
(2e-3), gamma 0.99, and an agent-centred 5 x 5 window in the features. Measured
on six four-room subtasks at 5,000 steps (mean estimated success over 600
episodes; one seed unless noted): 0.83 without the window, 0.84 / 0.89 / 0.75 with
radius 1 / 2 / 3; 0.92 with these rollouts (8 x 32: 0.89; 32 x 8: 0.92; wider nets:
0.92 at 1.5x the time); over four seeds gamma 0.99 gave 0.90 (worst subtask 0.78)
where gamma 0.97 gave 0.88 with one collapsed run (0.04). Torch uses one thread per
worker process.

Reference: Schulman et al., "Proximal Policy Optimization Algorithms", 2017;
Raffin et al., "Stable-Baselines3", JMLR 2021.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from moprl.learning.store import SubtaskStats
from moprl.learning.vecenv import SubtaskVecEnv
from moprl.subtasks.env import NUM_CODES, Rewards, SubtaskBatch
from moprl.subtasks.spec import Subtask
from moprl.world.core import CellCode
from moprl.world.spec import Cell, World


class OneHotCrop(BaseFeaturesExtractor):
    """One-hot codes of every crop cell, plus an agent-centred window.

    Features: the one-hot crop (where things are in the area) and the one-hot
    ``(2r+1) x (2r+1)`` window around the agent, walls beyond the crop (what is
    next to the agent, the same pattern wherever it stands). Both are fixed
    functions of the observation; the window lets a small network learn obstacle
    avoidance once instead of once per cell.

    :param observation_space: the crop's Box space.
    :param num_codes: number of cell codes.
    :param radius: window radius ``r`` (0 disables the window).
    """

    def __init__(self, observation_space: spaces.Box, num_codes: int = NUM_CODES,
                 radius: int = 2) -> None:
        h, w = observation_space.shape
        window = (2 * radius + 1) ** 2 if radius > 0 else 0
        super().__init__(observation_space, features_dim=(h * w + window) * num_codes)
        self.num_codes = num_codes
        self.radius = radius

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        idx = observations.long().clamp_(0, self.num_codes - 1)
        feats = [nn.functional.one_hot(idx, self.num_codes).flatten(1).float()]
        if self.radius > 0:
            r = self.radius
            b, h, w = idx.shape
            padded = nn.functional.pad(idx, (r, r, r, r), value=int(CellCode.WALL))
            patches = padded.unfold(1, 2 * r + 1, 1).unfold(2, 2 * r + 1, 1)  # b,h,w,k,k
            agent = (idx == int(CellCode.AGENT)).flatten(1).float().argmax(dim=1)
            window = patches.reshape(b, h * w, -1)[torch.arange(b), agent]
            feats.append(nn.functional.one_hot(window, self.num_codes).flatten(1).float())
        return torch.cat(feats, dim=1)


@dataclass(frozen=True)
class PpoConfig:
    """PPO hyper-parameters (see the module doc for the reasoning).

    :param n_envs: parallel episodes per update.
    :param n_steps: rollout length per episode slot.
    :param batch_size: minibatch size.
    :param n_epochs: passes over each rollout.
    :param learning_rate: Adam step size.
    :param gamma: discount factor.
    :param gae_lambda: GAE parameter.
    :param ent_coef: entropy bonus.
    :param clip_range: PPO clipping.
    :param net_arch: hidden layers of the policy and value MLPs.
    :param max_steps: episode cap during training and estimation.
    :param window: radius of the agent-centred window of :class:`OneHotCrop`.
    :param rewards: the reward of each event.
    """

    n_envs: int = 16
    n_steps: int = 16
    batch_size: int = 64
    n_epochs: int = 10
    learning_rate: float = 2e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    clip_range: float = 0.2
    net_arch: tuple[int, ...] = (64, 64)
    max_steps: int = 100
    window: int = 2
    rewards: Rewards = field(default_factory=Rewards)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> PpoConfig:
        """Inverse of :meth:`to_json`."""
        d = dict(d)
        d["net_arch"] = tuple(d.get("net_arch", (64, 64)))
        d["rewards"] = Rewards(**d.get("rewards", {}))
        return PpoConfig(**d)


def observation_space(subtask: Subtask) -> spaces.Box:
    """The crop space of a subtask."""
    _, _, w, h = subtask.area
    return spaces.Box(0, NUM_CODES - 1, (h, w), dtype=np.uint8)


def make_policy(subtask: Subtask, config: PpoConfig) -> ActorCriticPolicy:
    """A fresh policy network of the architecture PPO trains (for loading weights)."""
    return ActorCriticPolicy(observation_space(subtask), spaces.Discrete(4),
                             lr_schedule=lambda _: config.learning_rate,
                             net_arch=list(config.net_arch),
                             features_extractor_class=OneHotCrop,
                             features_extractor_kwargs={"radius": config.window})


class _Progress(BaseCallback):
    def __init__(self, report: Callable[[int, int, int], None] | None) -> None:
        super().__init__()
        self.report = report

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.report is not None:
            env = self.training_env
            assert isinstance(env, SubtaskVecEnv)
            self.report(int(self.num_timesteps), env.episodes_done, env.episode_successes)


def train_policy(world: World, subtask: Subtask, steps: int, seed: int,
                 config: PpoConfig = PpoConfig(),
                 report: Callable[[int, int, int], None] | None = None,
                 avoid: frozenset[Cell] = frozenset()) -> ActorCriticPolicy:
    """Train a PPO policy for ``subtask`` for ``steps`` environment steps.

    :param world: the world.
    :param subtask: the subtask.
    :param steps: training budget in environment steps.
    :param seed: seed of PPO and of the environments.
    :param config: hyper-parameters.
    :param report: called after each rollout with (steps, episodes, successes).
    :param avoid: cells that end a training episode as a failure.
    :return: the trained policy.
    """
    torch.set_num_threads(1)
    env = SubtaskVecEnv(world, subtask, config.n_envs, seed=seed, max_steps=config.max_steps,
                        rewards=config.rewards, avoid=avoid)
    n_steps = config.n_steps
    batch = min(config.batch_size, n_steps * config.n_envs)
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=batch, n_epochs=config.n_epochs,
                learning_rate=config.learning_rate, gamma=config.gamma,
                gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
                clip_range=config.clip_range, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(config.net_arch),
                               "features_extractor_class": OneHotCrop,
                               "features_extractor_kwargs": {"radius": config.window}})
    if steps > 0:
        model.learn(total_timesteps=steps, callback=_Progress(report))
    policy: ActorCriticPolicy = model.policy
    policy.set_training_mode(False)
    return policy


@torch.no_grad()
def policy_actions(policy: ActorCriticPolicy, obs: np.ndarray, deterministic: bool,
                   ) -> np.ndarray:
    """Actions of ``policy`` for a batch of crops (stochastic unless deterministic)."""
    tensor = torch.as_tensor(obs, dtype=torch.float32)
    dist = policy.get_distribution(tensor)
    actions: np.ndarray = dist.get_actions(deterministic=deterministic).numpy()
    return actions.astype(np.int64)


def estimate(policy: ActorCriticPolicy, world: World, subtask: Subtask, episodes: int,
             seed: int, max_steps: int = 100, deterministic: bool = False,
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
    while active.any():
        actions = policy_actions(policy, batch.observe(), deterministic)
        res = batch.step(actions, active)
        done = res.done & active
        success |= res.reached & active
        steps[done] = batch.core.steps[done]
        active &= ~done
    k = int(success.sum())
    costs = steps[success].astype(np.float64)
    cost = float(costs.mean()) if k else math.nan
    std = float(costs.std()) if k else math.nan
    return SubtaskStats(k / episodes, cost, std, episodes, k)
