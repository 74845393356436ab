"""The controller: run a Pareto path's subtask policies in order, monitored by the task.

Per episode the controller acts with the current subtask's policy on that
subtask's operation-area crop and switches to the next subtask when the current
goal cell is reached. Every step's true letter (the agent's cell) goes to the
task's DFA, which is authoritative:

- **success**: the DFA accepts (the episode stops at once, even before the last
  subtask);
- **failure**, by cause: ``collision``; ``left area`` (the agent left the
  current subtask's operation area or stepped onto one of its excluded cells;
  checked before rejection, since the plan's
  guarantee covers only letters inside the area); ``task violated`` (the DFA
  rejects inside the area: must never happen on a plan from the planner, so it
  is counted and reported);
  ``step cap`` (default 300 steps for the whole episode, the thesis's, and
  for each subtask the cap it was estimated with); ``path ended`` (every subtask
  completed but the task not accepted: impossible for a sound plan).

Simulation is batched and works over any domain (:mod:`moprl.domains`): all
episodes step together through one :class:`~moprl.domains.base.Episodes` batch (the
grid's: one :class:`~moprl.world.core.WorldBatch`); per step there is one policy call per
path stage that some episode is in (a loop over the path, never over episodes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from moprl.defaults import CONTROLLER_STEPS, EPISODES
from moprl.domains.base import Domain, Episodes, LetterColumns, SubtaskSpec
from moprl.domains.grid import GridDomain
from moprl.learning.config import require_learning
from moprl.learning.store import Run
from moprl.subtasks.spec import Subtask
from moprl.tasks import compile
from moprl.tasks.automaton import Dfa
from moprl.world.spec import Cell, World

# Lazy imports: torch, safetensors and moprl.learning.ppo (torch) are imported inside
# the functions that run policies: planning over a run never pays their start-up (about
# 2 s).

if TYPE_CHECKING:
    from stable_baselines3.common.policies import ActorCriticPolicy

    from moprl.learning.domain_run import DomainRun
    from moprl.planning.planner import ParetoPath, Plan

#: Why an episode of a path failed, in the order a report lists them.
CAUSES = ("collision", "task violated", "left area", "step cap", "path ended")
Policy = Callable[[NDArray[np.uint8], bool], NDArray[np.int64]]


@dataclass(frozen=True)
class Simulation:
    """Outcome of simulating a controller.

    :param episodes: number of episodes.
    :param success: per-episode success.
    :param steps: per-episode steps taken.
    :param cause: per-episode failure cause (``""`` for successes).
    :param deterministic: whether actions were greedy.
    :param max_steps: the step cap.
    :param trajectories: optional snapshots of episode 0, one per step
        (:meth:`~moprl.domains.base.Episodes.snapshot`; the grid: the agent's cell and
        the obstacles' cells).
    :param stage: per episode, the index of the path's subtask it ended in (the
        path's length when it completed every subtask); empty when not recorded.
    :param letters: with ``trajectories``, the letter of episode 0 at each snapshot
        (its atoms, sorted): the trace the task's automaton read.
    :param stage_cost: per episode, the steps its last completed subtask took (0 when
        it completed none); empty when not recorded. With :attr:`stage`, the cost of
        the path's last subtask in the episodes that completed it (the pair
        measurement's conditioned cost, :meth:`last_stage_steps`).
    """

    episodes: int
    success: NDArray[np.bool_]
    steps: NDArray[np.int64]
    cause: list[str]
    deterministic: bool
    max_steps: int
    trajectories: list[Any] = field(default_factory=list)
    stage: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    stage_cost: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    letters: list[list[str]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready summary (the per-episode arrays are left out)."""
        return {"episodes": self.episodes, "successes": self.successes,
                "success": self.success_rate, "cost": self.cost,
                "failures": self.failures(), "deterministic": self.deterministic,
                "max_steps": self.max_steps}

    def stage_rates(self, n_stages: int) -> list[tuple[int, int]]:
        """Per subtask of the path: (episodes that started it, episodes that
        completed it); an episode whose task was accepted inside a subtask counts
        as completing it."""
        if self.stage.size != self.episodes:
            raise ValueError("this simulation did not record stages")
        out = []
        for i in range(n_stages):
            started = int(np.count_nonzero(self.stage >= i))
            done = int(np.count_nonzero((self.stage > i) | ((self.stage == i) & self.success)))
            out.append((started, done))
        return out

    def last_stage_steps(self, n_stages: int) -> int:
        """The steps the path's last subtask (index ``n_stages - 1``) took, summed over
        the episodes that completed it by reaching its goal (a task accepted inside it
        is left out: it ended the subtask early)."""
        if self.stage_cost.size != self.episodes:
            raise ValueError("this simulation did not record stage costs")
        return int(self.stage_cost[self.stage >= n_stages].sum())

    @property
    def successes(self) -> int:
        """Number of successful episodes."""
        return int(self.success.sum())

    @property
    def success_rate(self) -> float:
        """Measured success probability."""
        return self.successes / self.episodes

    @property
    def costs(self) -> NDArray[np.float64]:
        """Steps of the successful episodes."""
        out: NDArray[np.float64] = self.steps[self.success].astype(np.float64)
        return out

    @property
    def cost(self) -> float | None:
        """Mean steps of the successful episodes (``None`` if none)."""
        return float(self.costs.mean()) if self.successes else None

    @property
    def cost_std(self) -> float | None:
        """Standard deviation of the successful episodes' steps (``None`` if none)."""
        return float(self.costs.std()) if self.successes else None

    def failures(self) -> dict[str, int]:
        """Failure counts by cause (every cause listed)."""
        return {c: sum(1 for x in self.cause if x == c) for c in CAUSES}


#: Most episodes simulated at once; more run in chunks of this size (chunk ``k``
#: seeded by :func:`chunk_seed`), so memory stays bounded.
SIM_CHUNK = 100_000


def chunk_seed(seed: int, k: int) -> int:
    """The seed of chunk ``k`` of a chunked simulation: ``seed`` itself for the
    first (a run of at most :data:`SIM_CHUNK` episodes is one chunk), then
    independent streams derived from ``(seed, k)``."""
    if k == 0:
        return seed
    return int(np.random.SeedSequence([seed, k]).generate_state(1, np.uint64)[0] >> 1)


def _chunked(one: Callable[[int, int, bool], Simulation], episodes: int, seed: int,
             record: bool) -> Simulation:
    """``episodes`` episodes as chunks of at most :data:`SIM_CHUNK` (chunk ``k``
    seeded by :func:`chunk_seed`), concatenated; ``one(n, seed, record)`` runs one."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1 (got {episodes})")
    if episodes <= SIM_CHUNK:
        return one(episodes, seed, record)
    parts = [one(min(SIM_CHUNK, episodes - first), chunk_seed(seed, k), record and k == 0)
             for k, first in enumerate(range(0, episodes, SIM_CHUNK))]
    return Simulation(episodes, np.concatenate([p.success for p in parts]),
                      np.concatenate([p.steps for p in parts]),
                      [c for p in parts for c in p.cause], parts[0].deterministic,
                      parts[0].max_steps, parts[0].trajectories,
                      np.concatenate([p.stage for p in parts]),
                      np.concatenate([p.stage_cost for p in parts]), parts[0].letters)


def simulate(world: World, path: Sequence[Subtask], policies: Sequence[Policy], dfa: Dfa,
             episodes: int = EPISODES, seed: int = 0, *, max_steps: int = CONTROLLER_STEPS,
             deterministic: bool = False, record: bool = False,
             on_step: Callable[[int, int], None] | None = None,
             subtask_caps: Sequence[int | None] | None = None,
             start: Cell | None = None) -> Simulation:
    """Run the controller of a grid path for ``episodes`` episodes at once (the grid
    domain's episodes through :func:`control`).

    :param world: the world.
    :param path: the subtasks in execution order.
    :param policies: one action function per subtask: ``(crops, deterministic) -> actions``.
    :param dfa: the task's automaton (over the world's letters).
    :param episodes: number of episodes.
    :param seed: seed of the world's randomness (and, via the policies, sampling).
    :param max_steps: step cap per episode (the thesis: 300).
    :param deterministic: greedy instead of sampled actions.
    :param record: keep episode 0's trajectory (for animations).
    :param on_step: called with (step, active episodes) after every step.
    :param subtask_caps: per subtask of the path, the most steps it may take (the
        cap it was estimated with; ``None``: only the overall cap), so that the
        plan's estimate describes what the controller does.
    :param start: the agent's start cell (default: the world's start; the obstacles
        then spawn off it).
    :raises ValueError: with fewer than one episode.
    """
    domain = GridDomain(world, path)
    specs = [domain.subtasks[i] for i in range(len(path))]

    def one(n: int, s: int, rec: bool) -> Simulation:
        # the same episodes either way; a recording draws every obstacle
        eps = domain.episodes(n, s, every_obstacle=rec)
        eps.reset_cell(start)
        return control(eps, specs, policies, dfa, atoms=domain.atoms, max_steps=max_steps,
                       deterministic=deterministic, record=rec, on_step=on_step,
                       subtask_caps=subtask_caps)

    return _chunked(one, episodes, seed, record)


def simulate_domain(domain: Domain, path: Sequence[SubtaskSpec], policies: Sequence[Policy],
                    dfa: Dfa, episodes: int = EPISODES, seed: int = 0, *,
                    max_steps: int = CONTROLLER_STEPS, deterministic: bool = False,
                    record: bool = False, on_step: Callable[[int, int], None] | None = None,
                    subtask_caps: Sequence[int | None] | None = None,
                    from_first: bool = False) -> Simulation:
    """Run the controller of a path over any domain (see :func:`control`).

    :param domain: the domain.
    :param path: its subtasks in execution order.
    :param from_first: start every episode at the first subtask's start instead of
        the domain's initial state (pair measurement).
    The other parameters are :func:`simulate`'s.
    """
    def one(n: int, s: int, rec: bool) -> Simulation:
        eps = domain.episodes(n, s)
        eps.reset(path[0] if from_first and path else None)
        return control(eps, path, policies, dfa, atoms=domain.atoms, max_steps=max_steps,
                       deterministic=deterministic, record=rec, on_step=on_step,
                       subtask_caps=subtask_caps)

    return _chunked(one, episodes, seed, record)


def control(eps: Episodes, path: Sequence[SubtaskSpec], policies: Sequence[Policy], dfa: Dfa,
            *, atoms: Sequence[str], max_steps: int = CONTROLLER_STEPS,
            deterministic: bool = False, record: bool = False,
            on_step: Callable[[int, int], None] | None = None,
            subtask_caps: Sequence[int | None] | None = None) -> Simulation:
    """The controller over a batch of episodes that have just been reset.

    :param eps: the episodes (:class:`~moprl.domains.base.Episodes`).
    :param path: the subtasks in execution order.
    :param policies: one action function per subtask: ``(observations, deterministic)
        -> actions``.
    :param dfa: the task's automaton.
    :param atoms: the domain's atoms (the bit order of ``eps.letters()``).
    The other parameters are :func:`simulate`'s.
    """
    episodes = eps.n
    columns = LetterColumns(tuple(atoms), dfa.column, getattr(eps, "letter_of", None))
    table, accepting, rejecting = dfa.table, dfa.accepting, dfa.rejecting
    q = np.full(episodes, dfa.initial, dtype=np.int64)
    q = table[q, columns(eps.letters())]
    stage = np.zeros(episodes, dtype=np.int64)
    success = accepting[q].copy()
    cause = ["" for _ in range(episodes)]
    active = ~success & ~rejecting[q]
    for i in np.flatnonzero(rejecting[q]).tolist():
        cause[i] = "task violated"
    steps = np.zeros(episodes, dtype=np.int64)
    if not path:
        for i in np.flatnonzero(active).tolist():
            cause[i] = "path ended"
        active[:] = False
    traj: list[Any] = []
    last = max(len(path) - 1, 0)
    no_cap = np.iinfo(np.int64).max
    caps = np.array([no_cap if c is None else int(c)
                     for c in (subtask_caps or [None] * len(path))] or [no_cap],
                    dtype=np.int64)
    if caps.size != max(len(path), 1):
        raise ValueError(f"{caps.size} subtask caps for a path of {len(path)} subtasks")
    stage_steps = np.zeros(episodes, dtype=np.int64)
    stage_cost = np.zeros(episodes, dtype=np.int64)
    trace: list[list[str]] = []
    decode = getattr(eps, "letter_of", None)  # episodes whose letters are codes

    def letter_of_first(masks: NDArray[np.uint64]) -> list[str]:
        code = int(masks[0])
        if decode is not None:
            return sorted(decode(code))
        return sorted(a for i, a in enumerate(atoms) if code >> i & 1)

    if record:
        traj.append(eps.snapshot(0))
        trace.append(letter_of_first(eps.letters()))
    t = 0
    while active.any():
        chosen = []
        for k in np.unique(stage[active]).tolist():
            idx = np.flatnonzero(active & (stage == k))
            chosen.append((idx, np.asarray(policies[k](eps.observe(path[k], idx),
                                                       deterministic))))
        first = chosen[0][1]  # discrete (N,) or continuous (N, d) actions
        actions = np.zeros((episodes, *first.shape[1:]), dtype=first.dtype)
        for idx, acts in chosen:
            actions[idx] = acts
        collided = eps.step(actions, active)
        t += 1
        steps[active] += 1
        stage_steps[active] += 1
        if record:
            traj.append(eps.snapshot(0))
            trace.append(letter_of_first(eps.letters()))
        newly: dict[str, NDArray[np.bool_]] = {}
        newly["collision"] = collided & active
        live = active & ~collided
        q = np.where(live, table[q, columns(eps.letters())], q)
        accepted = live & accepting[q]
        success |= accepted
        live &= ~accepted
        cur = np.minimum(stage, last)
        in_area = np.zeros(episodes, dtype=bool)
        reached = np.zeros(episodes, dtype=bool)
        for k in np.unique(cur[live]).tolist():
            sel = live & (cur == k)
            in_area[sel] = eps.inside(path[k])[sel]
            reached[sel] = eps.reached(path[k])[sel]
        newly["left area"] = live & ~in_area
        live &= in_area
        newly["task violated"] = live & rejecting[q]
        live &= ~rejecting[q]
        reached &= live
        stage = np.where(reached, stage + 1, stage)
        stage_cost[reached] = stage_steps[reached]
        stage_steps[reached] = 0
        newly["path ended"] = live & (stage >= len(path))
        live &= stage < len(path)
        capped = (steps >= max_steps) | (stage_steps >= caps[np.minimum(stage, last)])
        newly["step cap"] = live & capped
        live &= ~capped
        for name, mask in newly.items():
            for i in np.flatnonzero(mask).tolist():
                cause[i] = name
        active = live
        if on_step is not None:
            on_step(t, int(active.sum()))
    return Simulation(episodes, success, steps, cause, deterministic, max_steps, traj,
                      stage, stage_cost, trace)


def torch_policy(policy: ActorCriticPolicy, greedy: bool = False) -> Policy:
    """Wrap an SB3 policy as a controller action function.

    :param policy: the SB3 policy.
    :param greedy: always act greedily (the subtask's estimated execution mode);
        otherwise greedy only when the controller asks for it.
    """
    from moprl.learning.ppo import policy_actions

    def act(obs: NDArray[np.uint8], deterministic: bool) -> NDArray[np.int64]:
        return policy_actions(policy, obs, deterministic or greedy)

    return act


def load_path_policies(run: Run, path: Sequence[Subtask], seed: int = 0) -> list[Policy]:
    """Load (hash-verified, safetensors) the policies of a path's subtasks, each
    acting in the execution mode (greedy or sampled) it was estimated with."""
    require_learning("running the policies")
    import torch

    from moprl.learning.export import load_policy, run_config

    torch.manual_seed(seed)
    torch.set_num_threads(1)
    config = run_config(run)
    cache: dict[str, Policy] = {}
    out = []
    for sub in path:
        if sub.name not in cache:
            policy = load_policy(run, sub.name, config)
            stats = run.statistics.get(sub.name)
            cache[sub.name] = torch_policy(policy, stats is not None and stats.deterministic)
        out.append(cache[sub.name])
    return out


def simulate_path(run: Run, result: Plan, path: ParetoPath, episodes: int = EPISODES,
                  seed: int = 0, *,
                  deterministic: bool = False, max_steps: int = CONTROLLER_STEPS,
                  record: bool = False, dfa: Dfa | None = None) -> tuple[Simulation, Dfa]:
    """Simulate one Pareto path of a plan made over a trained run.

    :param run: a :class:`moprl.learning.store.Run` (world, manifest, weights).
    :param result: the :class:`moprl.planning.Plan` the path belongs to.
    :param path: one of ``result.paths``.
    :param dfa: the task's DFA over the world's letters, when already compiled
        (as returned by an earlier call); compiled here otherwise.
    :return: the simulation and the task's DFA over the world's letters.
    """
    world = run.world
    subs = [result.product.hlm.subtasks[n] for n in path.subtasks]
    policies = load_path_policies(run, subs, seed)
    caps = [run.statistics[s.name].max_steps if s.name in run.statistics else None
            for s in subs]
    if dfa is None:
        dfa = compile(result.formula, letters=world.letters)
    return simulate(world, subs, policies, dfa, episodes, seed, max_steps=max_steps,
                    deterministic=deterministic, record=record, subtask_caps=caps), dfa


def simulate_domain_path(run: DomainRun, result: Plan, path: ParetoPath,
                         episodes: int = EPISODES, seed: int = 0, *,
                         deterministic: bool = False, max_steps: int = CONTROLLER_STEPS,
                         record: bool = False, dfa: Dfa | None = None,
                         ) -> tuple[Simulation, Dfa]:
    """:func:`simulate_path` for a domain's run: the path's policies (each in its
    estimated mode, capped at its subtask's steps) over the domain's episodes, the
    task's DFA over the domain's letters."""
    from moprl.learning.domain import load_policies

    subs = run.subtasks
    names = list(path.subtasks)
    specs = [subs[n] for n in names]
    if dfa is None:
        dfa = compile(result.formula, letters=run.domain.letters)
    policies = load_policies(run, names, seed)
    sim = simulate_domain(run.domain, specs, policies, dfa, episodes, seed,
                          max_steps=max_steps, deterministic=deterministic, record=record,
                          subtask_caps=[s.max_steps for s in specs])
    return sim, dfa
