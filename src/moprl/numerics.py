"""Numerics that travel: the same seed gives the same floating-point results on any
x86-64 CPU with AVX2 and FMA (Intel since 2013, AMD since 2015).

Torch, Intel's MKL (torch's BLAS and LAPACK on x86), oneDNN, numpy and OpenBLAS
(numpy's BLAS) each pick their kernels by the CPU they run on: AVX-512 or AVX2 code,
Intel- or AMD-specific MKL paths, blocking by cache size, reductions split by the
number of threads. Each choice rounds differently, so before this module the same
seed gave other weights (and other tables) on another CPU. In the **pinned** mode
(the default) moprl fixes every one of those choices to a level every such CPU has,
in its own process and in every process it starts:

============================  ====================================================
library                       pinned to
============================  ====================================================
torch's ATen kernels          ``ATEN_CPU_CAPABILITY=avx2`` (the same code on any
                              AVX2 CPU, whatever else it has)
MKL (matrix products, QR)     ``MKL_CBWR=COMPATIBLE,STRICT``: MKL's conditional
                              numerical reproducibility; ``COMPATIBLE`` is the one
                              branch MKL gives the same results on Intel and
                              non-Intel processors (its AVX2 branch exists for
                              Intel CPUs only: on AMD MKL silently takes its own)
oneDNN                        not used (``torch.backends.mkldnn`` off) and capped
                              at ``ONEDNN_MAX_CPU_ISA=AVX2``
numpy's SIMD loops            nothing above ``X86_V3`` (AVX2 + FMA): the AVX-512
                              targets disabled (``NPY_DISABLE_CPU_FEATURES``)
OpenBLAS (numpy, scipy)       ``OPENBLAS_CORETYPE=Haswell`` (its AVX2 kernels;
                              the grid learners' matrix products run here,
                              :mod:`moprl.learning.blas`, and the numpy
                              learner's Adam in scipy's copy)
threads                       one intra-op torch thread and one OpenBLAS thread
                              (``OPENBLAS_NUM_THREADS=1``) per process
                              (parallelism comes from worker processes, whose
                              count never changes a result)
============================  ====================================================

The settings are environment variables these libraries read when they load, so
:func:`pin` runs when ``moprl`` is imported, before anything imports numpy or torch;
the processes moprl starts (local workers, its fork server, Ray tasks through their
``runtime_env``) inherit or receive them. What a process actually got is
:func:`state`; a run's manifest records it (``"numerics"``), with the CPU.

**native** (``MOPRL_NUMERICS=native`` in the environment, or ``moprl --numerics
native``) leaves every library to pick for itself: the numbers then hold on the
machine that made them only. The cost of the pinned mode, side by side:
``benchmarks/numerics.py``. What cannot be pinned: CPUs without AVX2 or FMA (the
libraries fall back to other code; :func:`state` says so and the manifest keeps
it), numpy or torch imported before moprl in a user's own process (numpy's dispatch
is then the machine's; torch picks its kernels at its first operation, so that one
still holds), and the C library's ``exp``/``log`` (the same on one glibc, not
promised across operating systems).
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

from moprl.errors import MoprlError

__all__ = ["LEVEL", "MODES", "MODE_VARIABLE", "NumericsError", "configure_torch", "cpu",
           "describe", "fingerprint", "merge", "mode", "pin", "pinned_environment",
           "resume_conflict", "state", "worker_environment"]

#: The environment variable that chooses the mode (``pinned`` or ``native``).
MODE_VARIABLE = "MOPRL_NUMERICS"
#: The modes: ``pinned`` (the default: the same numbers on every AVX2 CPU) and
#: ``native`` (every library picks its kernels for the CPU it runs on).
MODES = ("pinned", "native")
#: The level the pinned mode holds the libraries to (x86-64 microarchitecture level
#: 3: AVX2, FMA, BMI; every x86-64 CPU from Intel's Haswell and AMD's Excavator on).
LEVEL = "x86-64-v3"

#: numpy's dispatch targets above X86_V3: the 2.4 names and the older ones (an
#: unknown name is ignored by numpy).
_NUMPY_ABOVE_V3 = ("X86_V4 AVX512_ICL AVX512_SPR AVX512F AVX512CD AVX512_KNL AVX512_KNM "
                   "AVX512_SKX AVX512_CLX AVX512_CNL AVX512FP16")

#: The values moprl saw before it pinned (restored by ``pin("native")``).
_ORIGINAL: dict[str, str | None] = {}


class NumericsError(MoprlError):
    """An unknown numerics mode (the command line exits with 2)."""


def mode() -> str:
    """The numerics mode asked for: ``MOPRL_NUMERICS`` (``pinned`` when unset).

    :raises NumericsError: for a value other than ``pinned`` or ``native``.
    """
    value = os.environ.get(MODE_VARIABLE, "").strip().lower() or "pinned"
    if value not in MODES:
        raise NumericsError(f"{MODE_VARIABLE}={os.environ.get(MODE_VARIABLE)!r} is not a "
                            f"numerics mode; use one of {', '.join(MODES)}")
    return value


@cache
def _cpu_flags() -> frozenset[str]:
    """The CPU's feature flags as Linux names them (``avx2``, ``fma``,
    ``avx512f``, ...); empty where they cannot be read without a library."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    if sys.platform == "darwin":  # sysctl's names are upper case (AVX2, FMA, AVX512F)
        import subprocess

        try:
            text = subprocess.run(["sysctl", "-n", "machdep.cpu.features",
                                   "machdep.cpu.leaf7_features"], capture_output=True,
                                  text=True, timeout=5, check=False).stdout
        except (OSError, subprocess.SubprocessError):
            return frozenset()
        return frozenset(f.lower().replace(".", "_") for f in text.split())
    return frozenset()


