"""Atomic file writes: a reader never sees a half-written file.

Every file moprl writes goes to a temporary file in the target's directory and is
then renamed over the target (``os.replace``, atomic on POSIX).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; rename it over ``path`` on success.

    :param path: the final file.
    :param mode: ``"w"`` (text, UTF-8) or ``"wb"``.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:  # name the file the user asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, str(target)) from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename in (tmp, None):
            raise OSError(exc.errno, exc.strerror, str(target)) from None
        raise


def check_writable(path: str | Path) -> None:
    """Fail early (before long work) if ``path`` cannot be written: it is a
    directory, or its nearest existing ancestor is not a writable directory.

    :raises MoprlError: with the reason.
    """
    from moprl.errors import MoprlError

    target = Path(path)
    if target.is_dir():
        raise MoprlError(f"cannot write {target}: it is a directory")
    if target.exists() and not os.access(target, os.W_OK):
        raise MoprlError(f"cannot write {target}: permission denied")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise MoprlError(f"cannot write {target}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MoprlError(f"cannot write {target}: directory {parent} is not writable")


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def atomic_savefig(fig: Any, path: str | Path, dpi: int = 150) -> None:
    """Save a matplotlib figure as PNG atomically."""
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight")
