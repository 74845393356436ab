"""Learning subtask policies over any domain (torch, stable-baselines3).

One stable-baselines3 PPO policy per subtask (Schulman et al., 2017), an MLP over
the domain's observation (:meth:`~moprl.domains.base.Domain.observation_space`),
categorical for a ``Discrete`` action space and Gaussian for a ``Box`` one (actions
clipped to the box). The episodes are :class:`~moprl.domains.subtask.SubtaskEpisodes`
(the subtask's rules over the domain's batch), seen by SB3 as one VecEnv. After
training each policy is estimated as the grid's are: the execution mode (greedy or
sampled) picked on :data:`~moprl.defaults.PICK_EPISODES` episodes of each (greedy
unless sampling is clearly safer, :func:`greedy_unless_worse`), then
``episodes`` fresh episodes give the success rate and the mean steps of the
successes (:class:`~moprl.learning.store.SubtaskStats`).

:func:`train_domain` trains every subtask of a domain in turn into a run directory
(:mod:`moprl.learning.domain_run`), writing the manifest after each subtask, and
resumes a run trained with the same settings; :func:`load_policies` loads a
path's policies (hash-verified safetensors) as controller action functions.

The grid keeps its own learners (:mod:`moprl.learning.ppo`, ``batched``), which read
the grid's crops with features made for them.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from safetensors.torch import load_file, save_file
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy

from moprl import numerics
from moprl.defaults import PICK_EPISODES
from moprl.domains.base import Domain, SubtaskSpec
from moprl.domains.registry import DomainSource
from moprl.domains.subtask import SubtaskEpisodes
from moprl.learning.config import TARGET_CAP, PpoConfig
from moprl.learning.domain_run import DomainRun, load_domain_run
from moprl.learning.ppo import _Progress, learn, sb3_learning_rate, sb3_optimizer_kwargs
from moprl.learning.store import RunError, SubtaskStats, WeightsRecord, run_lock, sha256_file
from moprl.learning.store import verify_weights as _verify
from moprl.learning.target import (
    TrainingRecord,
    decide,
    staged_estimate,
    target_episodes,
    target_goal,
)
from moprl.learning.train import EXTEND_SEED, forked_map, subtask_seed
from moprl.learning.vecenv import BatchVecEnv

numerics.configure_torch()  # pinned numerics: one torch thread, no oneDNN

Policy = Callable[[NDArray[Any], bool], NDArray[Any]]


class DomainVecEnv(BatchVecEnv):
    """``n_envs`` episodes of one subtask of a domain, as an SB3 VecEnv.

    :param episodes: the subtask's episodes.
    :param action_space: the policy's action space.
    """

    def __init__(self, episodes: SubtaskEpisodes, action_space: spaces.Space[Any]) -> None:
        self.batch = episodes
        space = episodes.domain.observation_space(episodes.subtask)
        super().__init__(episodes.n, space, action_space)

    def observe(self) -> NDArray[Any]:
        return self.batch.observe()

    def reset_batch(self, mask: NDArray[np.bool_] | None) -> None:
        self.batch.reset(mask)

    def step_batch(self, actions: NDArray[Any],
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.bool_]]:
        res = self.batch.step(_clip(self.action_space, actions))
        return res.reward, res.done, res.truncated, res.reached


def _clip(space: spaces.Space[Any], actions: NDArray[Any]) -> NDArray[Any]:
    if isinstance(space, spaces.Box):
        out: NDArray[Any] = np.clip(actions, space.low, space.high)
        return out
    return actions


def make_policy(domain: Domain, subtask: SubtaskSpec, config: PpoConfig) -> ActorCriticPolicy:
    """An untrained MLP policy for ``subtask`` (the network training builds)."""
    return ActorCriticPolicy(domain.observation_space(subtask), domain.action_space(subtask),
                             lambda _: config.learning_rate, net_arch=list(config.net_arch))


def train_policy(domain: Domain, subtask: SubtaskSpec, steps: int, seed: int,
                 config: PpoConfig, report: Callable[[int, int, int], None] | None = None,
                 ) -> ActorCriticPolicy:
    """Train a PPO policy for ``subtask`` with ``steps`` environment steps.

    :param domain: the domain.
    :param subtask: one of its subtasks.
    :param steps: training budget (environment steps).
    :param seed: seed of PPO and of the episodes.
    :param config: learner settings (``n_envs``, ``n_steps``, ``batch_size``,
        ``n_epochs``, ``learning_rate``, ``gamma``, ``gae_lambda``, ``ent_coef``,
        ``clip_range``, ``net_arch``, ``rewards``; the step cap is the subtask's).
    :param report: called after each rollout with (steps, episodes, successes).
    """
    return _train(domain, subtask, steps, seed, config, report)[0]


def _train(domain: Domain, subtask: SubtaskSpec, steps: int, seed: int, config: PpoConfig,
           report: Callable[[int, int, int], None] | None = None,
           init: dict[str, torch.Tensor] | None = None,
           ) -> tuple[ActorCriticPolicy, int]:
    """:func:`train_policy`, and the environment steps it took (whole rollouts).

    :param init: weights to continue from (a later round of training to a target)."""
    torch.set_num_threads(1)
    # the shaping term is the plain potential difference (its discount 1): with the
    # learner's 0.99 a state d steps from the goal pays 0.01 d per step for standing
    # still, which on a domain's longer distances (20 and more) rivals reaching the
    # goal and stalls learning (measured on the rooms' two-door subtasks: no success
    # at 40k steps with 0.99, every episode with 1)
    rewards = replace(config.rewards, gamma=1.0)
    episodes = SubtaskEpisodes(domain, subtask, config.n_envs, seed, rewards=rewards)
    env = DomainVecEnv(episodes, domain.action_space(subtask))
    batch = min(config.batch_size, config.n_steps * config.n_envs)
    model = PPO(ActorCriticPolicy, env, n_steps=config.n_steps, batch_size=batch,
                n_epochs=config.n_epochs, learning_rate=sb3_learning_rate(config, steps),
                gamma=config.gamma, gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
                clip_range=config.clip_range, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(config.net_arch),
                               "optimizer_kwargs": sb3_optimizer_kwargs()})
    if init is not None:
        model.policy.load_state_dict(init)
    if steps > 0:
        learn(model, steps, _Progress(report))
    policy: ActorCriticPolicy = model.policy
    policy.set_training_mode(False)
    return policy, int(model.num_timesteps)


@torch.no_grad()
def act(policy: ActorCriticPolicy, obs: NDArray[Any], deterministic: bool) -> NDArray[Any]:
    """The policy's actions for a batch of observations (Box actions clipped)."""
    dist = policy.get_distribution(torch.as_tensor(obs, dtype=torch.float32))
    actions: NDArray[Any] = dist.get_actions(deterministic=deterministic).numpy()
    space = policy.action_space
    if isinstance(space, spaces.Discrete):
        return actions.astype(np.int64)
    return _clip(space, actions.astype(np.float32))


def estimate(policy: ActorCriticPolicy, domain: Domain, subtask: SubtaskSpec, episodes: int,
             seed: int, deterministic: bool = False) -> SubtaskStats:
    """``episodes`` fresh episodes of the policy: success rate and the mean steps of
    the successful ones (cap: the subtask's ``max_steps``)."""
    return _estimate(policy, domain, subtask, episodes, seed, deterministic)[0]


def _estimate(policy: ActorCriticPolicy, domain: Domain, subtask: SubtaskSpec, episodes: int,
              seed: int, deterministic: bool,
              completion: dict[str, int] | None = None) -> tuple[SubtaskStats, int]:
    """:func:`estimate`, and the environment steps it took.

    :param completion: if given, counts the letter that held at each completion (key:
        its atoms joined by ``,`` in the domain's order; ``""`` for none)."""
    torch.manual_seed(seed)
    batch = SubtaskEpisodes(domain, subtask, episodes, seed)
    batch.reset()
    active = np.ones(episodes, dtype=bool)
    success = np.zeros(episodes, dtype=bool)
    steps = np.zeros(episodes, dtype=np.int64)
    actions: NDArray[Any] | None = None
    while active.any():
        live = np.flatnonzero(active)
        chosen = act(policy, batch.observe(live), deterministic)
        if actions is None:
            actions = np.zeros((episodes, *chosen.shape[1:]), dtype=chosen.dtype)
        actions[live] = chosen
        res = batch.step(actions, active)
        done = res.done & active
        success |= res.reached & active
        if completion is not None and (res.reached & active).any():
            _count_letters(domain, batch, res.reached & active, completion)
        steps[done] = batch.steps[done]
        active &= ~done
    return (SubtaskStats.from_episodes(success, steps, deterministic, subtask.max_steps),
            int(steps.sum()))


def _count_letters(domain: Domain, batch: SubtaskEpisodes, which: NDArray[np.bool_],
                   counts: dict[str, int]) -> None:
    """Add the letters of the episodes ``which`` to ``counts`` (see :func:`_estimate`)."""
    codes = np.asarray(batch.eps.letters())[which]
    decode = getattr(batch.eps, "letter_of", None)
    for code, n in zip(*np.unique(codes, return_counts=True), strict=True):
        atoms = (sorted(decode(int(code)), key=domain.atoms.index) if decode is not None
                 else [a for i, a in enumerate(domain.atoms) if int(code) >> i & 1])
        key = ",".join(atoms)
        counts[key] = counts.get(key, 0) + int(n)


def greedy_unless_worse(greedy: SubtaskStats, sampled: SubtaskStats) -> bool:
    """The domain learner's mode: greedy unless sampling succeeds more often by more
    than two standard errors of the difference of the two rates (then sampling);
    within that, :func:`~moprl.learning.store.greedy_wins`' rule would often pick a
    sampled policy that is no safer but twice as slow (measured on the rooms: 18.5
    steps sampled against 9.6 greedy per door, at 0.998 against 0.99), and a long path
    then runs out of its step budget."""
    n_g, n_s = max(greedy.episodes, 1), max(sampled.episodes, 1)
    p, q = greedy.success, sampled.success
    se = math.sqrt(p * (1 - p) / n_g + q * (1 - q) / n_s)
    if q - p > 2 * se:
        return False
    return p > 0 or q == 0


@dataclass(frozen=True)
class _Trained:
    """One subtask's training, as a worker returns it."""

    name: str
    state: dict[str, Any]
    stats: SubtaskStats
    samples: int
    seconds: float
    training: dict[str, Any] | None = None
    completion: dict[str, int] | None = None


#: The domain a forked worker trains on (set before the pool forks).
_WORKER_DOMAIN: Domain | None = None


def _train_one(index: int, steps: int, seed: int, episodes: int,
               config: PpoConfig) -> _Trained:
    """Train, pick the mode and estimate subtask ``index`` of the worker's domain."""
    domain = _WORKER_DOMAIN
    assert domain is not None
    sub = domain.subtasks[index]
    t0 = time.perf_counter()
    if config.target is not None:
        return _train_to_target(domain, sub, steps, seed, episodes, config, t0)
    s = subtask_seed(seed, sub.name)
    policy, samples = _train(domain, sub, steps, s, config)
    greedy, picked = _pick(policy, domain, sub, s, config)
    letters: dict[str, int] = {}
    stats, n3 = _estimate(policy, domain, sub, episodes, s + 1, greedy, letters)
    return _Trained(sub.name, _state(policy), stats, samples + picked + n3,
                    time.perf_counter() - t0, completion=letters)


def _state(policy: ActorCriticPolicy) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().contiguous() for k, v in policy.state_dict().items()}


