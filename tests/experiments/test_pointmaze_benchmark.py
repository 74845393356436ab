"""The PointMaze comparison end to end on the U-maze, one task and seed (slow)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("gymnasium_robotics", reason="the robotics extra")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_comparison_on_the_u_maze(tmp_path: Path) -> None:
    from moprl.experiments.pointmaze import markdown, pointmaze_benchmark, summary

    recs = pointmaze_benchmark(tmp_path, maze="pointmaze-umaze", tasks=["reach"],
                               formulas={"reach": "F (b & F a)"}, seeds=[0], target=0.95,
                               steps=20_000, target_steps=100_000, flat_cap=None, episodes=100,
                               pair_episodes=100, workers=2, log=lambda m: None)
    by = {r["method"]: r for r in recs}
    assert list(by) == ["moprl", "moprl-map-free", "flat", "flat-shaped"]
    moprl = by["moprl"]
    assert moprl["path"] == ["start->b", "b->a"] and moprl["success"] >= 0.9
    # the estimate is not below the measured interval (start->b measured from the
    # maze's initial state, b->a right after it: from placements it was 0.78 against
    # 0.96) nor far above the measured success (an estimate of 1.0, every estimation
    # episode a success, against 99 of 100 is above a 95% interval's upper end, which
    # one seed cannot rule out), and the record says where it is
    low, high = moprl["cp"]
    est = moprl["estimated"]
    assert low <= est <= moprl["success"] + 0.05
    assert moprl["inside"] is (est <= high)
    # the baselines get exactly moprl's samples (training, estimation and pairs)
    assert by["flat"]["samples"] == by["flat-shaped"]["samples"] == moprl["samples"] > 40_000
    assert 0.0 <= by["flat"]["success"] <= 1.0 and by["flat"]["cpu_seconds"] > 0
    assert by["flat"]["capped"] is False  # below the cap: moprl's samples exactly
    rows = markdown(recs)
    assert len(rows) == 2 + 4 and rows[2].startswith("| moprl | reach | ")
    assert [s["inside"] for s in summary(recs)][:1] == [int(moprl["inside"])]
    # a second call takes the kept records (an interrupted comparison continues)
    said: list[str] = []
    again = pointmaze_benchmark(tmp_path, maze="pointmaze-umaze", tasks=["reach"],
                                formulas={"reach": "F (b & F a)"}, seeds=[0], target=0.95,
                                steps=20_000, target_steps=100_000, flat_cap=None, episodes=100,
                                pair_episodes=100, workers=2, log=said.append)
    assert again == recs and all(m.endswith("(kept)") for m in said) and len(said) == 4
    with pytest.raises(ValueError, match="include the method 'moprl'"):
        pointmaze_benchmark(tmp_path, maze="pointmaze-umaze", tasks=["reach"],
                            formulas={"reach": "F (b & F a)"}, seeds=[0], methods=["flat"])
