"""Pinned numerics (moprl.numerics): the environment moprl sets, what a process
reports, the manifest's record, the refused resume, and the point of it all: the same
weights whatever instruction sets the environment forces, and other weights without
the pin (so the test can fail)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from moprl import numerics
from moprl.errors import MoprlError

X86_AVX2 = numerics.cpu()["machine"].lower() in ("x86_64", "amd64") and \
    numerics.cpu()["isa"] in ("avx2", "avx512")
needs_avx2 = pytest.mark.skipif(not X86_AVX2, reason="the pinned level needs an x86-64 CPU "
                                "with AVX2")

#: What another machine would look like to the libraries, forced from outside.
FORCED = {"ATEN_CPU_CAPABILITY": "default", "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
          "MKL_CBWR": "AUTO", "ONEDNN_MAX_CPU_ISA": "SSE41",
          "NPY_DISABLE_CPU_FEATURES": "X86_V3", "OPENBLAS_CORETYPE": "Nehalem",
          "OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2"}


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """This process's environment restored afterwards; moprl's record of what it
    changed too."""
    saved = dict(numerics._ORIGINAL)
    environ = dict(os.environ)
    yield monkeypatch
    # monkeypatch's own undo first: a variable set after pin("native") removed it
    # would otherwise be deleted, leaving later tests' workers unpinned
    monkeypatch.undo()
    os.environ.clear()
    os.environ.update(environ)
    numerics._ORIGINAL.clear()
    numerics._ORIGINAL.update(saved)


def test_mode_defaults_to_pinned_and_refuses_unknown(clean_env: pytest.MonkeyPatch) -> None:
    clean_env.delenv(numerics.MODE_VARIABLE, raising=False)
    assert numerics.mode() == "pinned"
    clean_env.setenv(numerics.MODE_VARIABLE, " Native ")
    assert numerics.mode() == "native"
    clean_env.setenv(numerics.MODE_VARIABLE, "fast")
    with pytest.raises(MoprlError, match="MOPRL_NUMERICS='fast' is not a numerics mode"):
        numerics.mode()
    with pytest.raises(MoprlError, match="not a numerics mode"):
        numerics.pin("fast")


@needs_avx2
def test_pin_overrides_what_the_user_forced_and_native_puts_it_back(
        clean_env: pytest.MonkeyPatch) -> None:
    numerics.pin("native")  # undo the import-time pin: start from the user's values
    for key, value in FORCED.items():
        clean_env.setenv(key, value)
    numerics.pin("pinned")
    assert os.environ["ATEN_CPU_CAPABILITY"] == "avx2"
    assert os.environ["MKL_CBWR"] == "COMPATIBLE,STRICT"
    assert os.environ["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert os.environ["OPENBLAS_CORETYPE"] == "Haswell"
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    assert "X86_V4" in os.environ["NPY_DISABLE_CPU_FEATURES"].split()
    assert "MKL_ENABLE_INSTRUCTIONS" not in os.environ
    assert os.environ[numerics.MODE_VARIABLE] == "pinned"
    numerics.pin("pinned")  # twice: the user's values are still what native restores
    numerics.pin("native")
    for key, value in FORCED.items():
        assert os.environ[key] == value
    assert os.environ[numerics.MODE_VARIABLE] == "native"
    assert numerics.worker_environment() == {numerics.MODE_VARIABLE: "native"}
    numerics.pin("pinned")
    assert numerics.worker_environment() == {numerics.MODE_VARIABLE: "pinned",
                                             **numerics.pinned_environment()}


def test_fingerprint_describe_and_merge() -> None:
    a = {"mode": "pinned", "level": "x86-64-v3", "holds": True,
         "cpu": {"model": "X", "isa": "avx2"}}
    b = {"mode": "pinned", "level": "x86-64-v3", "holds": True,
         "cpu": {"model": "Y", "isa": "avx512"}}
    c = {"mode": "native", "level": "native", "holds": False,
         "cpu": {"model": "Z", "isa": "avx512"}}
    assert numerics.fingerprint(a) == numerics.fingerprint(b) == "pinned/x86-64-v3"
    assert numerics.fingerprint(None) == numerics.fingerprint(c) == "native/native"
    assert numerics.describe(a) == "pinned (x86-64-v3)"
    assert numerics.describe(c) == "native on Z (avx512)"
    assert "0.1" in numerics.describe(None)
    assert numerics.merge([]) is None
    assert numerics.merge([a, None, b]) == b                     # the newest of one kind
    mixed = numerics.merge([a, c, b])
    assert mixed is not None and mixed["level"] == "mixed" and mixed["holds"] is False
    assert [p["cpu"]["model"] for p in mixed["processes"]] == ["Z", "Y"]
    assert numerics.fingerprint(mixed) == "pinned/mixed"


def _python(code: str, env: dict[str, str]) -> Any:
    """Run ``code`` in a fresh interpreter with ``env`` on top of this environment
    (moprl's own settings taken out first, as a user's shell would have them); its
    last stdout line as JSON."""
    base = {k: v for k, v in os.environ.items()
            if k not in numerics.pinned_environment() and k != numerics.MODE_VARIABLE}
    base.update({k: v for k, v in numerics._ORIGINAL.items() if v is not None})
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env},
                         capture_output=True, text=True, timeout=240, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@needs_avx2
def test_a_process_reports_what_it_computes_with() -> None:
    pytest.importorskip("torch")
    code = ("import json, moprl, torch; from moprl import numerics; "
            "numerics.configure_torch(); torch.ones(3) @ torch.ones(3); "
            "print(json.dumps(numerics.state()))")
    pinned = _python(code, FORCED)
    assert pinned["holds"] is True and pinned["level"] == numerics.LEVEL
    assert pinned["torch"] == {"capability": "AVX2", "threads": 1, "mkldnn": False}
    assert pinned["mkl"] == "COMPATIBLE,STRICT"
    assert pinned["numpy"] == "X86_V3"           # X86_V3 forced off from outside: back on
    assert pinned["cpu"]["isa"] in ("avx2", "avx512")
    native = _python(code, {**FORCED, numerics.MODE_VARIABLE: "native"})
    assert native["mode"] == "native" and native["holds"] is False
    assert native["torch"]["capability"] == "DEFAULT"   # what the environment forced
    assert native["mkl"] == "AUTO"
    # numpy left to the environment, which turned X86_V3 off: the numpy of earlier CI
    # runs then ran its X86_V2 loops, numpy 2.4.6 keeps the targets above X86_V3 that
    # the CPU has (AVX-512)
    assert native["numpy"] != "X86_V3" and native["numpy"] is not None


#: Train two four-room subtasks briefly in a fresh process; print the weights' hash,
#: the estimates and the manifest's numerics.
TRAIN = """
import hashlib, json, pathlib, sys
import moprl
from moprl.learning.train import train_run
from moprl.learning import load_run
from moprl.subtasks import builtin_set
from moprl.world import load_world
world = load_world("four-rooms")
subs = [s for s in builtin_set("four-rooms/small", world) if s.name in ("start->d1", "d1->p")]
out = pathlib.Path(sys.argv[1])
from moprl.learning.config import PpoConfig
train_run(world, subs, out, steps=1024, episodes=50, workers=1, seed=3,
          config=PpoConfig(learner=LEARNER))
