"""Progress reports (moprl.progress) and the stages that send them."""

from __future__ import annotations

from pathlib import Path

from moprl.progress import counted


def test_counted_reports_before_and_after_each_item() -> None:
    heard: list[tuple[str, int, int]] = []
    items = list(counted("abc", "stage", 3, lambda *a: heard.append(a)))
    assert items == ["a", "b", "c"]
    assert heard == [("stage", 0, 3), ("stage", 1, 3), ("stage", 2, 3), ("stage", 3, 3)]
    assert list(counted([], "empty", 0, lambda *a: heard.append(a))) == []
    assert heard[-1] == ("empty", 0, 0)
    assert list(counted([1, 2], "quiet", 2, None)) == [1, 2]


def test_reproduce_reports_sections_and_jobs(tmp_path: Path) -> None:
    from moprl.experiments.reproduce import TINY, reproduce

    heard: list[tuple[str, int, int]] = []
    reproduce(tmp_path, TINY, ("scalability",), log=lambda m: None,
              on_progress=lambda *a: heard.append(a))
    assert [h for h in heard if h[0] == "sections"] == [("sections", 0, 1), ("sections", 1, 1)]
    tests = [h for h in heard if h[0] == "scalability: tests"]
    assert tests == [("scalability: tests", k, 10) for k in range(11)]
