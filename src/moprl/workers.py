"""The local worker processes' fork server (torch-free: the command line starts it first).

``moprl train`` and the pair measurement run their jobs in worker processes forked
from a fork server that has imported torch and the learner once. Its imports take
about 2.5 s, so :func:`start_local_workers` starts it as early as a command knows it
will need workers, before the command's own imports and set-up, which it then
overlaps.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from multiprocessing import forkserver
from typing import Any

__all__ = ["start_local_workers", "worker_context"]

#: What the fork server imports before it forks any worker.
PRELOAD = ["torch", "moprl.learning.batched", "moprl.learning.ppo", "safetensors.torch"]
#: What it imports when no job needs torch (the numpy learner's training).
PRELOAD_NUMPY = ["numpy", "moprl.learning.numpy_batched", "moprl.learning.train",
                 "safetensors.numpy"]


def worker_context(torch: bool = True) -> Any:
    """How local workers start: from a fork server that has imported torch and the
    learner once (each spawned worker would import them again, about 2.5 s of CPU
    each, taken from the optimum thread and the other workers), else spawned. The
    fork server is a fresh single-threaded process, so the parent's threads are
    never forked.

    :param torch: the jobs need torch (``False``: the numpy learner's, whose server
        imports numpy and the learner only, 0.3 s instead of 2.5). What the server
        imports is fixed when it starts, the first time a process uses it: a job
        that needs what it lacks imports it itself."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    if not forkserver._forkserver._forkserver_pid:  # type: ignore[attr-defined]
        ctx.set_forkserver_preload(PRELOAD if torch else PRELOAD_NUMPY)
    return ctx


def start_local_workers(torch: bool = True) -> None:
    """Start the local workers' fork server now (where there is one): its imports
    (about 2.5 s with torch) then overlap the caller's own start-up instead of
    following it. Harmless when no job runs after all: the server ends with this
    process.

    :param torch: the jobs need torch (see :func:`worker_context`)."""
    ctx = worker_context(torch)
    if ctx.get_start_method() == "forkserver":
        with contextlib.suppress(OSError):
            forkserver.ensure_running()
