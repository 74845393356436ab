"""``moprl reproduce`` with smoke-test budgets writes a complete report."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from moprl.cli import main
from moprl.io import OutputExistsError


def test_scalability_section_fast(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--quick", "--only", "scalability", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {tmp_path}/report.md and results.json")
    report = (tmp_path / "report.md").read_text()
    assert "## Planning scalability (thesis Table 5.6" in report
    assert "QUICK: reduced budgets" in report
    doc = json.loads((tmp_path / "results.json").read_text())
    assert [r["test"] for r in doc["scalability"]] == list(range(1, 11))
    assert doc["scalability"][0]["product"] == "7x18"


def test_bad_section_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--only", "nope", "--out", str(tmp_path)]) == 2
    assert "--only: unknown section(s) nope" in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_tiny_reproduction_complete(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    assert main(["reproduce", "--tiny", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    for header in ("## Comparison (thesis Table A.1", "## Nine rooms: every Pareto path",
                   "## Planning scalability", "## PAC guarantees", "## Learning curves"):
        assert header in report
    # the learning curves: every method x task has a number at every budget, and the
    # point at the comparison's budget is the comparison's own result
    curve = report[report.index("## Learning curves"):].splitlines()
    head = next(ln for ln in curve if ln.startswith("| method | task |"))
    assert [c.strip() for c in head.split("|")[3:-1]] == ["256", "512"]
    curve_rows = [ln for ln in curve if re.match(r"\| (moprl|dirl|spectrl|flat)", ln)]
    assert len(curve_rows) == 25
    for row in curve_rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[3:-1]]
        assert len(cells) == 2 and all(re.fullmatch(r"\d\.\d\d", c) for c in cells), row
    # every comparison cell starts with a measured success value
    table = report[:report.index("## Nine rooms")]
    rows = [ln for ln in table.splitlines() if ln.startswith("| moprl") or
            ln.startswith("| dirl") or ln.startswith("| spectrl") or ln.startswith("| flat")]
    assert len(rows) == 5
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[2:-1]]
        assert len(cells) == 5 and all(re.match(r"\d\.\d\d / ", c) for c in cells), row
    doc = json.loads((tmp_path / "results.json").read_text())
    assert {r["method"] for r in doc["comparison"]} == {"moprl-small", "moprl-big", "dirl",
                                                        "spectrl", "flat"}
    assert all(0 <= r["success"] <= 1 for r in doc["comparison"])
    assert len(doc["pac"]) == 8 and doc["pac"][0]["cost_bound"]["lower"] == 16
    for name in ("comparison.png", "pareto-task1.png", "curves.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    # the explorable report of the four-room run, linked from report.md
    assert doc["html"] == "report.html" and "[report.html](report.html)" in report
    page = (tmp_path / "report.html").read_text()
    assert "moprl-data" in page and "F (g & F (p & F (g & F start)))" in page
    # how well the plans predicted the controller, from the records themselves
    from moprl.experiments.reproduce import agreement

    mine = [r for r in doc["comparison"] if r["method"].startswith("moprl")]
    found = agreement(mine)
    assert found is not None and found[2] == sum(1 for r in mine if r["path"])
    assert (f"interval on {found[0]} of {found[2]} simulated paths; the estimated cost "
            f"is within 3% (or 1 step) of the measured mean cost on {found[1]} of "
            f"{found[2]}.") in " ".join(table.split())
    assert all("clopper_pearson" in r for r in doc["pareto"] if not r.get("unsat"))
    assert {r["train_steps"] for r in doc["curves"]} == {256, 512}
    at_512 = {(r["method"], r["task"]): r["success"] for r in doc["curves"]
              if r["train_steps"] == 512}
    assert at_512 == {(r["method"], r["task"]): r["success"] for r in doc["comparison"]}


def test_sections_merge_across_runs(tmp_path: Path) -> None:
    from moprl.experiments.reproduce import QUICK, reproduce

    reproduce(tmp_path, QUICK, ("scalability",), log=lambda _: None)
    doc = json.loads((tmp_path / "results.json").read_text())
    earlier = [{"method": "flat", "task": "F g", "seed": 0, "success": 0.5, "cost": 30.0,
                "train_steps": 1}]
    doc["comparison"] = earlier  # as if an earlier run had produced it
    (tmp_path / "results.json").write_text(json.dumps(doc))
    with pytest.raises(OutputExistsError):  # no longer the file moprl wrote
        reproduce(tmp_path, QUICK, ("scalability",), log=lambda _: None)
    again = reproduce(tmp_path, QUICK, ("scalability",), log=lambda _: None, force=True)
    assert again["comparison"] == earlier and "scalability" in again
    assert "0.50 / 30.0" in (tmp_path / "report.md").read_text()


def test_report_names_the_command_and_learner(tmp_path: Path) -> None:
    """The report quotes the command as main() got it (not the process's argv), and
    sections kept from an earlier run must share its learner settings."""
    cfg = tmp_path / "ppo.toml"
    cfg.write_text("n_epochs = 4\n")
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--only", "scalability", "--out", str(out),
                 "--config", str(cfg)]) == 0
    report = (out / "report.md").read_text()
    assert f"moprl reproduce --quick --only scalability --out {out} --config {cfg}" in report
    doc = json.loads((out / "results.json").read_text())
    assert doc["learner"]["n_epochs"] == 4 and doc["learner"]["learner"] == "numpy"
    doc["comparison"] = [{"method": "flat", "task": "F g", "seed": 0, "success": 0.5,
                          "cost": 30.0, "train_steps": 1}]
    (out / "results.json").write_text(json.dumps(doc))
    # other learner settings: the earlier comparison is not mixed in (--force: the
    # results file was edited here, so it is no longer the one moprl wrote)
    assert main(["reproduce", "--quick", "--only", "scalability", "--out", str(out)]) == 2
    assert main(["reproduce", "--quick", "--only", "scalability", "--out", str(out),
                 "--force"]) == 0
    assert "comparison" not in json.loads((out / "results.json").read_text())
    bad = tmp_path / "bad.toml"
    bad.write_text("n_epochs = 0\n")
    assert main(["reproduce", "--quick", "--only", "scalability", "--out", str(out),
                 "--config", str(bad)]) == 2


def test_agreement_counts_inside_and_cost() -> None:
    """An estimate on the interval's edge is inside; costs agree within 3% or, for
    short paths, within 1 step; records without an estimate are not counted."""
    from moprl.experiments.reproduce import agreement

    def rec(p: float, lo: float, hi: float, est_cost: float, cost: float) -> dict[str, object]:
        return {"estimated": {"success": p, "cost": est_cost}, "success": 0.9, "cost": cost,
                "clopper_pearson": {"low": lo, "high": hi}}

    records = [rec(0.90, 0.90, 0.95, 100.0, 103.0),  # on the edge; 3% exactly
               rec(0.89, 0.90, 0.95, 10.0, 11.0),  # outside; 1 step
               rec(0.93, 0.90, 0.95, 100.0, 103.5),  # inside; 3.5%: too far
               {"success": 0.0, "cost": None, "path": []}]
    assert agreement(records) == (2, 2, 3)
    assert agreement(records[3:]) is None
    nine = {"estimated": {"success": 0.9, "cost": 20.0}, "clopper_pearson": {"low": 0.8,
            "high": 0.95}, "measured": {"success": 0.9, "cost": 21.5}}
    assert agreement([nine]) == (1, 0, 1)  # the nine-room records keep "measured"
