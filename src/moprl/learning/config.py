"""PPO hyper-parameters: :class:`PpoConfig`, without importing torch.

The command line, the run manifest and the planners read and write these
settings; keeping them apart from :mod:`moprl.learning.ppo` (which imports torch
and stable-baselines3, about 2 s) keeps commands that only need the settings fast.
What each setting does and why it has its default: :mod:`moprl.learning.ppo`.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

from moprl.defaults import PRESET_LEARNERS, SUBTASK_STEPS
from moprl.errors import MoprlError
from moprl.extras import require
from moprl.io import read_input_text
from moprl.subtasks.env import DEFAULT_REWARDS, NUM_CODES, THESIS_REWARDS, Rewards

#: The learners :class:`PpoConfig` can select.
LEARNERS = ("sb3", "batched", "numpy")
#: The learners that train a group of subtasks as one stacked model.
BATCHED = ("batched", "numpy")
#: The step-size schedules :class:`PpoConfig` can select.
LR_SCHEDULES = ("constant", "linear")


@dataclass(frozen=True)
class PpoConfig:
    """PPO hyper-parameters (the reasoning: :mod:`moprl.learning.ppo`).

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
    :param window: radius of the agent-centred window of
        :class:`~moprl.learning.ppo.OneHotCrop`.
    :param action_features: the per-action risk/progress/blocked/leave features of
        :class:`~moprl.learning.ppo.OneHotCrop`, scored by
        :class:`~moprl.learning.ppo.ActionScorerPolicy`'s head.
    :param crop_features: the one-hot crop in :class:`~moprl.learning.ppo.OneHotCrop`'s
        features.
    :param rewards: the reward of each event and the shaping weight.
    :param pick_mode: choose greedy or sampled execution per subtask on
        held-apart episodes (see :func:`~moprl.learning.ppo.pick_mode`); ``False``: always sampled.
    :param codes: number of cell codes one-hot encoded (runs written before the
        excluded-cell code existed used 7).
    :param learner: ``"numpy"`` (the default preset's since 0.3;
        :mod:`moprl.learning.numpy_batched`: the same algorithm and network for
        ``group`` subtasks at once in one process, in numpy with its gradient by hand,
        no torch in the workers), ``"batched"`` (:mod:`moprl.learning.batched`: the
        same in torch, 0.2's default; other rounding, so other numbers for a seed) or
        ``"sb3"`` (stable-baselines3's PPO, one process per subtask; the thesis
        preset, and runs written before the batched learner existed).
    :param group: the most subtasks per batched model (a performance setting only: a
        policy is bitwise the same in any group, so runs with another value resume).
        20 measured best on two cores (nine rooms: 157 s against 176 s with 10 in
        one sequence of runs; ``benchmarks/README.md``, "Scale").
    :param lr_schedule: ``"constant"`` or ``"linear"`` (the step size falls linearly
        over the rollouts, see :func:`lr_fraction`).
    :param target: train each subtask in rounds until the lower end of the 95%
        Clopper-Pearson interval of its estimated success reaches ``target`` (or its
        exact optimum minus :data:`TARGET_SLACK`, where that is lower), or until
        ``target_steps`` (``moprl train --target``; docs/learning.md, "Training to a
        target"). ``None`` (default): one round of the budget, as the thesis.
    :param target_steps: the most steps one subtask may take with ``target``, restarts
        included (default: :data:`TARGET_CAP` times the per-subtask budget).
    :param shield: the risk shield of the per-action features (needs
        ``action_features``): the risk of a move also counts the chance that the
        obstacle now on its target cell leaves it and a neighbouring one enters, and a
        move riskier than the least risky of the four (leaving the area counts as
        certain failure) is never taken (masked in training and in execution;
        :func:`~moprl.learning.ppo.shield_logits`). On by default since 0.2 (the
        thesis preset and runs written by 0.1: off); it reads the grid world's
        obstacle rules, so a domain's learner ignores it (docs/learning.md, "The risk
        shield").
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
    max_steps: int = SUBTASK_STEPS
    window: int = 2
    action_features: bool = True
    crop_features: bool = False
    rewards: Rewards = field(default_factory=lambda: DEFAULT_REWARDS)
    pick_mode: bool = True
    codes: int = NUM_CODES
    learner: str = PRESET_LEARNERS["default"]
    group: int = 20
    lr_schedule: str = "linear"
    target: float | None = None
    target_steps: int | None = None
    shield: bool = True

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (the target settings only when set, so a run trained without
        them keeps the manifest it always had; the shield always, since its default
        changed in 0.2: a manifest without it was written by 0.1, shield off)."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        for name in ("target", "target_steps"):
            if d[name] is None:
                del d[name]
        return d

    @staticmethod
    def from_json(d: Mapping[str, Any], where: str = "hyperparameters") -> PpoConfig:
        """Inverse of :meth:`to_json`, checked as :func:`config_from_mapping` checks a
        file (types, ranges, choices; a message naming ``where`` otherwise). Settings
        a run written before they existed lacks take the values that run used."""
        if not isinstance(d, Mapping):
            raise MoprlError(f"{where}: the learner settings must be an object")
        return config_from_mapping(_LEGACY, d, where)

    @staticmethod
    def resolve(preset: str = "default", file: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None,
                where: str = "overrides") -> PpoConfig:
        """The effective learner settings: the named :meth:`preset`, then a settings
        file (:func:`load_config`), then ``overrides`` (checked like the file;
        ``where`` names them in messages). Unless the file or the overrides set the
        ``shield``, it is on wherever the per-action features it needs are (the
        default preset, or a ``target``) and off where they are turned off."""
        config = PpoConfig.preset(preset)
        given: set[str] = set()
        if file is not None:
            doc = read_settings(file)
            given |= set(doc)
            config = config_from_mapping(config, doc, str(file))
        if overrides:
            given |= set(overrides)
            config = config_from_mapping(config, overrides, where)
        if "shield" not in given and config.action_features and not config.shield \
                and (config.target is not None or preset == "default"):
            config = replace(config, shield=True)
        return config

    @staticmethod
    def preset(name: str) -> PpoConfig:
        """A named configuration: ``"default"`` (this module's learner) or
        ``"thesis"`` (the thesis's rewards, no shaping, no action features, always
        sampled execution: the setup its numbers come from, with our rollouts)."""
        if name == "default":
            return PpoConfig()
        if name == "thesis":
            return PpoConfig(action_features=False, crop_features=True, rewards=THESIS_REWARDS,
                             pick_mode=False, learner=PRESET_LEARNERS["thesis"],
                             lr_schedule="constant",
                             shield=False)
        raise MoprlError(f"unknown learner preset {name!r} (default or thesis)")


#: With a target: the most steps per subtask, as a multiple of the per-subtask budget.
TARGET_CAP = 10
#: With a target: how far below a known exact optimum counts as reaching it.
TARGET_SLACK = 0.005
#: With a target: the most estimation episodes one subtask's estimate may take (a
#: group's episodes are simulated at once: 40,000 episodes of 20 subtasks take about
#: 0.6 GB). Targets above 0.9996 would need more (0.9999: 147,548).
MAX_TARGET_EPISODES = 40_000


def target_episodes(target: float, episodes: int) -> int:
    """Estimation episodes with a target: at least ``episodes``, and four times the
    number at which a policy that never fails has a 95% Clopper-Pearson lower end of
    ``target`` (2,944 for 0.995, 1,468 for 0.99), so that a policy a little below
    perfect can still show the target."""
    needed = math.ceil(math.log(0.025) / math.log(target))
    return max(episodes, 4 * needed)


def max_target() -> float:
    """The highest target (to four decimals) within :data:`MAX_TARGET_EPISODES`."""
    best = math.floor(math.exp(4 * math.log(0.025) / MAX_TARGET_EPISODES) * 1e4) / 1e4
    while target_episodes(best, 0) > MAX_TARGET_EPISODES:
        best = round(best - 1e-4, 4)
    return best


#: What a run written before a setting existed used (:meth:`PpoConfig.from_json`).
_LEGACY = PpoConfig(rewards=Rewards(), action_features=False, crop_features=True,
                    pick_mode=False, codes=7, learner="sb3", group=10, lr_schedule="constant",
                    shield=False)

#: Allowed ranges of the numeric settings: (low, high, low included). Beyond them a
#: setting is refused before anything is trained or written (outside them PyTorch
#: fails, or memory runs out, long after the run directory was made).
RANGES: dict[str, tuple[float, float, bool]] = {
    "n_envs": (1, 4096, True), "n_steps": (1, 100_000, True),
    "batch_size": (1, 1_000_000, True), "n_epochs": (1, 1000, True),
    "learning_rate": (0.0, 1.0, False), "gamma": (0.0, 1.0, False),
    "gae_lambda": (0.0, 1.0, True), "ent_coef": (0.0, 1.0, True),
    "clip_range": (0.0, 10.0, False), "max_steps": (1, 100_000, True),
    "window": (0, 32, True), "group": (1, 1000, True),
    "rewards.goal": (-1e6, 1e6, True), "rewards.collision": (-1e6, 1e6, True),
    "rewards.leave": (-1e6, 1e6, True), "rewards.step": (-1e6, 1e6, True),
    "rewards.shaping": (-1e6, 1e6, True), "rewards.gamma": (0.0, 1.0, False),
}
#: Most units in one hidden layer, and most hidden layers.
MAX_LAYER, MAX_LAYERS = 4096, 8
#: Most transitions in one rollout (n_envs x n_steps, per subtask).
MAX_ROLLOUT = 10_000_000


def _check_ranges(cfg: PpoConfig, where: str) -> None:
    """Refuse settings outside :data:`RANGES` and the other bounds, naming them."""
    values = {**{k: v for k, v in asdict(cfg).items() if k != "rewards"},
              **{f"rewards.{k}": v for k, v in asdict(cfg.rewards).items()}}
    for name, (lo, hi, lo_in) in RANGES.items():
        v = values[name]
        if not ((lo <= v if lo_in else lo < v) and v <= hi):
            low = f"{'>=' if lo_in else '>'} {lo:g}"
            raise MoprlError(f"{where}: {name} must be {low} and <= {hi:g}, not {v!r}")
    if len(cfg.net_arch) > MAX_LAYERS or max(cfg.net_arch, default=1) > MAX_LAYER:
        raise MoprlError(f"{where}: net_arch must have at most {MAX_LAYERS} layers of at "
                         f"most {MAX_LAYER} units, not {list(cfg.net_arch)!r}")
    if cfg.n_envs * cfg.n_steps > MAX_ROLLOUT:
        raise MoprlError(f"{where}: n_envs x n_steps must be at most {MAX_ROLLOUT:,} "
                         f"transitions per rollout, not {cfg.n_envs * cfg.n_steps:,}")
    if cfg.codes not in (7, NUM_CODES):
        raise MoprlError(f"{where}: codes must be {NUM_CODES} (or 7, for runs written "
                         f"before the excluded-cell code), not {cfg.codes!r}")


#: The packages of the ``learn`` extra (training and running policies).
def require_learning(action: str) -> None:
    """Fail with a message (not an import error halfway through) when the ``learn``
    extra is not installed; checked before anything is written.

    :param action: what needs it, for the message ("training", ...).
    :raises moprl.extras.MissingExtra: naming the missing packages and the install
        command.
    """
    require("learn", action)


def lr_fraction(config: PpoConfig, rollout: int, rollouts: int) -> float:
    """The fraction of ``learning_rate`` used for the update after rollout
    ``rollout`` (0-based) of ``rollouts``: 1 when constant; ``1 - rollout /
    rollouts`` when linear (the full step first, ``1 / rollouts`` of it last, as
    CleanRL anneals it)."""
    if config.lr_schedule == "linear":
        return 1.0 - rollout / max(1, rollouts)
    return 1.0


def _field_types() -> dict[str, str]:
    return {f.name: str(f.type) for f in fields(PpoConfig)}


def _checked(name: str, value: Any, kind: str, where: str) -> Any:
    """``value`` as the type ``kind`` of setting ``name`` (a clear error otherwise)."""
    what = {"bool": "true or false", "float": "a number", "str": "a string",
            "tuple[int, ...]": "a list of positive integers"}.get(kind, kind)
    bad = MoprlError(f"{where}: {name} must be {what}, not {value!r}")
    if name == "target":
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not 0.0 < value < 1.0:
            raise MoprlError(f"{where}: target must be a success probability between 0 and 1 "
                             f"(exclusive), not {value!r}")
        needed = target_episodes(float(value), 0)
        if needed > MAX_TARGET_EPISODES:
            raise MoprlError(
                f"{where}: target {value} would need {needed:,} estimation episodes per "
                f"subtask; the limit is {MAX_TARGET_EPISODES:,} episodes (targets up to "
                f"{max_target()})")
        return float(value)
    kind = kind.removesuffix(" | None")
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise MoprlError(f"{where}: {name} must be a positive integer, not {value!r}")
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise bad
        return float(value)
    if kind == "str":
        if not isinstance(value, str):
            raise bad
        return value
    if kind == "tuple[int, ...]":
        if not isinstance(value, list) or not value or any(
                isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value):
            raise bad
        return tuple(value)
    raise bad  # pragma: no cover - every field's type is listed above


def config_from_mapping(base: PpoConfig, settings: Mapping[str, Any],
                        where: str = "config") -> PpoConfig:
    """``base`` with the settings of a (TOML-read) mapping: PpoConfig's fields by name
    and a ``[rewards]`` table with :class:`~moprl.subtasks.env.Rewards`'s fields.
    Unknown names, wrong types and unknown choices are errors naming ``where``."""
    types = _field_types()
    values: dict[str, Any] = {}
    for name, value in settings.items():
        if name not in types:
            raise MoprlError(f"{where}: unknown setting {name!r} (known: "
                             f"{', '.join(sorted(types))})")
        if name == "rewards":
            if not isinstance(value, dict):
                raise MoprlError(f"{where}: rewards must be a table")
            r_types = {f.name: str(f.type) for f in dataclass_fields(Rewards)}
            r_values = {}
            for key, v in value.items():
                if key not in r_types:
                    raise MoprlError(f"{where}: unknown reward setting {key!r} (known: "
                                     f"{', '.join(sorted(r_types))})")
                r_values[key] = _checked(f"rewards.{key}", v, r_types[key], where)
            values["rewards"] = replace(base.rewards, **r_values)
            continue
        kind = types[name]
        if name == "window":  # 0 is allowed: no window
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise MoprlError(f"{where}: window must be an integer >= 0, not {value!r}")
            values[name] = value
            continue
        values[name] = _checked(name, value, kind, where)
    choices = {"learner": LEARNERS, "lr_schedule": LR_SCHEDULES}
    for name, allowed in choices.items():
        if name in values and values[name] not in allowed:
            raise MoprlError(f"{where}: {name} must be {' or '.join(allowed)}, "
                             f"not {values[name]!r}")
    if values.get("action_features") is False and "shield" not in values:
        values["shield"] = False  # the shield masks by one of the action features
    out = replace(base, **values)
    _check_ranges(out, where)
    if out.shield and not out.action_features:
        raise MoprlError(f"{where}: shield needs action_features = true (the risk it masks "
                         "is one of them)")
    if out.learner in BATCHED and (not out.action_features or out.crop_features):
        raise MoprlError(f"{where}: the batched learner needs action_features = true and "
                         "crop_features = false")
    return out


def load_config(path: str | Path, base: PpoConfig) -> PpoConfig:
    """``base`` with the settings of a TOML file (see :func:`config_from_mapping`)."""
    return config_from_mapping(base, read_settings(path), str(path))


def read_settings(path: str | Path) -> dict[str, Any]:
    """The settings of a TOML file as read, unchecked (a clear error when it cannot be
    read or is not TOML)."""
    try:
        text = read_input_text(path, "settings file")
    except OSError as exc:
        raise MoprlError(f"{path}: cannot read the learner settings "
                         f"({exc.strerror or exc})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MoprlError(f"{path}: not TOML ({exc})") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of 5,000 digits
        raise MoprlError(f"{path}: not TOML ({exc or 'nested too deeply'})") from None
    return doc


def dumps_config(config: PpoConfig) -> str:
    """The settings as TOML that :func:`load_config` reads back to ``config``."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, tuple | list):
            return "[" + ", ".join(str(x) for x in v) + "]"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)

    lines = ["# moprl learner settings (moprl train --config FILE)"]
    data = config.to_json()
    rewards = data.pop("rewards")
    lines += [f"{k} = {value(v)}" for k, v in data.items()]
    lines += ["", "[rewards]"] + [f"{k} = {value(v)}" for k, v in rewards.items()]
    return "\n".join(lines) + "\n"
