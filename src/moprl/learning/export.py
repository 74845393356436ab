"""A trained subtask policy outside moprl: as a plain torch module, or as a
stable-baselines3 ``PPO`` object that predicts and trains on.

>>> from moprl.learning import load_run
>>> from moprl.learning.export import load_policy, greedy_module, ppo_model
>>> run = load_run("runs/fr")                            # doctest: +SKIP
>>> policy = load_policy(run, "start->d1")               # an SB3 ActorCriticPolicy
>>> net = greedy_module(run, "start->d1")                # torch.nn.Module: crops -> actions
>>> model = ppo_model(run, "start->d1")                  # SB3 PPO: predict, learn, save

A policy observes its subtask's operation-area crop: ``uint8`` codes of shape
``(height, width)`` of the area (:class:`moprl.subtasks.env.SubtaskBatch`'s
``observe()``, the ``moprl/<World>-Subtask-v0`` environment's observation) and acts with
0 up, 1 right, 2 down, 3 left. The weights are read only from inside the run, checked
against the manifest's SHA-256 and refused when damaged or holding NaN (as the
controller does), never unpickled.
"""

from __future__ import annotations

from typing import Any, cast

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from moprl import numerics
from moprl.learning.config import PpoConfig
from moprl.learning.store import Run, RunError, verify_weights

numerics.configure_torch()  # pinned numerics: one torch thread, no oneDNN

__all__ = ["GreedyModule", "greedy_module", "load_policy", "ppo_model", "run_config"]


def run_config(run: Run) -> PpoConfig:
    """The learner settings a run was trained with (from its manifest)."""
    settings = run.manifest.hyperparameters if run.manifest is not None else None
    return PpoConfig.from_json(dict(settings or {}),
                               f"{run.path / 'manifest.json'}: hyperparameters")


def _subtask(run: Run, name: str) -> Any:
    for sub in run.subtasks:
        if sub.name == name:
            return sub
    names = ", ".join(s.name for s in run.subtasks[:10])
    raise RunError(f"run {run.path} has no subtask {name!r} (it has {names}"
                   f"{', ...' if len(run.subtasks) > 10 else ''})")


def load_policy(run: Run, name: str, config: PpoConfig | None = None) -> ActorCriticPolicy:
    """Subtask ``name``'s trained policy (an SB3 ``ActorCriticPolicy``, a
    ``torch.nn.Module``) in evaluation mode.

    :param run: the run (:func:`moprl.learning.load_run`).
    :param name: the subtask.
    :param config: the run's learner settings (default: read from its manifest).
    :raises moprl.learning.RunError: for a missing, damaged or non-finite weights file.
    """
    from moprl.learning.ppo import make_policy

    sub = _subtask(run, name)
    cfg = config if config is not None else run_config(run)
    weights = verify_weights(run.path, sub.name, run.manifest)
    policy = make_policy(run.world, sub, cfg, loading=True)
    try:
        policy.load_state_dict(load_file(str(weights)))
    except (SafetensorError, RuntimeError, KeyError, ValueError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc)
        raise RunError(f"{weights}: not the safetensors weights of subtask {sub.name!r} for "
                       f"this run's network ({first}); retrain it", hint="retrain") from None
    bad = sorted(k for k, t in policy.state_dict().items()
                 if t.is_floating_point() and not bool(torch.isfinite(t).all()))
    if bad:
        raise RunError(f"{weights}: the weights of subtask {sub.name!r} hold NaN or infinite "
                       f"values ({', '.join(bad[:3])}); retrain it", hint="retrain")
    policy.set_training_mode(False)
    return policy


class GreedyModule(nn.Module):
    """A subtask policy as a plain module: ``forward(crops)`` takes ``uint8`` or float
    crops ``(batch, height, width)`` and returns the greedy actions ``(batch,)``;
    :meth:`logits` the action logits ``(batch, 4)``.

    :param policy: the SB3 policy (:func:`load_policy`).
    """

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def logits(self, crops: torch.Tensor) -> torch.Tensor:
        """Action logits (``batch, 4``) of the crops."""
        dist = self.policy.get_distribution(crops.to(torch.float32))
        categorical = cast(torch.distributions.Categorical, dist.distribution)
        out: torch.Tensor = categorical.logits
        return out

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        """The greedy actions (``batch,``)."""
        return self.logits(crops).argmax(dim=-1)


def greedy_module(run: Run, name: str) -> GreedyModule:
    """Subtask ``name``'s policy as a :class:`GreedyModule` (evaluation mode)."""
    return GreedyModule(load_policy(run, name)).eval()


def ppo_model(run: Run, name: str, seed: int = 0, n_envs: int | None = None) -> PPO:
    """Subtask ``name``'s policy inside a stable-baselines3 ``PPO`` object with the
    run's settings and the subtask's training environment: ``predict`` acts,
    ``learn`` trains on from the trained weights, ``save`` writes SB3's own format.

    :param seed: the environments' and PPO's seed.
    :param n_envs: parallel training environments (default: the run's).
    """
    from dataclasses import replace

    from moprl.learning.blas import use_openblas
    from moprl.learning.ppo import (
        ActionScorerPolicy,
        OneHotCrop,
        extractor_kwargs,
        sb3_optimizer_kwargs,
    )
    from moprl.learning.vecenv import SubtaskVecEnv

    sub = _subtask(run, name)
    cfg = run_config(run)
    trained = load_policy(run, name, cfg)
    env = SubtaskVecEnv(run.world, sub, n_envs or cfg.n_envs, seed=seed,
                        max_steps=cfg.max_steps, rewards=replace(cfg.rewards, gamma=cfg.gamma))
    policy_class = ActionScorerPolicy if cfg.action_features else ActorCriticPolicy
    model = PPO(policy_class, env, n_steps=cfg.n_steps,
                batch_size=min(cfg.batch_size, cfg.n_steps * env.num_envs),
                n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                gae_lambda=cfg.gae_lambda, ent_coef=cfg.ent_coef, clip_range=cfg.clip_range,
                seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(cfg.net_arch),
                               "optimizer_kwargs": sb3_optimizer_kwargs(),
                               "features_extractor_class": OneHotCrop,
                               "features_extractor_kwargs": extractor_kwargs(run.world, sub,
                                                                             cfg)})
    use_openblas(model.policy)
    model.policy.load_state_dict(trained.state_dict())
    model.policy.set_training_mode(False)
    return model