run = load_run(out)
h = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(out.rglob("*.safetensors"))))
print(json.dumps({"hash": h.hexdigest(),
                  "stats": {k: [v.success, v.cost] for k, v in run.statistics.items()},
                  "numerics": run.manifest.numerics}))
"""


def _train(tmp: Path, tag: str, env: dict[str, str], learner: str) -> dict[str, Any]:
    code = TRAIN.replace("sys.argv[1]", repr(str(tmp / tag))).replace("LEARNER",
                                                                       repr(learner))
    result: dict[str, Any] = _python(code, env)
    return result


@needs_avx2
@pytest.mark.parametrize("learner", ["numpy", "batched"])
def test_the_same_weights_whatever_the_environment_forces(tmp_path: Path,
                                                          learner: str) -> None:
    """The default (numpy) learner and the torch one: the same weights and estimates
    with every instruction set forced down from outside, other ones without the pin."""
    pytest.importorskip("stable_baselines3")
    plain = _train(tmp_path, "plain", {}, learner)
    forced = _train(tmp_path, "forced", FORCED, learner)
    assert forced["hash"] == plain["hash"]
    assert forced["stats"] == plain["stats"]
    rec = plain["numerics"]
    assert rec["mode"] == "pinned" and rec["level"] == numerics.LEVEL and rec["holds"]
    assert rec["numpy"] == "X86_V3" and forced["numerics"]["level"] == numerics.LEVEL
    if learner == "batched":
        assert rec["torch"]["capability"] == "AVX2" and rec["mkl"] == "COMPATIBLE,STRICT"
    else:  # its workers never import torch, so their record has none
        assert "torch" not in rec and "mkl" not in rec
    # without the pin the forced kernels give other weights: the pin is what holds them
    native = _train(tmp_path, "native", {**FORCED, numerics.MODE_VARIABLE: "native"},
                    learner)
    assert native["hash"] != plain["hash"]
    assert native["numerics"]["mode"] == "native"
    if learner == "batched":
        assert native["numerics"]["torch"]["capability"] == "DEFAULT"
    else:
        assert native["numerics"]["numpy"] != "X86_V3"


def test_a_resume_under_other_numerics_is_refused(tiny_run: Path,
                                                  clean_env: pytest.MonkeyPatch) -> None:
    from moprl.learning import load_run
    from moprl.learning.store import load_manifest, read_manifest, write_manifest
    from moprl.learning.train import train_run
    from moprl.subtasks import builtin_set
    from moprl.world import load_world

    manifest = load_manifest(tiny_run)
    rec = manifest.numerics
    assert rec is not None and rec["mode"] == numerics.mode()
    world = load_world("four-rooms")
    subs = [s for s in builtin_set("four-rooms/small", world)
            if s.name in ("start->d1", "d1->p")]
    write_manifest(tiny_run, manifest.without("d1->p"))   # as if interrupted
    other = "native" if numerics.mode() == "pinned" else "pinned"
    clean_env.setenv(numerics.MODE_VARIABLE, other)
    with pytest.raises(MoprlError, match=r"other numerics \(.* there, .* here\); resume it "
                                         rf"with MOPRL_NUMERICS={rec['mode']}"):
        train_run(world, subs, tiny_run, steps=256, episodes=20, workers=1, seed=0)
    # a run written by 0.1 (no record) computed natively
    doc = read_manifest(tiny_run)
    doc.pop("numerics")
    write_manifest(tiny_run, doc)
    clean_env.setenv(numerics.MODE_VARIABLE, "pinned")
    with pytest.raises(MoprlError, match=r"unrecorded \(native: moprl 0.1\) there"):
        train_run(world, subs, tiny_run, steps=256, episodes=20, workers=1, seed=0)
    clean_env.setenv(numerics.MODE_VARIABLE, "native")       # as 0.1 computed: resumes
    train_run(world, subs, tiny_run, steps=256, episodes=20, workers=1, seed=0)
    assert set(load_run(tiny_run).statistics) == {"start->d1", "d1->p"}
    assert load_manifest(tiny_run).numerics["mode"] == "native"


def test_the_command_line_refuses_an_unknown_mode(clean_env: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from moprl.cli import main

    clean_env.setenv(numerics.MODE_VARIABLE, "turbo")
    assert main(["task", "F g"]) == 2
    err = capsys.readouterr().err
    assert "MOPRL_NUMERICS='turbo' is not a numerics mode" in err and "Traceback" not in err
    clean_env.setenv(numerics.MODE_VARIABLE, "pinned")
    assert main(["--numerics", "native", "task", "F g", "--json"]) == 0
    assert os.environ[numerics.MODE_VARIABLE] == "native"  # for the processes it starts
    with pytest.raises(SystemExit) as exited:     # task computes nothing: no option there
        main(["task", "F g", "--json", "--numerics", "pinned"])
    assert exited.value.code == 2
    assert main(["--numerics", "pinned", "task", "F g", "--json"]) == 0
    assert os.environ[numerics.MODE_VARIABLE] == "pinned"


def test_work_without_torch_records_no_torch() -> None:
    """The numpy learner's jobs record the numerics without torch even where torch is
    loaded (a Ray worker): the same record as a local worker that never imported it."""
    torch = pytest.importorskip("torch")
    assert torch is sys.modules["torch"]
    with_torch, without = numerics.state(), numerics.state(torch_used=False)
    assert "torch" in with_torch and "torch" not in without and "mkl" not in without
    same = ("mode", "cpu", "numpy")
    assert {k: with_torch[k] for k in same} == {k: without[k] for k in same}
    # what only torch broke does not count against work that never used it
    assert without["holds"] is True and without["level"] == numerics.LEVEL
