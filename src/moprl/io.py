"""Writing files safely: atomic writes, and outputs that never destroy what is not ours.

Two kinds of file are written:

- **moprl's own files** (a run's manifest, weights and ``pairs.json``, the optimum
  cache): :func:`atomic_open` writes a temporary file in the target's directory and
  renames it over the target (``os.replace``, atomic on POSIX), so a reader never
  sees a half-written file.
- **outputs a user names** (``--out``, ``--plot``, ``--draw``, ``--dot``, ``--gif``,
  ``-o``, the files of ``demo`` and ``reproduce``): :func:`output_open` decides by
  what is at the path (docs/design.md, "Output files"):

  - nothing: the file is created (atomically);
  - a regular file that moprl wrote and nobody changed since: replaced atomically;
  - any other regular file: refused with :class:`OutputExistsError` unless
    ``force`` (then replaced atomically, keeping its permissions);
  - a symbolic link: followed, never replaced: the rules apply to the file it
    points to (a link to a missing file is refused);
  - a character device or FIFO (``/dev/null``, ``/dev/stdout``, a pipe): written in
    place, not replaced; a block device, socket or directory: refused.

  Whether moprl wrote a file is kept in the user's cache (:func:`cache_dir`,
  ``outputs.json``: the file's absolute path, size and SHA-256 at the time it was
  written). Without a cache (``MOPRL_CACHE_DIR=``) every existing file needs
  ``force``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Literal

from moprl.errors import MoprlError

#: Largest file moprl reads as input (a world, subtask, model, config, manifest or
#: pairs file): 64 MiB. Raise with ``MOPRL_MAX_INPUT_BYTES``.
MAX_INPUT_BYTES = 64 * 1024 * 1024

#: Outputs remembered in the cache's ``outputs.json`` (the oldest are forgotten).
MAX_REMEMBERED_OUTPUTS = 5_000


class OutputExistsError(MoprlError):
    """An output path holds a file that moprl did not write (or that changed since).

    :param path: the file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        super().__init__(f"{path} exists and was not written by moprl (or was changed "
                         "since)")


def env_limit(name: str, default: int) -> int:
    """A positive whole-number limit from environment variable ``name``, else ``default``.

    :raises MoprlError: when the variable is set to something else.
    """
    text = os.environ.get(name)
    if text is None or text == "":
        return default
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise MoprlError(f"{name} must be a positive whole number, not {text!r}")
    return value


def read_input_bytes(path: str | Path, what: str = "file",
                     limit: int | None = None) -> bytes:
    """Read an input file of at most ``limit`` bytes (default :data:`MAX_INPUT_BYTES`,
    ``MOPRL_MAX_INPUT_BYTES``), checked before and while reading, so ``/dev/zero`` or
    a huge file fails at once with a message naming the limit.

    :param what: what the file is, for the message ("model file", ...).
    :raises MoprlError: for a file that is too large or a directory.
    :raises OSError: when it cannot be read.
    """
    cap = limit if limit is not None else env_limit("MOPRL_MAX_INPUT_BYTES", MAX_INPUT_BYTES)
    p = Path(path)
    if p.is_dir():
        raise MoprlError(f"{path}: is a directory, not a {what}")
    with open(p, "rb") as fh:
        st = os.fstat(fh.fileno())
        if stat.S_ISREG(st.st_mode) and st.st_size > cap:
            raise MoprlError(_too_large(path, what, cap))
        data = fh.read(cap + 1)
    if len(data) > cap:
        raise MoprlError(_too_large(path, what, cap))
    return data


def _too_large(path: str | Path, what: str, cap: int) -> str:
    return (f"{path}: the {what} is larger than {cap:,} bytes (the limit; raise it with "
            "MOPRL_MAX_INPUT_BYTES)")


def read_input_text(path: str | Path, what: str = "file", limit: int | None = None) -> str:
    """:func:`read_input_bytes` decoded as UTF-8 (a byte-order mark is dropped).

    :raises MoprlError: for a file that is too large or not UTF-8.
    """
    data = read_input_bytes(path, what, limit)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MoprlError(f"{path}: the {what} is not UTF-8 text (byte {exc.start})") from None