@cache
def cpu() -> dict[str, str]:
    """The CPU, as the manifest records it: ``model``, ``vendor``, ``machine``
    (``x86_64``, ``aarch64``, ...) and ``isa``, the highest vector extension it has
    (``avx512``, ``avx2``, ``avx``, ``sse4.2`` on x86-64; ``unknown`` where the flags
    cannot be read)."""
    model, vendor = "", ""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and not model:
                    model = value.strip()
                elif key.strip() == "vendor_id" and not vendor:
                    vendor = value.strip()
    except OSError:
        pass
    model = model or platform.processor()
    flags = _cpu_flags()
    isa = "unknown"
    for name, need in (("avx512", "avx512f"), ("avx2", "avx2"), ("avx", "avx"),
                       ("sse4.2", "sse4_2")):
        if need in flags:
            isa = name
            break
    return {"model": model or "unknown", "vendor": vendor or "unknown",
            "machine": platform.machine() or "unknown", "isa": isa}


def _is_x86() -> bool:
    return platform.machine().lower() in ("x86_64", "amd64", "x86", "i686")


def _has_level() -> bool:
    """Whether this CPU has what the pinned level needs (AVX2 and FMA); ``True``
    where the flags cannot be read (the libraries then check for themselves)."""
    flags = _cpu_flags()
    return not flags or {"avx2", "fma"} <= flags


def pinned_environment() -> dict[str, str]:
    """The environment variables of the pinned mode on this machine (none on a
    machine that is not x86-64; the OpenBLAS core type only where the CPU is known to
    have AVX2 and FMA, which that core needs)."""
    if not _is_x86():
        return {}
    env = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "COMPATIBLE,STRICT",
           "ONEDNN_MAX_CPU_ISA": "AVX2", "NPY_DISABLE_CPU_FEATURES": _NUMPY_ABOVE_V3,
           "OPENBLAS_NUM_THREADS": "1"}
    if {"avx2", "fma"} <= _cpu_flags():  # known to run it (OpenBLAS would not check)
        env["OPENBLAS_CORETYPE"] = "Haswell"
    return env


#: Variables a user may have set that would override a pinned choice (removed in
#: the pinned mode).
_CONFLICTING = ("MKL_ENABLE_INSTRUCTIONS", "MKL_DEBUG_CPU_TYPE")


