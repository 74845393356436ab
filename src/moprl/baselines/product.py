"""Flat-PPO and SPECTRL-style baselines: one policy on the world x task-DFA product.

Both learn a single PPO policy whose observation is the whole grid (integer cell
codes, as :class:`~moprl.world.env.GridWorldEnv`) plus the task DFA's state, on
episodes that start at the world's start cell (300-step cap, the controller's).

- **flat**: reward 1 when the task is accepted, 0 otherwise (the sparse-reward
  problem MOPRL addresses);
- **spectrl** (SPECTRL-style, Jothimurugan et al., NeurIPS 2019, as the thesis
  adapted it: the agent is rewarded when the task monitor's progress increases).
  SPECTRL's monitor is *quantitative*: a reach predicate is worth the negative
  distance to its region, so progress is measured inside a monitor state too. Here
  (:class:`MonitorRewards`): +1 whenever the DFA state's distance to acceptance
  decreases (acceptance included), -1 on a collision or a task violation, -0.001
  a step, and the shaping term ``shaping * (phi(s') - phi(s))`` with
  ``phi(q, c) = -(d_q(c) + D * k(q))``: ``d_q(c)`` the obstacle-free steps from
  cell ``c`` to the nearest cell whose letter makes progress from ``q`` (through
  cells that do not violate the task), ``k(q)`` the DFA distance to acceptance and
  ``D`` one more than the longest finite ``d``, so a state nearer acceptance in the
  monitor is always worth more. Failure transitions get no shaping term (as the
  MOPRL subtask learner's), so failing far from acceptance costs more. The term
  telescopes over an episode (Ng, Harada & Russell, ICML 1999, with discount 1).

  What each part gave (``F g``, 100,000 steps, 600 controller episodes):

  - +1 per progress, -1 per failure, -0.01 a step, no quantitative part: 0 on
    seed 0 (476 of 600 episodes end in a collision: over the 300-step cap the step
    penalty, -3, costs more than a collision); without the step penalty still 0
    (147 collisions); with the progress as the only reward (no collision or step
    term) 0 as well (543 collisions), and 0.922 on ``F g | F p``;
  - the quantitative part, discounted by the learner's 0.99 (``gamma * phi(s') -
    phi(s)``): 0.907 / 0.793 / 0.02 on seeds 0-2. With negative potentials a
    discounted term pays ``(1 - gamma) |phi|`` (about 0.16) for standing still,
    and seed 2 settled on that (444 episodes at the step cap);
  - undiscounted (the default): 0.895 / 0.918 / 0.848, and ``F g & G !r3`` 0.83
    on seed 0; a step penalty of 0.01 instead of 0.001 gave 0 (529 step caps).

An episode ends on acceptance, violation (the DFA rejects) or collision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from moprl import numerics
from moprl.control.controller import CAUSES, Simulation
from moprl.defaults import CONTROLLER_STEPS, EPISODES
from moprl.learning.blas import use_openblas
from moprl.learning.config import PpoConfig
from moprl.learning.ppo import OneHotCrop, learn, sb3_learning_rate, sb3_optimizer_kwargs
from moprl.learning.vecenv import BatchVecEnv
from moprl.subtasks.env import NUM_CODES
from moprl.tasks.automaton import Dfa
from moprl.world.core import WorldBatch
from moprl.world.paths import distances_to
from moprl.world.spec import World

numerics.configure_torch()  # pinned numerics: one torch thread, no oneDNN

MODES = ("flat", "spectrl")


def dfa_distances(dfa: Dfa) -> NDArray[np.int64]:
    """Fewest letters from each DFA state to acceptance (large for rejecting states)."""
    n = dfa.num_states
    dist = np.where(dfa.accepting, 0, n + 1).astype(np.int64)
    for _ in range(n):
        nxt = np.minimum(dist, dist[dfa.table].min(axis=1) + 1)
        nxt[dfa.accepting] = 0
        if (nxt == dist).all():
            break
        dist = nxt
    return dist


@dataclass(frozen=True)
class MonitorRewards:
    """The SPECTRL-style reward (module docstring).

    :param progress: reward when the monitor's distance to acceptance decreases.
    :param failure: reward of a collision or a task violation.
    :param step: reward of every step.
    :param shaping: weight of the potential-based quantitative-monitor term (0: none).
    :param gamma: discount of the shaping term, ``gamma * phi(s') - phi(s)``
        (default 1: undiscounted, see the module docstring).
    """

    progress: float = 1.0
    failure: float = -1.0
    step: float = -0.001
    shaping: float = 0.3
    gamma: float = 1.0


def monitor_potential(world: World, dfa: Dfa, col: NDArray[np.int64]) -> NDArray[np.float64]:
    """``phi(q, c) = -(d_q(c) + D * k(q))`` of :class:`MonitorRewards` as a
    ``(num_states, height, width)`` array (0 in accepting states; ``d_q`` is ``D``
    where no progress cell can be reached, and in rejecting states).

    :param world: the world.
    :param dfa: the task's DFA.
    :param col: DFA column of each of the world's letters (``letter_table`` order).
    """
    _, ids = world.letter_table
    k = dfa_distances(dfa)
    open_ = ids >= 0
    raw = np.full((dfa.num_states, world.height, world.width), -1, dtype=np.int64)
    for q in range(dfa.num_states):
        if dfa.accepting[q] or dfa.rejecting[q]:
            continue
        nxt = dfa.table[q, col]
        ok = ~dfa.rejecting[nxt]
        progress = ok & (k[nxt] < k[q])
        raw[q] = distances_to(world, open_ & progress[ids], open_ & ok[ids])
    big = int(raw.max(initial=0)) + 1
    d = np.where(raw < 0, big, raw).astype(np.float64)
    d[dfa.accepting] = 0.0
    levels = np.minimum(k, dfa.num_states).astype(np.float64)
    phi: NDArray[np.float64] = -(d + big * levels[:, None, None])
    phi[dfa.accepting] = 0.0
    return phi


@dataclass(frozen=True)
class ProductStep:
    """Outcome of one batched product step."""

    reward: NDArray[np.float64]
    accepted: NDArray[np.bool_]
    violated: NDArray[np.bool_]
    collided: NDArray[np.bool_]
    truncated: NDArray[np.bool_]

    @property
    def done(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = (self.accepted | self.violated | self.collided
                                  | self.truncated)
        return out


class ProductBatch:
    """N episodes of the world x DFA product.

    :param world: the world.
    :param dfa: the task's DFA over the world's letters.
    :param n: parallel episodes.
    :param mode: ``"flat"`` or ``"spectrl"`` (the reward).
    :param seed: world seed.
    :param max_steps: step cap (default 300).
    :param rewards: the SPECTRL-style reward (``mode="spectrl"`` only).
    """

    def __init__(self, world: World, dfa: Dfa, n: int, mode: str = "flat",
                 seed: int | None = None, max_steps: int = CONTROLLER_STEPS,
                 rewards: MonitorRewards | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}")
        self.world, self.dfa, self.n, self.mode = world, dfa, n, mode
        self.max_steps = max_steps
        self.rewards = rewards if rewards is not None else MonitorRewards()
        self.core = WorldBatch(world, n, seed)
        letters, _ = world.letter_table
        self.col = np.array([dfa.column(dfa.mask(lt)) for lt in letters], dtype=np.int64)
        self.dist = dfa_distances(dfa)
        phi = monitor_potential(world, dfa, self.col)
        # indexed [q, flat padded cell] like the core's agent positions
        self.phi = np.zeros((dfa.num_states, (world.height + 2) * self.core.pw))
        ys, xs = np.mgrid[0:world.height, 0:world.width]
        self.phi[:, self.core.flat_many(np.stack([xs.ravel(), ys.ravel()], axis=1))] = (
            phi.reshape(dfa.num_states, -1))
        self.q = np.zeros(n, dtype=np.int64)

    def _start_states(self, idx: NDArray[np.int64]) -> None:
        self.q[idx] = self.dfa.table[self.dfa.initial, self.col[self.core.letter_ids()[idx]]]

    def reset(self, indices: NDArray[np.bool_] | None = None) -> None:
        idx = np.arange(self.n) if indices is None else np.flatnonzero(indices)
        if idx.size == 0:
            return
        self.core.reset(indices=idx)
        self._start_states(idx)

    def observe(self) -> NDArray[np.int64]:
        """Grid codes (N, H*W) with the DFA state appended: (N, H*W + 1)."""
        grid = self.core.grid_observation().reshape(self.n, -1).astype(np.int64)
        return np.concatenate([grid, self.q[:, None]], axis=1)

    def step(self, actions: NDArray[np.int64], active: NDArray[np.bool_] | None = None,
             ) -> ProductStep:
        phi_before = self.phi[self.q, self.core.agent]
        collided = self.core.step(actions, active)
        live = ~collided if active is None else active & ~collided
        before = self.dist[self.q]
        q2 = self.dfa.table[self.q, self.col[self.core.letter_ids()]]
        self.q = np.where(live, q2, self.q)
        accepted = live & self.dfa.accepting[self.q]
        violated = live & self.dfa.rejecting[self.q]
        steps = self.core.steps
        truncated = live & ~accepted & ~violated & (steps >= self.max_steps)
        reward = np.zeros(self.n, dtype=np.float64)
        if self.mode == "flat":
            reward[accepted] = 1.0
        else:
            r = self.rewards
            phi_after = self.phi[self.q, self.core.agent]
            reward += r.step + r.shaping * (r.gamma * phi_after - phi_before)
            progress = live & ~violated & (self.dist[self.q] < before)
            reward[progress] += r.progress
            reward[collided | violated] = r.failure
        if active is not None:
            reward[~active] = 0.0
        return ProductStep(reward, accepted, violated, collided, truncated)


class ProductFeatures(BaseFeaturesExtractor):
    """One-hot grid (with the agent-centred window) plus the one-hot DFA state.

    :param observation_space: Box of shape (H*W + 1,).
    :param height: grid height.
    :param width: grid width.
    :param num_states: DFA states.
    """

    def __init__(self, observation_space: spaces.Box, height: int, width: int,
                 num_states: int) -> None:
        grid = OneHotCrop(spaces.Box(0, NUM_CODES - 1, (height, width), dtype=np.uint8))
        super().__init__(observation_space, grid.features_dim + num_states)
        self.grid = grid
        self.hw = (height, width)
        self.num_states = num_states

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        h, w = self.hw
        grid = observations[:, :-1].reshape(-1, h, w)
        q = observations[:, -1].long().clamp(0, self.num_states - 1)
        return torch.cat([self.grid(grid),
                          nn.functional.one_hot(q, self.num_states).float()], dim=1)


class ProductVecEnv(BatchVecEnv):
    """SB3 VecEnv over :class:`ProductBatch`."""

    def __init__(self, batch: ProductBatch) -> None:
        self.batch = batch
        w = batch.world
        high = np.full(w.height * w.width + 1, NUM_CODES - 1, dtype=np.int64)
        high[-1] = batch.dfa.num_states - 1
        super().__init__(batch.n, spaces.Box(0, high, dtype=np.int64))

    def observe(self) -> NDArray[Any]:
        return self.batch.observe()

    def reset_batch(self, mask: NDArray[np.bool_] | None) -> None:
        self.batch.reset(mask)

    def step_batch(self, actions: NDArray[np.int64],
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.bool_]]:
        res = self.batch.step(actions)
        return res.reward, res.done, res.truncated, res.accepted


def train_product_policy(world: World, dfa: Dfa, steps: int, seed: int, mode: str,
                         config: PpoConfig | None = None,
                         rewards: MonitorRewards | None = None) -> ActorCriticPolicy:
    """Train the flat or SPECTRL-style policy for ``steps`` environment steps.

    :param rewards: the SPECTRL-style reward (default :class:`MonitorRewards`).
    """
    config = config if config is not None else PpoConfig()
    torch.set_num_threads(1)
    env = ProductVecEnv(ProductBatch(world, dfa, config.n_envs, mode, seed, rewards=rewards))
    model = PPO("MlpPolicy", env, n_steps=config.n_steps,
                batch_size=min(config.batch_size, config.n_steps * config.n_envs),
                n_epochs=config.n_epochs, learning_rate=sb3_learning_rate(config, steps),
                gamma=config.gamma, gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
                seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(config.net_arch),
                               "optimizer_kwargs": sb3_optimizer_kwargs(),
                               "features_extractor_class": ProductFeatures,
                               "features_extractor_kwargs": {
                                   "height": world.height, "width": world.width,
                                   "num_states": dfa.num_states}})
    use_openblas(model.policy)
    if steps > 0:
        learn(model, steps)
    policy: ActorCriticPolicy = model.policy
    policy.set_training_mode(False)
    return policy


@torch.no_grad()
def simulate_product(world: World, dfa: Dfa, policy: ActorCriticPolicy,
                     episodes: int = EPISODES, seed: int = 0,
                     max_steps: int = CONTROLLER_STEPS, deterministic: bool = False,
                     ) -> Simulation:
    """Run the product policy as a controller (same outcome semantics as
    :func:`moprl.control.simulate`)."""
    torch.manual_seed(seed)
    batch = ProductBatch(world, dfa, episodes, "flat", seed, max_steps)
    batch.reset()
    success = dfa.accepting[batch.q].copy()
    active = ~success & ~dfa.rejecting[batch.q]
    cause = ["" if s else ("task violated" if not a else "") for s, a in zip(success, active,
                                                                               strict=True)]
    while active.any():
        obs = torch.as_tensor(batch.observe(), dtype=torch.float32)
        actions = policy.get_distribution(obs).get_actions(deterministic=deterministic)
        res = batch.step(actions.numpy().astype(np.int64), active)
        success |= res.accepted
        for name, mask in (("collision", res.collided & active), ("task violated", res.violated),
                           ("step cap", res.truncated)):
            for i in np.flatnonzero(mask).tolist():
                cause[i] = name
        active &= ~res.done
    assert set(cause) <= {"", *CAUSES}
    return Simulation(episodes, success, batch.core.steps.copy(), cause, deterministic,
                      max_steps)
