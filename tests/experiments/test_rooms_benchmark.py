"""The 16-rooms benchmark's bookkeeping (tiny budgets: the numbers are not the point)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")


def test_records_count_samples_as_dirl_does(tmp_path: Path) -> None:
    from moprl.experiments.rooms import DIRL, markdown, rooms_benchmark, summary

    recs = rooms_benchmark(tmp_path, layouts=["rooms16"], tasks=["phi1", "phi2"], seeds=[0],
                           steps=600, episodes=30, workers=1, log=lambda _: None)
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
    rows = summary(recs)
    assert rows[0]["dirl"]["samples"] == DIRL["rooms16"]["phi1"][1]
    lines = markdown(recs)
    assert len(lines) == 2 + 2 and "0.41M" in lines[2]


def test_cli_accepts_the_rooms_section() -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "moprl.cli", "reproduce", "--only", "nope"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "rooms" in out.stderr
