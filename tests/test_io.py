"""Writing files: atomic writes of moprl's own files, and outputs that never destroy
what is not moprl's (symbolic links followed, devices and FIFOs written in place,
a user's file replaced only with ``force``)."""

from __future__ import annotations

import math
import os
import stat
import threading
from pathlib import Path

import pytest

from moprl.errors import MoprlError
from moprl.io import (
    OutputExistsError,
    atomic_write_text,
    check_output,
    dumps_json,
    package_versions,
    read_input_bytes,
    read_input_text,
    write_output_text,
)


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
    check_output(target)  # missing directories are fine: they are created
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["c.txt"]


def test_an_output_moprl_wrote_is_replaced_a_users_file_needs_force(tmp_path: Path) -> None:
    ours = tmp_path / "front.txt"
    write_output_text(ours, "one")
    write_output_text(ours, "two")  # ours and unchanged: replaced without force
    assert ours.read_text() == "two"
    ours.write_text("edited by the user")  # changed since: no longer ours
    with pytest.raises(OutputExistsError):
        write_output_text(ours, "three")
    assert ours.read_text() == "edited by the user"
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes")
    with pytest.raises(OutputExistsError):
        check_output(notes)
    with pytest.raises(OutputExistsError):
        write_output_text(notes, "x")
    assert notes.read_text() == "my notes"
    write_output_text(notes, "x", force=True)
    assert notes.read_text() == "x"
    write_output_text(notes, "y")  # written by moprl now
    assert notes.read_text() == "y"


def test_a_forced_overwrite_keeps_the_files_permissions(tmp_path: Path) -> None:
    f = tmp_path / "f.txt"
    f.write_text("x")
    f.chmod(0o600)
    write_output_text(f, "y", force=True)
    assert stat.S_IMODE(f.stat().st_mode) == 0o600


def test_without_a_cache_every_existing_file_needs_force(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MOPRL_CACHE_DIR", "")
    f = tmp_path / "f.txt"
    write_output_text(f, "one")
    with pytest.raises(OutputExistsError):
        write_output_text(f, "two")


def test_a_damaged_outputs_record_only_means_force_is_needed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("MOPRL_CACHE_DIR", str(cache))
    f = tmp_path / "f.txt"
    write_output_text(f, "one")
    (cache / "outputs.json").write_text("[" * 100_000)
    with pytest.raises(OutputExistsError):
        write_output_text(f, "two")
    write_output_text(f, "two", force=True)  # and the record is rewritten
    write_output_text(f, "three")
    assert f.read_text() == "three"


def test_a_symbolic_link_is_followed_never_replaced(tmp_path: Path) -> None:
    real = tmp_path / "real.txt"
    write_output_text(real, "one")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_output_text(link, "two")  # the file it points to is ours: written through it
    assert link.is_symlink() and real.read_text() == "two"
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link2 = tmp_path / "link2.txt"
    link2.symlink_to(victim)
    with pytest.raises(OutputExistsError):
        write_output_text(link2, "x")
    assert victim.read_text() == "precious" and link2.is_symlink()
    dangling = tmp_path / "dangling.txt"
    dangling.symlink_to(tmp_path / "missing.txt")
    with pytest.raises(MoprlError, match="symbolic link to a missing file"):
        write_output_text(dangling, "x")
    assert not (tmp_path / "missing.txt").exists()


def test_a_fifo_is_written_in_place_and_stays_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(MoprlError, match="no process is reading"):
        write_output_text(fifo, "x")  # nobody reads: a message, not a hang
    got: list[bytes] = []
    ready = threading.Event()

    def reader() -> None:
        with open(fifo, "rb") as fh:
            ready.set()
            got.append(fh.read())

    t = threading.Thread(target=reader)
    t.start()
    import time

    for _ in range(200):  # the reader's open blocks until a writer opens: retry
        try:
            write_output_text(fifo, "through the pipe")
            break
        except MoprlError:
            time.sleep(0.01)
    t.join(5)
    assert got == [b"through the pipe"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod needs root")
def test_a_character_device_is_written_in_place_not_replaced(tmp_path: Path) -> None:
    fake_null = tmp_path / "fakenull"
    os.mknod(fake_null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    write_output_text(fake_null, "discarded")
    assert stat.S_ISCHR(os.lstat(fake_null).st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name != "fakenull"]


def test_directories_and_block_devices_are_refused(tmp_path: Path) -> None:
    with pytest.raises(MoprlError, match="is a directory"):
        check_output(tmp_path)
    if os.geteuid() == 0:  # mknod needs root; the node is never opened
        disk = tmp_path / "fakedisk"
        os.mknod(disk, 0o600 | stat.S_IFBLK, os.makedev(7, 0))
        with pytest.raises(MoprlError, match="is a block device"):
            write_output_text(disk, "x", force=True)
        assert stat.S_ISBLK(os.lstat(disk).st_mode)


def test_inputs_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(MoprlError, match="larger than 1,000 bytes"):
        read_input_bytes("/dev/zero", "model file", limit=1000)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 2000)
    monkeypatch.setenv("MOPRL_MAX_INPUT_BYTES", "1000")
    with pytest.raises(MoprlError, match="MOPRL_MAX_INPUT_BYTES"):
        read_input_bytes(big)
    monkeypatch.setenv("MOPRL_MAX_INPUT_BYTES", "lots")
    with pytest.raises(MoprlError, match="positive whole number"):
        read_input_bytes(big)


def test_a_byte_order_mark_is_dropped_and_bad_utf8_named(tmp_path: Path) -> None:
    f = tmp_path / "w.toml"
    f.write_bytes(b"\xef\xbb\xbfname = 1\n")
    assert read_input_text(f) == "name = 1\n"
    f.write_bytes(b"a\xff")
    with pytest.raises(MoprlError, match="not UTF-8"):
        read_input_text(f)


def test_json_is_always_standard() -> None:
    text = dumps_json({"a": math.nan, "b": [math.inf, -math.inf, 1.5]})
    assert text == '{"a": null, "b": [null, null, 1.5]}'


def test_package_versions_take_moprls_own_from_the_running_code(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.metadata

    import moprl

    # an editable install's metadata keeps the version it was installed with
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.0.1")
    versions = package_versions(("moprl", "numpy"))
    assert versions == {"moprl": moprl.__version__, "numpy": "0.0.1"}

    def absent(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", absent)
    assert package_versions(("numpy",)) == {}
    assert package_versions(("moprl", "numpy"), missing="not installed") == \
        {"moprl": moprl.__version__, "numpy": "not installed"}
