"""Flat RL on PointMaze x the task's automaton: the baseline a PointMaze user would pick.

One stable-baselines3 PPO policy (Gaussian, an MLP) for the whole task, on the
product of :class:`~moprl.domains.pointmaze.PointMazeDomain` with the task's DFA over
the maze's letters:

- **observation**: the ball's position (x / half the maze's width, y / half its
  height), its velocity / 5, and the DFA state one-hot;
- **episodes** start where the controller's do (the start cell with PointMaze's reset
  noise, at rest) and end on acceptance, on violation (the DFA's rejecting sink) or at
  the step cap;
- **reward** (``mode``): ``"flat"``: 1 on acceptance, 0 otherwise (the sparse problem);
  ``"shaped"``: that plus moprl's kind of potential-based shaping (Ng, Harada &
  Russell, ICML 1999), ``phi = -(d + D * k)`` with ``d`` the steps at top speed from
  the ball to the nearest labelled cell whose letter brings the DFA nearer to
  acceptance (through the maze's free cells, avoiding cells whose letter violates
  the task), ``k`` the DFA's distance to acceptance and ``D`` one more than the
  largest finite ``d``, undiscounted (it telescopes), none on a violation.

The ball's dynamics, letters and start are the domain's own
(:class:`~moprl.domains.pointmaze.PointMazeEpisodes`), so a success here means what a
success of moprl's controller means.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy

from moprl.baselines.product import dfa_distances
from moprl.control.controller import CAUSES, Simulation
from moprl.defaults import EPISODES
from moprl.domains.pointmaze import TOP_SPEED, VMAX, PointMazeDomain
from moprl.learning.blas import use_openblas
from moprl.learning.config import PpoConfig
from moprl.learning.ppo import learn, sb3_learning_rate, sb3_optimizer_kwargs
from moprl.learning.vecenv import BatchVecEnv
from moprl.tasks.automaton import Dfa

__all__ = ["MODES", "MazeProductBatch", "simulate_maze_product", "train_maze_product"]

#: The rewards: sparse acceptance, or acceptance plus the potential-based shaping.
MODES = ("flat", "shaped")


@dataclass(frozen=True)
class MazeStep:
    """One product step: reward, accepted, violated, truncated (each per episode)."""

    reward: NDArray[np.float64]
    accepted: NDArray[np.bool_]
    violated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]

    @property
    def done(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = self.accepted | self.violated | self.truncated
        return out


def _maze_steps(domain: PointMazeDomain, targets: list[tuple[int, int]],
                blocked: set[tuple[int, int]]) -> NDArray[np.float64]:
    """Per cell (row, col), the steps at top speed to the nearest target's centre
    through free cells, not through ``blocked`` ones (``inf`` where none is reachable)."""
    maze = domain.maze
    out = np.full((maze.height, maze.width), np.inf)
    queue: deque[tuple[int, int]] = deque()
    for t in targets:
        out[t] = 0.0
        queue.append(t)
    while queue:
        cur = queue.popleft()
        for nxt in maze.neighbours(cur):
            if nxt in blocked or np.isfinite(out[nxt]):
                continue
            out[nxt] = out[cur] + 1.0 / TOP_SPEED  # 1 m per cell
            queue.append(nxt)
    return out


class MazeProductBatch:
    """``n`` episodes of the maze x DFA product.

    :param domain: the maze.
    :param dfa: the task's DFA over the maze's letters (``compile(task, letters=
        domain.letters)``).
    :param n: parallel episodes.
    :param mode: ``"flat"`` or ``"shaped"`` (see the module).
    :param seed: seed of the starts.
    :param max_steps: step cap of an episode.
    """

    def __init__(self, domain: PointMazeDomain, dfa: Dfa, n: int, mode: str = "flat",
                 seed: int | None = None, max_steps: int = 3000) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}")
        self.domain, self.dfa, self.n, self.mode = domain, dfa, n, mode
        self.max_steps = int(max_steps)
        self.eps = domain.episodes(n, seed)
        self.q = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        # the DFA column of each letter mask the episodes report
        self._col = {int(m): dfa.column(dfa.mask(_letter(domain, int(m))))
                     for m in [0, *[1 << i for i in range(len(domain.atoms))]]}
        self.dist = dfa_distances(dfa)
        self.rejecting = np.array([dfa.is_rejecting(q) for q in range(dfa.num_states)])
        self.phi_table = self._potentials() if mode == "shaped" else None

    def _potentials(self) -> NDArray[np.float64]:
        """``phi[q, row, col]`` (see the module)."""
        maze, dfa = self.domain.maze, self.dfa
        per_q = []
        for q in range(dfa.num_states):
            targets, blocked = [], set()
            for atom, cell in maze.labels.items():
                nxt = dfa.table[q, dfa.column(dfa.mask({atom}))]
                if self.rejecting[nxt]:
                    blocked.add(cell)
                elif self.dist[nxt] < self.dist[q]:
                    targets.append(cell)
            per_q.append(_maze_steps(self.domain, targets, blocked) if targets
                         else np.zeros((maze.height, maze.width)))
        d = np.stack(per_q)
        finite = d[np.isfinite(d)]
        big = (finite.max() if finite.size else 0.0) + 1.0
        d = np.where(np.isfinite(d), d, big)
        k = np.minimum(self.dist, dfa.num_states + 1).astype(np.float64)
        out: NDArray[np.float64] = -(d + big * k[:, None, None])
        return out

    def _columns(self) -> NDArray[np.int64]:
        return np.array([self._col[int(m)] for m in self.eps.letters()], dtype=np.int64)

    def reset(self, indices: NDArray[np.bool_] | None = None) -> None:
        idx = np.arange(self.n) if indices is None else np.flatnonzero(indices)
        if idx.size == 0:
            return
        self.eps.reset(None, idx)
        self.q[idx] = self.dfa.table[self.dfa.initial, self._columns()[idx]]
        self.steps[idx] = 0

    def observe(self) -> NDArray[np.float32]:
        """(n, 4 + DFA states): position / half the size, velocity / 5, one-hot state."""
        maze = self.domain.maze
        scale = np.array([maze.width / 2, maze.height / 2])
        onehot = np.eye(self.dfa.num_states)[self.q]
        return np.concatenate([self.eps.pos / scale, self.eps.vel / VMAX, onehot],
                              axis=1).astype(np.float32)

    def _phi(self) -> NDArray[np.float64]:
        assert self.phi_table is not None
        rc = self.eps.cells()
        out: NDArray[np.float64] = self.phi_table[self.q, rc[:, 0], rc[:, 1]]
        return out

    def step(self, actions: NDArray[np.float64], active: NDArray[np.bool_] | None = None,
             ) -> MazeStep:
        act = np.ones(self.n, dtype=bool) if active is None else active
        before = self._phi() if self.phi_table is not None else None
        self.eps.step(actions, act)
        self.steps[act] += 1
        q2 = self.dfa.table[self.q, self._columns()]
        self.q = np.where(act, q2, self.q)
        accepted = act & self.dfa.accepting[self.q]
        violated = act & self.rejecting[self.q]
        truncated = act & ~accepted & ~violated & (self.steps >= self.max_steps)
        reward = np.zeros(self.n, dtype=np.float64)
        if before is not None:
            shaped = self._phi() - before
            shaped[violated] = 0.0
            reward += shaped * TOP_SPEED  # in metres: about one unit per cell
        reward[accepted] += 1.0
        reward[~act] = 0.0
        return MazeStep(reward, accepted, violated, truncated)


def _letter(domain: PointMazeDomain, mask: int) -> frozenset[str]:
    return frozenset(a for i, a in enumerate(domain.atoms) if mask >> i & 1)


class MazeProductVecEnv(BatchVecEnv):
    """SB3 VecEnv over :class:`MazeProductBatch`."""

    def __init__(self, batch: MazeProductBatch) -> None:
        self.batch = batch
        dim = 4 + batch.dfa.num_states
        super().__init__(batch.n, spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32),
                         spaces.Box(-1.0, 1.0, (2,), dtype=np.float32))
        self._actions = np.zeros((batch.n, 2), dtype=np.float32)

    def observe(self) -> NDArray[Any]:
        return self.batch.observe()

    def reset_batch(self, mask: NDArray[np.bool_] | None) -> None:
        self.batch.reset(mask)

    def step_batch(self, actions: NDArray[Any],
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.bool_]]:
        res = self.batch.step(np.asarray(actions, dtype=np.float64))
        return res.reward, res.done, res.truncated, res.accepted


def train_maze_product(domain: PointMazeDomain, dfa: Dfa, steps: int, seed: int,
                       config: PpoConfig, mode: str = "flat",
                       max_steps: int = 3000) -> ActorCriticPolicy:
    """Train the product policy for ``steps`` environment steps.

    :param domain: the maze.
    :param dfa: the task's DFA over the maze's letters.
    :param steps: environment steps (the samples it is given).
    :param seed: the seed of PPO and of the starts.
    :param config: PPO's settings (a comparison gives moprl's subtask learner's).
    :param mode: the reward (:data:`MODES`).
    :param max_steps: an episode's step cap.
    """
    torch.set_num_threads(1)
    env = MazeProductVecEnv(MazeProductBatch(domain, dfa, config.n_envs, mode, seed, max_steps))
    model = PPO("MlpPolicy", env, n_steps=config.n_steps,
                batch_size=min(config.batch_size, config.n_steps * config.n_envs),
                n_epochs=config.n_epochs, learning_rate=sb3_learning_rate(config, steps),
                gamma=config.gamma, gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
                seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(config.net_arch),
                               "optimizer_kwargs": sb3_optimizer_kwargs()})
    use_openblas(model.policy)
    if steps > 0:
        learn(model, steps)
    policy: ActorCriticPolicy = model.policy
    policy.set_training_mode(False)
    return policy


@torch.no_grad()
def simulate_maze_product(domain: PointMazeDomain, dfa: Dfa, policy: ActorCriticPolicy,
                          episodes: int = EPISODES, seed: int = 0, max_steps: int = 3000,
                          deterministic: bool = False) -> Simulation:
    """Run the product policy as a controller (the outcomes of
    :func:`moprl.control.simulate`: success, steps, the cause of each failure)."""
    torch.manual_seed(seed)
    batch = MazeProductBatch(domain, dfa, episodes, "flat", seed, max_steps)
    batch.reset()
    success = dfa.accepting[batch.q].copy()
    active = ~success & ~batch.rejecting[batch.q]
    cause = ["" if s or a else "task violated" for s, a in zip(success, active, strict=True)]
    while active.any():
        obs = torch.as_tensor(batch.observe(), dtype=torch.float32)
        actions = policy.get_distribution(obs).get_actions(deterministic=deterministic)
        res = batch.step(actions.numpy().astype(np.float64), active)
        success |= res.accepted
        for name, mask in (("task violated", res.violated), ("step cap", res.truncated)):
            for i in np.flatnonzero(mask).tolist():
                cause[i] = name
        active &= ~res.done
    assert set(cause) <= {"", *CAUSES}
    return Simulation(episodes, success, batch.steps.copy(), cause, deterministic, max_steps)
