"""Training to a target: the stopping rule (pure) and the rounds of train_run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from moprl.learning.config import TARGET_SLACK, PpoConfig
from moprl.learning.store import SubtaskStats
from moprl.learning.target import (
    TrainingRecord,
    borderline,
    decide,
    lower_bound,
    merge_stats,
    target_episodes,
    target_goal,
)


def _stats(k: int, n: int, cost: float = 10.0, std: float = 1.0) -> SubtaskStats:
    return SubtaskStats(k / n, cost if k else None, std if k else None, n, k, True, 100)


def test_target_episodes_let_a_perfect_policy_show_the_target() -> None:
    for target in (0.99, 0.995, 0.999):
        n = target_episodes(target, 600)
        assert n % 4 == 0 and n > 600
        assert lower_bound(_stats(n, n)) >= target                 # a perfect policy passes
        assert lower_bound(_stats(n // 4, n // 4)) >= target       # even on a quarter
        assert lower_bound(_stats(n // 4 - 1, n // 4 - 1)) < target  # but no fewer
    assert target_episodes(0.995, 600) == 2944
    assert target_episodes(0.5, 600) == 600


def test_goal_is_the_optimum_minus_the_slack_where_lower() -> None:
    assert target_goal(0.995, 1.0) == (0.995, "target")
    assert target_goal(0.995, None) == (0.995, "target")
    goal, reason = target_goal(0.995, 0.97)
    assert reason == "optimum" and goal == pytest.approx(0.97 - TARGET_SLACK)


def test_decide_stops_keeps_the_best_and_restarts_after_stalls() -> None:
    rec = TrainingRecord()
    rec, best = decide(rec, _stats(2900, 3000), 5000, 0.995, "target", 50_000)
    assert best and rec.rounds == 1 and rec.steps == 5000 and rec.stopped is None
    low = rec.best_low
    rec, best = decide(rec, _stats(2800, 3000), 5000, 0.995, "target", 50_000)  # worse
    assert not best and rec.best_low == low and rec.stalled == 1 and not rec.fresh
    rec, best = decide(rec, _stats(2850, 3000), 5000, 0.995, "target", 50_000)  # worse again
    assert not best and rec.fresh and rec.restarts == 1 and rec.stalled == 0
    rec, best = decide(rec, _stats(2999, 3000), 5000, 0.995, "target", 50_000)
    assert best and rec.stopped == "target" and rec.rounds == 4 and rec.steps == 20_000
    capped, _ = decide(TrainingRecord(rounds=9, steps=45_000), _stats(2900, 3000), 5000,
                       0.995, "target", 50_000)
    assert capped.stopped == "cap" and capped.steps == 50_000
    again = TrainingRecord.from_json(json.loads(json.dumps(rec.to_json())))
    assert again == rec
    assert TrainingRecord.from_json({"rounds": "x"}) == TrainingRecord()


def test_merge_and_borderline() -> None:
    a, b = _stats(595, 600, 10.0, 1.0), _stats(600, 600, 12.0, 2.0)
    m = merge_stats(a, b)
    assert (m.episodes, m.successes) == (1200, 1195)
    assert m.cost == pytest.approx((595 * 10 + 600 * 12) / 1195)
    second = (595 * (1 + 100) + 600 * (4 + 144)) / 1195
    assert m.cost_std == pytest.approx(math.sqrt(second - m.cost ** 2))
    assert borderline(_stats(598, 600), 0.995) and not borderline(_stats(590, 600), 0.995)
    assert not borderline(_stats(2999, 3000), 0.995)        # already above: nothing to settle


def test_config_keeps_old_manifests() -> None:
    assert "target" not in PpoConfig().to_json()             # runs without a target unchanged
    cfg = PpoConfig(target=0.99, target_steps=20_000)
    assert PpoConfig.from_json(cfg.to_json()) == cfg


torch = pytest.importorskip("torch")


def test_train_run_in_rounds(tmp_path: Path) -> None:
    """A target no policy reaches at this budget: rounds until the cap, the best round
    kept; a target reached at once: one round; resuming continues the rounds."""
    from moprl.learning import load_manifest, load_run
    from moprl.learning.train import train_run
    from moprl.subtasks import builtin_set
    from moprl.world import load_world

    world = load_world("four-rooms")
    subs = [s for s in builtin_set("four-rooms/small", world) if s.name == "d1->p"]
    # out of reach at 512 steps (without the shield: with it d1->p gets there at once)
    hard = PpoConfig(target=0.99, target_steps=3 * 512, shield=False)
    out = tmp_path / "hard"
    summary = train_run(world, subs, out, 512, 100, workers=1, seed=0, config=hard)
    rec = load_manifest(out).training["d1->p"]
    assert (rec["rounds"], rec["steps"], rec["stopped"]) == (3, 1536, "cap")
    assert summary.statistics["d1->p"].episodes >= target_episodes(0.99, 100) // 4
    assert not list((out / "policies").glob("*.best"))         # the best copy is gone
    assert lower_bound(load_run(out).statistics["d1->p"]) == pytest.approx(rec["best_low"])
    easy = PpoConfig(target=0.01)
    out2 = tmp_path / "easy"
    train_run(world, subs, out2, 512, 100, workers=1, seed=0, config=easy)
    assert load_manifest(out2).training["d1->p"]["stopped"] == "target"
    assert load_manifest(out2).training["d1->p"]["rounds"] == 1
    # an interrupted training (the record says it goes on) resumes its rounds
    doc = json.loads((out / "manifest.json").read_text())
    doc["training"]["d1->p"].update(stopped=None, rounds=1, steps=512)
    for name in ("manifest.json", "manifest.backup.json"):
        (out / name).write_text(json.dumps(doc))
    again = train_run(world, subs, out, 512, 100, workers=1, seed=0, config=hard)
    assert again.trained == ["d1->p"]
    rec = load_manifest(out).training["d1->p"]
    assert (rec["rounds"], rec["steps"], rec["stopped"]) == (3, 1536, "cap")


def test_lower_bound_is_the_guarantees_clopper_pearson() -> None:
    from moprl.guarantees.bounds import clopper_pearson

    for k, n in ((0, 10), (5, 10), (598, 600), (2944, 2944)):
        assert lower_bound(_stats(k, n)) == pytest.approx(clopper_pearson(k, n).low, abs=1e-12)


def test_target_gains_and_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from moprl.cli import main
    from moprl.planning import ParetoPath, target_gains

    path = ParetoPath(0.9 * 0.99 * 0.8, 30.0, ("a", "b", "c"), (), (), (), (0.9, 0.99, 0.8))
    (g,) = target_gains([path], 0.95)
    assert [w["subtask"] for w in g["weak"]] == ["a", "c"]
    assert g["at_target"] == pytest.approx(0.95 * 0.99 * 0.95)
    assert g["gain"] == pytest.approx(g["at_target"] - path.success)
    hlm = tmp_path / "hlm.json"
    hlm.write_text(json.dumps({"start": "s0", "start_labels": ["start"], "subtasks": [
        {"name": "x", "from": "s0", "to": "s1", "labels": ["d"], "possible": [],
         "success": 0.9, "cost": 3},
        {"name": "y", "from": "s1", "to": "s2", "labels": ["g"], "possible": [],
         "success": 0.999, "cost": 3}]}))
    assert main(["plan", "--hlm", str(hlm), "F g", "--target", "0.99", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)["target"]
    assert doc["target"] == 0.99
    assert doc["paths"][0]["weak"] == [{"subtask": "x", "success": 0.9}]
    assert doc["paths"][0]["at_target"] == pytest.approx(0.99 * 0.999)
    with pytest.raises(SystemExit):
        main(["plan", "--hlm", str(hlm), "F g", "--target", "1.5"])


def test_staged_estimate() -> None:
    from moprl.learning.target import staged_estimate

    calls: list[tuple[int, int, list[int]]] = []
    rates = [0.999, 0.9, 0.996]      # reaches, clearly below, borderline at first

    def estimate(n: int, stage: int, which: list[int]) -> list[SubtaskStats]:
        calls.append((n, stage, which))
        bump = [0.0, 0.0, 0.0009 * stage]
        return [_stats(round(n * min(1.0, rates[i] + bump[i])), n) for i in which]

    assert staged_estimate(estimate, 3, 600, None)[0].episodes == 600
    assert calls == [(600, 0, [0, 1, 2])]
    calls.clear()
    out = staged_estimate(estimate, 3, 2944, 0.995)
    # only the policies that take part in a stage are run in it
    assert calls[:2] == [(736, 0, [0, 1, 2]), (2208, 1, [0, 2])]
    assert all(1 not in which for _, stage, which in calls if stage > 0)
    assert out[1].episodes == 736                            # clearly below: a quarter only
    assert out[0].episodes >= 2944 and out[2].episodes >= 2944
    assert all(st.episodes <= 2944 * 4 for st in out)


def test_a_target_near_one_is_refused_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A target implies its estimation episodes (0.9999999: 147 million per subtask,
    which once filled 22 GB): beyond the limit it is refused at once, naming it."""
    from moprl.cli import main
    from moprl.errors import MoprlError
    from moprl.learning.config import MAX_TARGET_EPISODES, max_target, target_episodes

    top = max_target()
    assert target_episodes(top, 0) <= MAX_TARGET_EPISODES < target_episodes(top + 1e-4, 0)
    assert PpoConfig.resolve(overrides={"target": top}).target == top
    out = tmp_path / "t"
    for target in ("0.9999999", "0.999999999", str(round(top + 1e-4, 4))):
        code = main(["train", "four-rooms", "--subtasks", "small", "--steps", "256",
                     "--episodes", "50", "--workers", "1", "--out", str(out),
                     "--target", target])
        err = capsys.readouterr().err
        assert code == 2 and f"the limit is {MAX_TARGET_EPISODES:,} episodes" in err, err
        assert f"targets up to {top}" in err
        assert not out.exists()
    settings = tmp_path / "ppo.toml"
    settings.write_text("target = 0.99999\n")
    with pytest.raises(MoprlError, match=r"ppo.toml: target 0.99999 would need 1,475,548"):
        PpoConfig.resolve(file=settings)
