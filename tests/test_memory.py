"""The allocator setting: applied on glibc, refused by its switch, and numbers unchanged."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from moprl import memory

glibc_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="glibc's mallopt")

#: A child that allocates a 16 MB block (below the set threshold, above anything glibc's
#: own threshold has grown to in a fresh interpreter) and reports whether it came from
#: the heap or a mapping of its own.
CHILD = textwrap.dedent("""
    import ctypes, os, sys
    if sys.argv[1] == "moprl":
        import moprl  # noqa: F401
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    b = libc.malloc(16 << 20)
    maps = open("/proc/self/maps").read()
    heap = [l for l in maps.splitlines() if l.endswith("[heap]")]
    lo, hi = (int(x, 16) for x in heap[0].split()[0].split("-")) if heap else (0, 0)
    print("heap" if lo <= b < hi else "mapped")
""")


@glibc_only
def test_freed_blocks_come_from_the_heap_once_moprl_is_imported() -> None:
    def where(arg: str, env: dict[str, str] | None = None) -> str:
        out = subprocess.run([sys.executable, "-c", CHILD, arg], capture_output=True,
                             text=True, check=True, env=env)
        return out.stdout.strip()

    import os

    assert where("plain") == "mapped"  # glibc's default: such a block is its own mapping
    assert where("moprl") == "heap"
    assert where("moprl", {**os.environ, memory.MALLOC_VARIABLE: "system"}) == "mapped"


@glibc_only
def test_the_thresholds_are_accepted() -> None:
    assert memory.keep_freed_memory() is True  # glibc refuses values out of its range


def test_the_switch_leaves_the_allocator_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(memory.MALLOC_VARIABLE, "system")
    assert memory.keep_freed_memory() is False
