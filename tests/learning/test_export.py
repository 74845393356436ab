"""A subtask policy outside moprl: a plain torch module and an SB3 PPO object act as
the controller's policy does; PPO trains on from the trained weights."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from moprl.learning import RunError, load_run  # noqa: E402
from moprl.learning.export import greedy_module, load_policy, ppo_model  # noqa: E402
from moprl.learning.ppo import policy_actions  # noqa: E402
from moprl.subtasks.env import SubtaskBatch  # noqa: E402


def _crops(run: object, name: str, n: int = 64) -> np.ndarray:
    sub = next(s for s in run.subtasks if s.name == name)  # type: ignore[attr-defined]
    batch = SubtaskBatch(run.world, sub, n, seed=3)  # type: ignore[attr-defined]
    batch.reset()
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(5):                 # a few steps in: agents and obstacles spread out
        batch.step(rng.integers(0, 4, n))
        frames.append(batch.observe())
    return np.concatenate(frames)


def test_plain_module_and_ppo_act_like_the_controller(tiny_run_dir: Path) -> None:
    run = load_run(tiny_run_dir)
    name = "start->d1"
    crops = _crops(run, name)
    reference = policy_actions(load_policy(run, name), crops, deterministic=True)
    net = greedy_module(run, name)
    assert isinstance(net, torch.nn.Module) and not net.training
    actions = net(torch.as_tensor(crops)).numpy()
    np.testing.assert_array_equal(actions, reference)
    assert net.logits(torch.as_tensor(crops)).shape == (len(crops), 4)
    model = ppo_model(run, name)
    predicted, _ = model.predict(crops, deterministic=True)
    np.testing.assert_array_equal(predicted, reference)
    saved = load_policy(run, name).state_dict()
    for key, value in model.policy.state_dict().items():
        assert torch.equal(value, saved[key])


def test_ppo_trains_on_from_the_weights(tiny_run_dir: Path, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    # the user's own SB3 object logs as SB3 does (an SB3-<date> folder in the temporary
    # directory): keep it in the test's
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    run = load_run(tiny_run_dir)
    model = ppo_model(run, "d1->p", seed=1)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=256)
    changed = [k for k, v in model.policy.state_dict().items() if not torch.equal(v, before[k])]
    assert changed
    model.save(tmp_path / "sb3.zip")                 # SB3's own format, for SB3 users
    assert (tmp_path / "sb3.zip").stat().st_size > 0


def test_damaged_weights_and_unknown_subtask_are_refused(tiny_run: Path) -> None:
    run = load_run(tiny_run)
    with pytest.raises(RunError, match="no subtask 'nowhere'"):
        load_policy(run, "nowhere")
    weights = next((tiny_run / "policies").iterdir())
    shutil.copy(weights, weights.with_suffix(".bak"))
    weights.write_bytes(b"not weights")
    with pytest.raises(RunError):
        load_policy(load_run(tiny_run), "start->d1" if "start" in weights.name else "d1->p")