def pin(which: str | None = None) -> str:
    """Set this process's environment for the numerics mode ``which`` (default:
    :func:`mode`) and return the mode. Pinned: the variables of
    :func:`pinned_environment` set (whatever the user exported) and the variables
    that would override them removed; native: what moprl changed put back, and one
    OpenBLAS thread unless the user chose a number (workers are the parallelism;
    threads in every worker would oversubscribe the cores). Takes effect for every
    library that has not loaded yet and for every process started afterwards.

    :raises NumericsError: for an unknown mode.
    """
    chosen = mode() if which is None else which
    if chosen not in MODES:
        raise NumericsError(f"{chosen!r} is not a numerics mode; use one of "
                            f"{', '.join(MODES)}")
    if chosen == "native":
        for key, value in _ORIGINAL.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        _ORIGINAL.clear()
    else:
        wanted: dict[str, str | None] = {**pinned_environment(),
                                         **dict.fromkeys(_CONFLICTING)}
        for key, value in wanted.items():
            _ORIGINAL.setdefault(key, os.environ.get(key))
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    if chosen == "native":  # a performance default only: the user's value wins
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ[MODE_VARIABLE] = chosen
    return chosen


def worker_environment() -> dict[str, str]:
    """The variables a process started elsewhere (a Ray task on another node) needs
    to compute as this one does: the mode and, pinned, its settings."""
    chosen = mode()
    out = {MODE_VARIABLE: chosen}
    if chosen == "pinned":
        out.update(pinned_environment())
    return out


def configure_torch() -> None:
    """Torch's part of the mode, for a process that computes with it: pinned, one
    intra-op thread (a reduction split over threads rounds by their number) and
    oneDNN off. Called by moprl where it first uses torch."""
    if mode() != "pinned":
        return
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    torch.backends.mkldnn.enabled = False  # type: ignore[assignment]