def _pick(policy: ActorCriticPolicy, domain: Domain, sub: SubtaskSpec, seed: int,
          config: PpoConfig) -> tuple[bool, int]:
    """The execution mode (greedy?) and the environment steps its choice took."""
    if not config.pick_mode:
        return False, 0
    g, n1 = _estimate(policy, domain, sub, PICK_EPISODES, seed + 2, True)
    r, n2 = _estimate(policy, domain, sub, PICK_EPISODES, seed + 2, False)
    return greedy_unless_worse(g, r), n1 + n2


def _train_to_target(domain: Domain, sub: SubtaskSpec, steps: int, seed: int, episodes: int,
                     config: PpoConfig, t0: float) -> _Trained:
    """Train ``sub`` in rounds of ``steps`` until the lower end of the 95%
    Clopper-Pearson interval of its estimate reaches ``config.target`` or the next round
    would pass its cap of steps: the grid's rule (:mod:`moprl.learning.target`; a
    domain has no exact optimum), every round of one subtask in this process. Round 1
    is the fixed-budget training with the same seed; each later round continues from
    the best round's weights (or afresh after two rounds without a better estimate)
    with its own seed; the best round's weights and estimate are kept."""
    target = config.target
    assert target is not None
    goal, reason = target_goal(target, None)
    cap = config.target_steps or TARGET_CAP * steps
    n_est = target_episodes(target, episodes)
    record = TrainingRecord()
    best: tuple[dict[str, torch.Tensor], SubtaskStats, dict[str, int]] | None = None
    samples = 0
    while record.stopped is None:
        r = record.rounds + 1
        s = subtask_seed(seed, sub.name if r == 1 else f"{sub.name}/round{r}")
        init = None if record.fresh or best is None else best[0]
        policy, n = _train(domain, sub, steps, s, config, init=init)
        greedy, picked = _pick(policy, domain, sub, s, config)
        samples += n + picked
        spent: list[int] = []
        letters: dict[str, int] = {}

        def run(k: int, stage: int, _: list[int], policy: ActorCriticPolicy = policy,
                s: int = s, greedy: bool = greedy, spent: list[int] = spent,
                letters: dict[str, int] = letters) -> list[SubtaskStats]:
            got, used = _estimate(policy, domain, sub, k, s + 1 + EXTEND_SEED * stage, greedy,
                                  letters)
            spent.append(used)
            return [got]

        (stats,) = staged_estimate(run, 1, n_est, target)
        samples += sum(spent)
        record, is_best = decide(record, stats, steps, goal, reason, cap)
        if is_best:
            best = (_state(policy), stats, letters)
    assert best is not None
    return _Trained(sub.name, best[0], best[1], samples, time.perf_counter() - t0,
                    record.to_json(), best[2])


