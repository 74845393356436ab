"""Freed memory kept for reuse: glibc's allocator told not to hand it back at once.

By default glibc's ``malloc`` serves a block of 128 KB or more (the limit grows with
use) by mapping fresh pages and unmaps them when it is freed, and it returns the free
top of the heap to the system beyond 128 KB. Numpy and torch allocate such blocks for
every temporary of a batch (a policy's features for 2,400 episodes are 2 MB), so each
step paid a page fault per 4 KB page, which is slow in a virtual machine: the features of
one policy call took 10 ms, 4 ms of them arithmetic. :func:`keep_freed_memory`, called
when ``moprl`` is imported, raises both limits (blocks below 32 MB come from the heap;
up to 256 MB of free heap stays with the process), so the same pages serve step after
step. Results do not change: only where memory comes from does. The process's memory
can stay up to 256 MB above what it uses; ``MOPRL_MALLOC=system`` in the environment
leaves the allocator alone. Other C libraries (musl, macOS, Windows) are left alone.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["MALLOC_VARIABLE", "MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: The environment variable that turns this off (``system``).
MALLOC_VARIABLE = "MOPRL_MALLOC"
#: Blocks below this many bytes come from the heap (glibc's largest allowed value).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at the heap's top kept beyond this many bytes is returned.
TRIM_THRESHOLD = 256 * 1024 * 1024
#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (see the module); ``True`` if they were set.

    Does nothing (``False``) with ``MOPRL_MALLOC=system`` or without glibc's
    ``mallopt``.
    """
    if os.environ.get(MALLOC_VARIABLE, "").strip().lower() == "system":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
    except (OSError, TypeError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
