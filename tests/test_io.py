"""Atomic writes: a failure names the file asked for, never a temporary one."""

from __future__ import annotations

from pathlib import Path

import pytest

from moprl.io import atomic_write_text, check_writable


def test_failed_write_names_the_target(tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    target = blocker / "out.png"
    with pytest.raises(OSError) as info:
        atomic_write_text(target, "data")
    assert info.value.filename == str(target)
    assert not list(tmp_path.glob(".*.tmp"))


def test_write_creates_directories_and_replaces_atomically(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "c.txt"
    check_writable(target)  # missing directories are fine: they are created
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["c.txt"]