def _mkl_branch() -> str | None:
    """The MKL branch torch's MKL runs (``COMPATIBLE,STRICT``, ``AUTO``, ``OFF``,
    ...), read from MKL itself; ``None`` where it cannot be read."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    import ctypes

    lib_dir = os.path.join(os.path.dirname(str(torch.__file__)), "lib")
    for name in ("libtorch_cpu.so", "libtorch_cpu.dylib", "torch_cpu.dll"):
        path = os.path.join(lib_dir, name)
        if not os.path.exists(path):
            continue
        try:
            lib = ctypes.CDLL(path)
            get = lib.mkl_serv_cbwr_get
        except (OSError, AttributeError):
            return None
        get.restype = ctypes.c_int
        get.argtypes = [ctypes.c_int]
        value = int(get(-1))  # MKL_CBWR_ALL
        names = {0: "OFF", 1: "OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3",
                 7: "SSE4_1", 8: "SSE4_2", 9: "AVX", 10: "AVX2", 12: "AVX512",
                 14: "AVX512_E1"}
        branch = names.get(value & 0xFFFF, str(value & 0xFFFF))
        return branch + (",STRICT" if value & 0x10000 else "")
    return None


def _numpy_level() -> str | None:
    """The highest x86 dispatch target numpy runs (``X86_V3``, ``X86_V4``,
    ``AVX512_SKX``, ...), or ``None`` when numpy is not loaded or not on x86."""
    if "numpy" not in sys.modules or not _is_x86():
        return None
    try:
        from numpy._core import _multiarray_umath as umath  # type: ignore[attr-defined]
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as umath  # type: ignore[no-redef]
    features = umath.__cpu_features__
    dispatch = list(umath.__cpu_baseline__) + list(umath.__cpu_dispatch__)
    running = [name for name in dispatch if features.get(name)]
    return running[-1] if running else "baseline"


def state(torch_used: bool = True) -> dict[str, Any]:
    """What this process computes with, as a run's manifest records it.

    ``mode`` (``pinned``/``native``); ``level`` (:data:`LEVEL` when every pinned
    choice holds, else ``"native"`` or what broke it); ``holds`` (pinned and every
    library as pinned); ``cpu`` (:func:`cpu`); ``torch`` (kernel level, threads,
    oneDNN; only where torch is loaded), ``mkl`` (the branch MKL reports), ``numpy``
    (its highest dispatch target running); ``notes``: what does not hold and why.

    :param torch_used: ``False`` for work that computes without torch (the numpy
        learner's jobs): torch and MKL are then left out even where something else
        loaded torch into the process (a Ray worker), so the record is the same
        wherever the work ran.
    """
    chosen = mode()
    out: dict[str, Any] = {"mode": chosen, "cpu": dict(cpu())}
    notes: list[str] = []
    torch = sys.modules.get("torch") if torch_used else None
    if torch is not None:
        out["torch"] = {"capability": torch.backends.cpu.get_cpu_capability(),
                        "threads": torch.get_num_threads(),
                        "mkldnn": bool(torch.backends.mkldnn.enabled)}
        branch = _mkl_branch()
        if branch is not None:
            out["mkl"] = branch
    level = _numpy_level()
    if level is not None:
        out["numpy"] = level
    if chosen == "pinned" and _is_x86():
        if not _has_level():
            notes.append("this CPU lacks AVX2 or FMA: the libraries run other code "
                         "than on the CPUs the pinned numbers hold for")
        t = out.get("torch")
        if t is not None and t["capability"] != "AVX2":
            notes.append(f"torch runs its {t['capability']} kernels (torch picked them "
                         "before moprl could pin them)")
        if t is not None and t["threads"] != 1:
            notes.append(f"torch uses {t['threads']} threads")
        if out.get("mkl") not in (None, "COMPATIBLE,STRICT"):
            notes.append(f"MKL runs its {out['mkl']} branch (MKL started before moprl "
                         "could pin it)")
        if level is not None and level in _NUMPY_ABOVE_V3.split():
            notes.append(f"numpy runs its {level} loops (numpy was imported before "
                         "moprl)")
    elif chosen == "pinned":
        notes.append(f"not an x86-64 CPU ({platform.machine()}): nothing to pin beyond "
                     "the threads")
    out["holds"] = chosen == "pinned" and not notes
    out["level"] = LEVEL if out["holds"] else ("native" if chosen == "native"
                                               else "not pinned")
    if notes:
        out["notes"] = notes
    return out


def fingerprint(record: Mapping[str, Any] | None) -> str:
    """What two runs' numerics must share for their results to match: ``mode/level``
    of a :func:`state` record. A run written before moprl recorded its numerics
    (0.1) computed natively: ``native/native``."""
    if not record:
        return "native/native"
    return f"{record.get('mode', '?')}/{record.get('level', '?')}"


def describe(record: Mapping[str, Any] | None) -> str:
    """A :func:`state` record in a few words, for messages: ``pinned (x86-64-v3)``,
    ``native on AMD EPYC (avx2)``, ``unrecorded (native: moprl 0.1)``."""
    if not record:
        return "unrecorded (native: moprl 0.1)"
    cpu_of = record.get("cpu") or {}
    where = f" on {cpu_of.get('model', '?')} ({cpu_of.get('isa', '?')})"
    if record.get("mode") == "pinned":
        return f"pinned ({record.get('level')}){'' if record.get('holds') else where}"
    return f"{record.get('mode')}{where}"


def merge(records: Sequence[Mapping[str, Any] | None]) -> dict[str, Any] | None:
    """One record for the processes that computed a run's results: the newest
    record when they all share a :func:`fingerprint`, else a ``mixed`` record (level
    ``"mixed"``, not holding) that lists each distinct one under ``processes``."""
    distinct: dict[str, Mapping[str, Any]] = {}
    for rec in records:
        if rec:
            distinct.pop(fingerprint(rec), None)
            distinct[fingerprint(rec)] = rec
    if not distinct:
        return None
    newest = dict(list(distinct.values())[-1])
    if len(distinct) == 1:
        return newest
    return {**newest, "level": "mixed", "holds": False,
            "processes": [dict(r) for r in distinct.values()]}


def resume_conflict(recorded: Mapping[str, Any] | None, here: Mapping[str, Any]) -> str | None:
    """Why a run computed with ``recorded`` cannot be resumed by a process computing
    with ``here`` (``"other numerics (... there, ... here); resume it with
    MOPRL_NUMERICS=..."``), or ``None`` when their :func:`fingerprint` agree."""
    if fingerprint(recorded) == fingerprint(here):
        return None
    return (f"other numerics ({describe(recorded)} there, {describe(here)} here); resume it "
            f"with {MODE_VARIABLE}={(recorded or {}).get('mode', 'native')}")