def parse_json(text: str | bytes, source: str,
               error: type[MoprlError] = MoprlError) -> Any:
    """Parse JSON read from ``source``, every failure as ``error`` with a located
    message: a syntax error (line and column), a number too long to convert (Python
    refuses integers past 4,300 digits), nesting too deep to parse, NaN or infinities
    (not standard JSON)."""
    def no_constant(name: str) -> Any:
        raise ValueError(f"{name} is not standard JSON")

    try:
        return json.loads(text, parse_constant=no_constant)
    except json.JSONDecodeError as exc:
        raise error(f"{source}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise error(f"{source}: invalid JSON: nested too deeply to read") from None
    except (ValueError, UnicodeDecodeError) as exc:  # e.g. an integer of 5,000 digits
        raise error(f"{source}: invalid JSON: {exc}") from None


def finite_json(doc: Any) -> Any:
    """``doc`` with every non-finite float (NaN, infinities) replaced by ``None``."""
    if isinstance(doc, float):
        return doc if math.isfinite(doc) else None
    if isinstance(doc, dict):
        return {k: finite_json(v) for k, v in doc.items()}
    if isinstance(doc, list | tuple):
        return [finite_json(v) for v in doc]
    return doc


def dumps_json(doc: Any, indent: int | None = None, sort_keys: bool = False) -> str:
    """Standard JSON only: non-finite numbers are written as ``null``
    (:func:`finite_json`), never as the non-standard ``NaN`` / ``Infinity``."""
    return json.dumps(finite_json(doc), indent=indent, sort_keys=sort_keys, allow_nan=False)


# ----------------------------------------------------------------- moprl's own files
@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; rename it over ``path`` on success.

    For moprl's own files (a symbolic link at ``path`` is replaced, not followed);
    outputs a user names go through :func:`output_open`.

    :param path: the final file.
    :param mode: ``"w"`` (text, UTF-8) or ``"wb"``.
    """
    with _atomic(Path(path), mode, None) as fh:
        yield fh


@contextlib.contextmanager
def _atomic(target: Path, mode: str, keep_mode: int | None) -> Iterator[IO[Any]]:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:  # name the file the user asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, str(target)) from None
    if keep_mode is None:
        umask = os.umask(0)
        os.umask(umask)
        keep_mode = 0o666 & ~umask
    os.chmod(tmp, keep_mode)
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


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (moprl's own files)."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (moprl's own files)."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


# ------------------------------------------------------------------ the user's outputs
def cache_dir() -> Path | None:
    """moprl's cache folder: ``$MOPRL_CACHE_DIR`` (set but empty: no cache), else
    ``$XDG_CACHE_HOME/moprl``, else ``~/.cache/moprl``. Deleting it is always safe."""
    explicit = os.environ.get("MOPRL_CACHE_DIR")
    if explicit is not None:
        return Path(explicit) if explicit else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "moprl"


@dataclass(frozen=True)
class _Target:
    """What an output path leads to.

    :param kind: ``"new"``, ``"regular"`` or ``"in-place"`` (device or FIFO).
    :param path: the file that is written (a symbolic link resolved).
    :param mode: the permission bits of an existing regular file.
    """

    kind: Literal["new", "regular", "in-place"]
    path: Path
    mode: int | None = None


def _classify(path: str | Path) -> _Target:
    """Where an output to ``path`` goes (see the module docstring).

    :raises MoprlError: for a directory, a block device, a socket or a link to a
        missing file.
    """
    given = Path(path)
    try:
        lst = os.lstat(given)
    except (FileNotFoundError, NotADirectoryError):  # the directory checks say why
        return _Target("new", given)
    except OSError as exc:
        raise MoprlError(f"cannot write {path}: {exc.strerror}") from None
    if stat.S_ISLNK(lst.st_mode):
        try:
            st = os.stat(given)
        except OSError:
            raise MoprlError(f"cannot write {path}: it is a symbolic link to a missing "
                             "file (moprl follows links but does not create through them)",
                             ) from None
        real = Path(os.path.realpath(given))
    else:
        st, real = lst, given
    if stat.S_ISDIR(st.st_mode):
        raise MoprlError(f"cannot write {path}: it is a directory")
    in_kernel = str(given.absolute()).startswith(("/dev/", "/proc/"))
    if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode) \
            or (in_kernel and stat.S_ISREG(st.st_mode)):
        return _Target("in-place", given)
    if not stat.S_ISREG(st.st_mode):
        what = "a block device" if stat.S_ISBLK(st.st_mode) else "a socket or special file"
        raise MoprlError(f"cannot write {path}: it is {what}")
    return _Target("regular", real, stat.S_IMODE(st.st_mode))


def check_output(path: str | Path, force: bool = False) -> None:
    """Fail early (before long work) if an output to ``path`` would be refused: the
    rules of :func:`output_open`, and a path whose directory is not writable.

    :raises OutputExistsError: for an existing file moprl did not write (without
        ``force``).
    :raises MoprlError: with the reason otherwise.
    """
    _checked_target(path, force)


def _checked_target(path: str | Path, force: bool) -> _Target:
    """Where an output to ``path`` goes, after the checks of :func:`check_output`."""
    target = _classify(path)
    if target.kind == "in-place":
        if not os.access(target.path, os.W_OK):
            raise MoprlError(f"cannot write {path}: permission denied")
        return target
    if target.kind == "regular":
        if not os.access(target.path, os.W_OK):
            raise MoprlError(f"cannot write {path}: permission denied")
        if not force and not _written_by_us(target.path):
            raise OutputExistsError(path)
    parent = target.path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise MoprlError(f"cannot write {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MoprlError(f"cannot write {path}: directory {parent} is not writable")
    return target


@contextlib.contextmanager
def output_open(path: str | Path, mode: str = "w", force: bool = False) -> Iterator[IO[Any]]:
    """Open an output file a user named, by the rules of the module docstring.

    :param path: the output path.
    :param mode: ``"w"`` (text, UTF-8) or ``"wb"``.
    :param force: replace an existing regular file that moprl did not write.
    :raises OutputExistsError: for such a file without ``force`` (nothing is written).
    """
    target = _checked_target(path, force)
    if target.kind == "in-place":
        with _open_in_place(target.path, mode) as fh:
            yield fh
        return
    with _atomic(target.path, mode, target.mode) as fh:
        yield fh
    with contextlib.suppress(OSError, ValueError):
        size, digest = file_digest(target.path)
        _remember(target.path, size, digest)


@contextlib.contextmanager
def _open_in_place(path: Path, mode: str) -> Iterator[IO[Any]]:
    flags = os.O_WRONLY | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags | os.O_NONBLOCK)  # a FIFO nobody reads: fail, not hang
    except OSError as exc:
        if exc.errno == 6:  # ENXIO
            raise MoprlError(f"cannot write {path}: no process is reading it") from None
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    os.set_blocking(fd, True)
    with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
        yield fh


def write_output_text(path: str | Path, text: str, force: bool = False) -> None:
    """Write ``text`` to an output path (:func:`output_open`)."""
    with output_open(path, "w", force) as fh:
        fh.write(text)


def save_figure(fig: Any, path: str | Path, force: bool = False, dpi: int = 150) -> None:
    """Save a matplotlib figure as PNG to an output path (:func:`output_open`)."""
    with output_open(path, "wb", force) as fh:
        fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight")


# ------------------------------------------------------------ which outputs are ours
_OUTPUTS = "outputs.json"
_OUTPUTS_FORMAT = "moprl-outputs"


def file_digest(path: str | Path) -> tuple[int, str]:
    """Size in bytes and hex SHA-256 of a file (read in 1 MiB chunks)."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def _key(path: Path) -> str:
    return os.path.realpath(path)


def _read_outputs(folder: Path) -> dict[str, dict[str, Any]]:
    """The remembered outputs; an unreadable or malformed file counts as empty."""
    try:
        data = read_input_bytes(folder / _OUTPUTS, "outputs record", 16 * 1024 * 1024)
        doc = json.loads(data)
    except (OSError, ValueError, RecursionError):
        return {}
    if not isinstance(doc, dict) or doc.get("format") != _OUTPUTS_FORMAT \
            or not isinstance(doc.get("files"), dict):
        return {}
    return {k: v for k, v in doc["files"].items()
            if isinstance(v, dict) and isinstance(v.get("size"), int)
            and isinstance(v.get("sha256"), str)}


def _written_by_us(path: Path) -> bool:
    """Whether ``path`` holds exactly what moprl last wrote there."""
    folder = cache_dir()
    if folder is None:
        return False
    entry = _read_outputs(folder).get(_key(path))
    if entry is None:
        return False
    try:
        if os.stat(path).st_size != entry["size"]:
            return False
        return file_digest(path) == (entry["size"], entry["sha256"])
    except OSError:
        return False


@contextlib.contextmanager
def _outputs_lock(folder: Path) -> Iterator[None]:
    fd = os.open(folder / "outputs.lock", os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _remember(path: Path, size: int, digest: str) -> None:
    """Record that moprl wrote ``path`` with this content (best effort)."""
    folder = cache_dir()
    if folder is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    with _outputs_lock(folder):
        files = _read_outputs(folder)
        key = _key(path)
        files.pop(key, None)
        files[key] = {"size": size, "sha256": digest}
        while len(files) > MAX_REMEMBERED_OUTPUTS:
            files.pop(next(iter(files)))
        atomic_write_text(folder / _OUTPUTS, dumps_json(
            {"format": _OUTPUTS_FORMAT, "version": 1, "files": files}) + "\n")


def package_versions(packages: tuple[str, ...], missing: str | None = None) -> dict[str, str]:
    """The installed versions of ``packages`` (distribution names), for manifests and
    reports; moprl's own is the running code's ``moprl.__version__`` (an editable
    install's metadata keeps the version it was installed with).

    :param missing: the value recorded for a package that is not installed; ``None``
        leaves it out.
    """
    import sys
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str] = {}
    for pkg in packages:
        if pkg == "moprl":  # the package this module is part of: already imported
            out[pkg] = str(sys.modules["moprl"].__version__)
            continue
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            if missing is not None:
                out[pkg] = missing
    return out