def train_domain(domain: Domain, out: str | Path, steps: int, seed: int = 0, *,
                 episodes: int = 600, config: PpoConfig | None = None,
                 only: Iterable[str] | None = None, workers: int = 1,
                 on_subtask: Callable[[str, SubtaskStats, float], None] | None = None,
                 source: DomainSource | None = None) -> DomainRun:
    """Train and estimate the subtasks of ``domain`` into the run directory ``out``.

    A run already there, trained on this domain with the same seed, budget, episodes
    and settings, is resumed (finished subtasks are kept); one trained otherwise is
    refused (:class:`~moprl.learning.store.RunError`), never overwritten. Every
    subtask's numbers depend only on the run's seed and its name, not on ``only``,
    ``workers`` or what an earlier call trained.

    :param domain: the domain.
    :param out: the run directory.
    :param steps: training budget per subtask (environment steps; PPO trains whole
        rollouts, so up to one rollout more).
    :param seed: the run's seed (each subtask's: from it and its name).
    :param episodes: estimation episodes per subtask.
    :param config: learner settings (default :class:`PpoConfig`'s).
    :param only: train only these subtasks (default: all); the others stay untrained.
    :param workers: processes training subtasks side by side (forked; 1: this one).
    :param on_subtask: called after each subtask with (name, statistics, seconds).
    :param source: where ``domain`` comes from (a built-in name or an entry point and
        its arguments, :mod:`moprl.domains.registry`), recorded so that
        :func:`~moprl.learning.load_run` opens the run from its directory.
    """
    global _WORKER_DOMAIN
    # the risk shield reads a grid world's obstacles: no domain learner uses it
    config = replace(config if config is not None else PpoConfig(), shield=False)
    path = Path(out)
    run = DomainRun(path, domain, seed, steps, episodes, config, source=source)
    if (path / "manifest.json").exists():
        old = load_domain_run(domain, path)
        if (old.seed, old.steps, old.episodes, old.config) != (seed, steps, episodes, config):
            raise RunError(f"{path}: trained with other settings (seed, steps, episodes or "
                           "learner); choose another directory", hint="out")
        run = old
        if run.source is None:
            run.source = source
    names = {s.name for s in domain.subtasks}
    wanted = names if only is None else set(only)
    unknown = sorted(wanted - names)
    if unknown:
        raise RunError(f"no subtask named {', '.join(map(repr, unknown))} in domain "
                       f"{domain.name!r}")
    todo = [i for i, sub in enumerate(domain.subtasks) if sub.name in wanted
            and not (sub.name in run.statistics and sub.name in run.weights)]
    here = numerics.state()
    conflict = numerics.resume_conflict(run.numerics, here)
    if todo and run.statistics and conflict:
        raise RunError(f"{path}: trained with {conflict}, or choose another directory",
                       hint="out")
    if todo:
        run.numerics = numerics.merge([run.numerics if run.statistics else None, here])
    path.mkdir(parents=True, exist_ok=True)
    with run_lock(path):
        (path / "policies").mkdir(exist_ok=True)

        def keep(i: int, got: _Trained) -> None:
            file = f"policies/{i}.safetensors"
            tmp = path / f"policies/.{i}.tmp"
            save_file(got.state, str(tmp))
            tmp.replace(path / file)
            run.statistics[got.name] = got.stats
            run.weights[got.name] = WeightsRecord(file, sha256_file(path / file))
            run.samples[got.name] = got.samples
            run.seconds[got.name] = got.seconds
            if got.training is not None:
                run.training[got.name] = got.training
            if got.completion is not None:
                run.completion[got.name] = got.completion
            run.save()
            if on_subtask is not None:
                on_subtask(got.name, got.stats, got.seconds)

        _WORKER_DOMAIN = domain
        try:
            one = functools.partial(_train_one, steps=steps, seed=seed, episodes=episodes,
                                    config=config)
            for i, got in zip(todo, forked_map(one, todo, workers), strict=True):
                keep(i, got)
        finally:
            _WORKER_DOMAIN = None
        run.save()
    return run


def load_policies(run: DomainRun, names: Sequence[str], seed: int = 0) -> list[Policy]:
    """The policies of subtasks ``names`` as controller action functions, each acting
    in the mode it was estimated with (hash-verified safetensors; nothing else is
    loaded)."""
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    subs = run.subtasks
    cache: dict[str, Policy] = {}
    out = []
    doc = {"weights": {k: v.to_json() for k, v in run.weights.items()}}
    for name in names:
        if name not in cache:
            file = _verify(run.path, name, doc)
            policy = make_policy(run.domain, subs[name], run.config)
            try:
                policy.load_state_dict(load_file(str(file)))
            except (RuntimeError, KeyError, ValueError, OSError) as exc:
                raise RunError(f"{file}: not the weights of subtask {name!r} for this "
                               f"run's network ({str(exc).splitlines()[0]}); retrain it",
                               hint="retrain") from None
            policy.set_training_mode(False)
            stats = run.statistics.get(name)
            greedy = stats is not None and stats.deterministic

            def fn(obs: NDArray[Any], deterministic: bool,
                   p: ActorCriticPolicy = policy, g: bool = greedy) -> NDArray[Any]:
                return act(p, obs, deterministic or g)

            cache[name] = fn
        out.append(cache[name])
    return out
