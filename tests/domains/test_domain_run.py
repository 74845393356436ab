"""Domain runs: refused on another domain or other settings, resumed otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from moprl.learning.store import RunError
from tests.domains.test_examples import example

pytest.importorskip("stable_baselines3")


def test_a_run_is_resumed_and_refused_elsewhere(tmp_path: Path) -> None:
    from moprl.learning.domain import train_domain
    from moprl.learning.domain_run import load_domain_run

    corridor = example("corridor")
    d = corridor.Corridor()
    out = tmp_path / "run"
    run = train_domain(d, out, 300, 0, episodes=20)
    before = json.loads((out / "manifest.json").read_text())
    again = train_domain(d, out, 300, 0, episodes=20)  # resumed: nothing retrained
    assert json.loads((out / "manifest.json").read_text()) == before
    assert again.statistics == run.statistics
    with pytest.raises(RunError, match="other settings"):
        train_domain(d, out, 301, 0, episodes=20)
    from moprl import numerics

    assert before["numerics"]["mode"] == numerics.mode()              # recorded
    assert load_domain_run(d, out).numerics == before["numerics"]
    partial = dict(before, statistics={k: v for k, v in list(before["statistics"].items())[1:]})
    (out / "manifest.json").write_text(json.dumps(partial))            # as if interrupted
    mode = numerics.mode()
    try:
        numerics.pin("native" if mode == "pinned" else "pinned")
        with pytest.raises(RunError, match="other numerics"):
            train_domain(d, out, 300, 0, episodes=20)
    finally:
        numerics.pin(mode)

    class Other(corridor.Corridor):  # type: ignore[name-defined,misc]
        def fingerprint(self) -> str:
            return "something else"

    with pytest.raises(RunError, match="another domain"):
        load_domain_run(Other(), out)
    with pytest.raises(RunError, match="no domain run"):
        load_domain_run(d, tmp_path / "nothing")


def test_a_tampered_weights_file_is_never_loaded(tmp_path: Path) -> None:
    from moprl.learning.domain import load_policies, train_domain

    d = example("corridor").Corridor()
    run = train_domain(d, tmp_path / "run", 200, 0, episodes=10)
    file = tmp_path / "run" / run.weights["start->a"].file
    file.write_bytes(file.read_bytes()[:-1] + b"\0")
    with pytest.raises(RunError, match="do not match their recorded SHA-256"):
        load_policies(run, ["start->a"])


def test_baselines_say_they_need_a_grid(tmp_path: Path) -> None:
    from moprl.errors import MoprlError
    from moprl.methods import get

    d = example("corridor").Corridor()
    for name in ("dirl", "spectrl", "flat"):
        with pytest.raises(MoprlError, match="needs a grid world"):
            get(name).train(d, ["F a"], 100, 0, episodes=10, out=tmp_path, workers=1,
                            config=None)


def test_moprl_method_trains_and_reports_on_any_domain(tmp_path: Path) -> None:
    from moprl.methods import get

    d = example("corridor").Corridor()
    trained = get("moprl-small").train(d, ["F b"], 8000, 0, episodes=200, out=tmp_path,
                                       workers=1, config=None)
    rep = trained.report("F b", 200, 0)
    assert rep is not None and rep.path[-1].endswith("->b")
    assert rep.measured.success > 0.8
    assert trained.report("F nothing_here", 50, 0) is None


def test_training_to_a_target_on_a_domain(tmp_path: Path) -> None:
    """The grid's rule over any domain: rounds of the budget until the Clopper-Pearson
    lower end reaches the target or the cap stops it; round 1 is the fixed-budget
    training; the records are kept and a rerun retrains nothing."""
    from safetensors.torch import load_file

    from moprl.learning.config import PpoConfig
    from moprl.learning.domain import train_domain
    from moprl.learning.domain_run import load_domain_run
    from moprl.learning.target import lower_bound

    d = example("corridor").Corridor()
    plain = train_domain(d, tmp_path / "plain", 300, 0, episodes=20)
    easy = train_domain(d, tmp_path / "easy", 300, 0, episodes=20,
                        config=PpoConfig(shield=False, target=0.05, target_steps=3000))
    hard = train_domain(d, tmp_path / "hard", 300, 0, episodes=20,
                        config=PpoConfig(shield=False, target=0.999, target_steps=900))
    for run, goal, cap in ((easy, 0.05, 3000), (hard, 0.999, 900)):
        assert set(run.training) == set(run.statistics) == {s.name for s in d.subtasks}
        for name, rec in run.training.items():
            st = run.statistics[name]
            assert rec["steps"] == 300 * rec["rounds"] <= cap
            assert run.samples[name] >= rec["steps"]
            if rec["stopped"] == "target":
                assert lower_bound(st) >= goal
            else:
                assert rec["stopped"] == "cap" and rec["steps"] + 300 > cap
                assert lower_bound(st) < goal
            assert st.episodes >= 20
    # 0.999 within 900 steps: a subtask that misses it trains three rounds, then the cap
    capped = [r for r in hard.training.values() if r["stopped"] == "cap"]
    assert capped and all(r["rounds"] == 3 for r in capped)
    # a subtask that met the easy target in round 1 has the fixed-budget weights
    first = [n for n, r in easy.training.items() if r["rounds"] == 1]
    assert first, "some subtask should reach 0.05 in one round"
    for name in first:
        a = load_file(str(tmp_path / "easy" / easy.weights[name].file))
        b = load_file(str(tmp_path / "plain" / plain.weights[name].file))
        assert a.keys() == b.keys() and all(bool((a[k] == b[k]).all()) for k in a)
    again = train_domain(d, tmp_path / "hard", 300, 0, episodes=20,
                         config=PpoConfig(shield=False, target=0.999, target_steps=900))
    assert again.training == hard.training == load_domain_run(d, tmp_path / "hard").training
