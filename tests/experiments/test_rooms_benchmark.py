"""The 16-rooms benchmark's bookkeeping (tiny budgets: the numbers are not the point)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")


def test_records_count_samples_as_dirl_does(tmp_path: Path) -> None:
    from moprl.experiments.rooms import DIRL, markdown, rooms_benchmark, summary

    recs = rooms_benchmark(tmp_path, layouts=["rooms16"], tasks=["phi1", "phi2"], seeds=[0],
                           steps=600, episodes=30, workers=1, methods=["moprl"],
                           log=lambda _: None)
    assert [(r["task"], r["subtasks"]) for r in recs] == [("phi1", 2), ("phi2", 4)]
    manifest = json.loads((tmp_path / "rooms" / "rooms16-seed0" / "manifest.json").read_text())
    # phi2 reuses phi1's two subtasks and is charged for them in full
    assert set(manifest["samples"]) == {"c00->c01", "c01->c02", "c02->c12", "c12->c22"}
    assert recs[0]["samples"] == manifest["samples"]["c00->c01"] + manifest["samples"]["c01->c02"]
    assert recs[1]["samples"] == sum(manifest["samples"].values())
    for name, n in manifest["samples"].items():
        # training (whole 512-step rollouts) plus 300 + 300 + 30 estimation episodes
        assert n >= 1024 + 630, name
        assert n <= 1024 + 630 * manifest["statistics"][name]["max_steps"], name
    for r in recs:
        assert 0.0 <= r["success"] <= 1.0 and 0.0 <= r["success600"] <= 1.0
        if r["path"]:
            assert r["path"][0].startswith("c00->")
            if r["cost_eb"] is not None:  # the report's interval around the measured cost
                low, high = r["cost_eb"]
                assert low <= r["cost600"] <= high
                assert r["cost_eb_inside"] == (low <= r["estimated_cost"] <= high)
    rows = summary(recs)
    assert rows[0]["dirl"]["samples"] == DIRL["rooms16"]["phi1"][1]
    lines = markdown(recs)
    assert len(lines) == 2 + 2 and "0.41M" in lines[2]


def test_dirl_style_edges_follow_the_automaton(tmp_path: Path) -> None:
    from moprl.domains.rooms import PHI, ROOMS16, dirl_chains
    from moprl.experiments.rooms import rooms_benchmark

    chains = dirl_chains(ROOMS16, PHI["phi1"])
    # from the start: towards (0,2) and (2,0) (the latter passing beside (1,0)'s centre),
    # into (1,0) itself (it ends the avoid branch, F c02 remains), and on from there
    assert chains == [((0, 0), (0, 1), (0, 2)), ((0, 0), (1, 0)), ((0, 0), (1, 0), (2, 0)),
                      ((1, 0), (0, 0), (0, 1), (0, 2))]
    (rec,) = rooms_benchmark(tmp_path, layouts=["rooms16"], tasks=["phi1"], seeds=[0],
                             steps=300, episodes=20, workers=1, methods=["dirl-style"],
                             log=lambda _: None)
    assert rec["method"] == "dirl-style" and rec["subtasks"] == 4
    assert rec["pair_samples"] == 0  # DiRL's planner: independent estimates
    assert rec["samples"] >= 4 * 2 * 300


def test_cli_accepts_the_rooms_section() -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "moprl.cli", "reproduce", "--only", "nope"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "rooms" in out.stderr


def test_the_map_free_row_trains_the_same_subtasks_elsewhere(tmp_path: Path) -> None:
    from moprl.experiments.rooms import markdown, rooms_benchmark

    recs = rooms_benchmark(tmp_path, layouts=["rooms16"], tasks=["phi1"], seeds=[0],
                           steps=300, episodes=20, workers=1,
                           methods=["moprl", "moprl-map-free"], log=lambda _: None)
    plain, free = recs
    assert (plain["method"], free["method"]) == ("moprl", "moprl-map-free")
    assert plain["subtasks"] == free["subtasks"] == 2
    manifest = json.loads((tmp_path / "rooms" / "mapfree-rooms16-seed0" / "manifest.json")
                          .read_text())
    assert set(manifest["statistics"]) == {"c00->c01", "c01->c02"}
    from safetensors.numpy import load_file

    weights = load_file(str(tmp_path / "rooms" / "mapfree-rooms16-seed0"
                            / manifest["weights"]["c00->c01"]["file"]))
    first = [v for k, v in weights.items() if k.endswith("0.weight")]
    assert first and all(w.shape[1] == 4 for w in first)  # the policies see 4 numbers
    assert "moprl-map-free" in "\n".join(markdown(recs))
