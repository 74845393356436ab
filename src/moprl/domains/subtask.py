"""One subtask's episodes over any domain: the rules a subtask policy learns under.

:class:`SubtaskEpisodes` wraps a domain's :class:`~moprl.domains.base.Episodes`:
every episode starts at the subtask's start (:meth:`Episodes.reset` with ``at``),
and a step ends it as

- **success** when the state is in the goal region;
- **failure** when the domain says the episode failed (the grid's collision) or the
  state left the operation area (reaching the goal takes precedence over leaving:
  a goal region may lie on the area's border);
- **truncation** at the subtask's step cap (not terminal: the value bootstraps).

The reward is :class:`~moprl.subtasks.env.Rewards`' (goal, failure, leaving, step),
plus potential-based shaping by the distance to the goal when the episodes offer
one (an optional ``distance(subtask) -> (n,) | None`` method, ``phi = -distance``; see
:mod:`moprl.subtasks.env` for the exact form). The grid's learners use their own
faster batch (:class:`~moprl.subtasks.env.SubtaskBatch`), whose rules are these.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from moprl.domains.base import Domain, SubtaskSpec
from moprl.subtasks.env import THESIS_REWARDS, Rewards, StepResult


class SubtaskEpisodes:
    """``n`` episodes of one subtask of a domain.

    :param domain: the domain.
    :param subtask: the subtask.
    :param n: number of episodes.
    :param seed: seed of the domain's episodes.
    :param max_steps: truncation cap (default: the subtask's own).
    :param rewards: the reward of each event.
    """

    def __init__(self, domain: Domain, subtask: SubtaskSpec, n: int, seed: int,
                 max_steps: int | None = None, rewards: Rewards = THESIS_REWARDS) -> None:
        self.domain = domain
        self.subtask = subtask
        self.n = n
        self.max_steps = int(max_steps if max_steps is not None else subtask.max_steps)
        self.rewards = rewards
        self.eps = domain.episodes(n, seed)
        self.steps = np.zeros(n, dtype=np.int64)
        self._distance = getattr(self.eps, "distance", None)
        self._everyone = np.arange(n, dtype=np.int64)

    def reset(self, indices: NDArray[np.bool_] | None = None) -> None:
        """Start new episodes (all, or the masked ones) at the subtask's start."""
        idx = None if indices is None else np.flatnonzero(indices)
        if idx is not None and idx.size == 0:
            return
        self.eps.reset(self.subtask, idx)
        if idx is None:
            self.steps[:] = 0
        else:
            self.steps[idx] = 0

    def observe(self, idx: NDArray[np.int64] | None = None) -> NDArray[Any]:
        """The policy's observations of episodes ``idx`` (all by default)."""
        return self.eps.observe(self.subtask, self._everyone if idx is None else idx)

    def _potential(self) -> NDArray[np.float64] | None:
        """``-distance`` to the goal per episode, when the episodes offer one."""
        if self._distance is None:
            return None
        d = self._distance(self.subtask)
        return None if d is None else -np.asarray(d, dtype=np.float64)

    def step(self, actions: NDArray[Any], active: NDArray[np.bool_] | None = None,
             ) -> StepResult:
        """Step every (active) episode; inactive ones do not change."""
        act = np.ones(self.n, dtype=bool) if active is None else active
        rw = self.rewards
        before = self._potential() if rw.shaping else None
        failed = self.eps.step(actions, act) & act
        self.steps[act] += 1
        reached = self.eps.reached(self.subtask) & act & ~failed
        left = ~self.eps.inside(self.subtask) & act & ~failed & ~reached
        truncated = (self.steps >= self.max_steps) & act & ~(failed | reached | left)
        reward = np.full(self.n, rw.step, dtype=np.float64)
        reward[reached] = rw.goal
        reward[failed] = rw.collision
        reward[left] = rw.leave
        after = self._potential() if before is not None else None
        if before is not None and after is not None:
            terminal = reached | failed | left
            shaped = rw.shaping * (np.where(terminal, 0.0, rw.gamma * after) - before)
            if not rw.failure_shaping:
                shaped[failed | left] = 0.0
            reward += shaped
        reward[~act] = 0.0
        return StepResult(reward, reached, failed, left, truncated)
