"""Training, estimation, artifacts: determinism, resume, tamper detection, progress."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from moprl.errors import MoprlError
from moprl.learning.config import PpoConfig
from moprl.learning.ppo import estimate, make_policy, train_policy
from moprl.learning.store import load_grid_run, read_manifest, verify_weights
from moprl.learning.train import train_run
from moprl.learning.vecenv import SubtaskVecEnv
from moprl.subtasks import generate
from moprl.world import load_world

WORLD = load_world("four-rooms")
SUBS = generate(WORLD)
TINY = [s for s in SUBS if s.name in ("d3->d4", "d4->d3", "start->d1")]


def js(stats: dict[str, object]) -> dict[str, object]:
    """Statistics as JSON (NaN costs of never-successful subtasks become None)."""
    return {k: v.to_json() for k, v in stats.items()}  # type: ignore[attr-defined]


def test_vecenv_auto_reset_and_infos() -> None:
    env = SubtaskVecEnv(WORLD, TINY[0], 6, seed=0, max_steps=3)
    obs = env.reset()
    assert obs.shape == (6, 8, 8)
    for _ in range(3):
        obs, rew, done, infos = env.step(np.zeros(6, dtype=np.int64))
    assert done.all() and rew.dtype == np.float32
    assert all("terminal_observation" in i for i in infos)
    assert all(i["TimeLimit.truncated"] for i in infos if not i["is_success"])


def test_same_seed_same_statistics(tmp_path: Path) -> None:
    a = train_run(WORLD, TINY[:2], tmp_path / "a", steps=1024, episodes=50, workers=1, seed=3)
    b = train_run(WORLD, TINY[:2], tmp_path / "b", steps=1024, episodes=50, workers=1, seed=3)
    assert js(a.statistics) == js(b.statistics)
    ma, mb = read_manifest(tmp_path / "a"), read_manifest(tmp_path / "b")
    assert ma["weights"] == mb["weights"]  # identical weights files (same hashes)
    train_run(WORLD, TINY[:2], tmp_path / "c", steps=1024, episodes=50, workers=1, seed=4)
    mc = read_manifest(tmp_path / "c")
    assert all(mc["weights"][k]["sha256"] != ma["weights"][k]["sha256"] for k in ma["weights"])


def test_learning_beats_untrained() -> None:
    sub = next(s for s in SUBS if s.name == "d3->d4")
    cfg = PpoConfig()
    trained = train_policy(WORLD, sub, 5000, seed=1, config=cfg)
    untrained = train_policy(WORLD, sub, 0, seed=1, config=cfg)
    p_trained = estimate(trained, WORLD, sub, 300, seed=2).success
    p_untrained = estimate(untrained, WORLD, sub, 300, seed=2).success
    assert p_trained > p_untrained + 0.4, (p_trained, p_untrained)


def test_estimate_counts() -> None:
    sub = TINY[0]
    st = estimate(make_policy(WORLD, sub, PpoConfig()), WORLD, sub, 64, seed=0)
    assert st.episodes == 64 and st.successes == round(st.success * 64)
    assert 0.0 <= st.success <= 1.0


def test_manifest_contents_and_reuse(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = train_run(WORLD, TINY[:2], out, steps=256, episodes=20, workers=1, seed=0)
    assert sorted(first.trained) == sorted(s.name for s in TINY[:2])
    m = read_manifest(out)
    for key in ("world", "subtasks", "hyperparameters", "seeds", "versions", "statistics",
                "weights"):
        assert key in m
    for name, w in m["weights"].items():
        assert verify_weights(out, name, m).is_file() and len(w["sha256"]) == 64
    again = train_run(WORLD, TINY[:2], out, steps=256, episodes=20, workers=1, seed=0)
    assert again.trained == [] and sorted(again.skipped) == sorted(first.trained)
    with pytest.raises(MoprlError, match="other settings"):
        train_run(WORLD, TINY[:2], out, steps=512, episodes=20, workers=1, seed=0)
    with pytest.raises(MoprlError, match="other subtasks"):
        train_run(WORLD, TINY, out, steps=256, episodes=20, workers=1, seed=0)
    run = load_grid_run(out)
    assert set(run.statistics) == {s.name for s in TINY[:2]}


def test_tampered_weights_detected_and_pickle_never_runs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_run(WORLD, TINY[:1], out, steps=128, episodes=10, workers=1, seed=0)
    m = read_manifest(out)
    name = TINY[0].name
    path = out / m["weights"][name]["file"]
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self) -> tuple[object, tuple[str]]:
            return (os.system, (f"touch {marker}",))

    path.write_bytes(pickle.dumps(Payload()))
    with pytest.raises(MoprlError, match="do not match their recorded SHA-256"):
        verify_weights(out, name, m)
    with pytest.raises(MoprlError, match=r"retrain it"):
        train_run(WORLD, TINY[:1], out, steps=128, episodes=10, workers=1, seed=0)
    # even bypassing the hash, the safetensors loader refuses a pickle
    from safetensors.torch import load_file

    with pytest.raises(Exception):  # noqa: B017 - any parse error will do
        load_file(str(path))
    assert not marker.exists()
    fixed = train_run(WORLD, TINY[:1], out, steps=128, episodes=10, workers=1, seed=0,
                      force=True)
    assert fixed.trained == [name]
    verify_weights(out, name, read_manifest(out))


def test_weights_with_matching_hash_but_not_safetensors(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str],
                                                        ) -> None:
    """A weights file whose recorded hash matches but that is not safetensors (or
    not this network's) is a located message with exit status 2, not a traceback."""
    import hashlib

    from moprl.cli import main
    from moprl.control.controller import load_path_policies
    from moprl.io import atomic_write_text

    assert TINY[0].name == "start->d1"
    out = tmp_path / "run"
    train_run(WORLD, TINY[:1], out, steps=128, episodes=10, workers=1, seed=0)
    m = read_manifest(out)
    name = TINY[0].name
    path = out / m["weights"][name]["file"]
    path.write_bytes(b"not a safetensors file at all")
    m["weights"][name]["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    m["statistics"][name].update(success=0.9, cost=10.0, cost_std=1.0, successes=9)
    atomic_write_text(out / "manifest.json", json.dumps(m))
    run = load_grid_run(out)
    with pytest.raises(MoprlError, match="not the safetensors weights of subtask"):
        load_path_policies(run, [TINY[0]])
    assert main(["run", str(out), "F d1", "--episodes", "5"]) == 2
    assert "not the safetensors weights" in capsys.readouterr().err


def test_parallel_equals_sequential(tmp_path: Path) -> None:
    seq = train_run(WORLD, TINY, tmp_path / "s", steps=256, episodes=20, workers=1, seed=5)
    par = train_run(WORLD, TINY, tmp_path / "p", steps=256, episodes=20, workers=2, seed=5)
    assert js(seq.statistics) == js(par.statistics)


def _moprl(*args: str) -> list[str]:
    return [sys.executable, "-m", "moprl.cli", *args]


def test_resume_after_kill(tmp_path: Path) -> None:
    out = tmp_path / "run"
    subs = tmp_path / "subs.toml"
    from moprl.subtasks import dumps_subtasks

    subs.write_text(dumps_subtasks(TINY, WORLD))
    # one job per subtask (the SB3 learner), so that the run can stop between them
    cmd = _moprl("train", "four-rooms", "--subtasks", str(subs), "--steps", "2048",
                 "--episodes", "20", "--workers", "1", "--out", str(out), "--json",
                 "--learner", "sb3")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    first = None
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            m = json.loads((out / "manifest.json").read_text())
        except (OSError, ValueError):
            m = {}
        if m.get("statistics"):
            first = next(iter(m["statistics"]))
            break
        time.sleep(0.05)
    assert first is not None, "no subtask finished in time"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    m = read_manifest(out)
    assert len(m["statistics"]) < len(TINY), "killed too late to test resume"
    weights = out / m["weights"][first]["file"]
    before = (weights.read_bytes(), weights.stat().st_mtime_ns)
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert first in doc["skipped"] and first not in doc["trained"]
    assert (weights.read_bytes(), weights.stat().st_mtime_ns) == before
    assert set(doc["statistics"]) == {s.name for s in TINY}


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    parent_of = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if fields[0] != "Z":
                parent_of[int(entry.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parent_of.items() if p in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_workers_die_with_a_killed_parent(tmp_path: Path) -> None:
    """kill -9 of `moprl train` (the parent only, not its group): the pool manager
    and every PPO worker end within seconds instead of training on as orphans."""
    subs = tmp_path / "subs.toml"
    from moprl.subtasks import dumps_subtasks

    subs.write_text(dumps_subtasks(TINY, WORLD))
    cmd = _moprl("train", "four-rooms", "--subtasks", str(subs), "--steps", "200000",
                 "--episodes", "20", "--workers", "2", "--out", str(tmp_path / "run"),
                 "--learner", "sb3")  # one job per subtask: both workers busy
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: set[int] = set()
    try:
        deadline = time.time() + 60
        while time.time() < deadline and len(kids) < 3:  # manager + 2 workers
            time.sleep(0.2)
            kids = _children(proc.pid)
        assert len(kids) >= 3, f"workers did not start: {kids}"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.2)
        assert not [k for k in kids if _alive(k)], "orphans left running"
    finally:  # never leave them behind, even when the check fails
        for k in kids | _children(proc.pid):
            if _alive(k):
                os.kill(k, signal.SIGKILL)


def test_second_train_on_one_directory_is_refused(tmp_path: Path) -> None:
    """While a run directory's lock is held, another `moprl train` says who holds it
    and exits 2 without touching the directory."""
    from moprl.cli import main
    from moprl.learning.store import run_lock

    out = tmp_path / "run"
    out.mkdir()
    with run_lock(out):
        with pytest.raises(MoprlError, match=rf"in use by moprl train \(pid {os.getpid()}"):
            train_run(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1, seed=0)
        assert main(["train", "four-rooms", "--subtasks", "small", "--steps", "64",
                     "--out", str(out)]) == 2
        assert not (out / "manifest.json").exists()
    # released: the same command now works, and the lock file is not "foreign content"
    train_run(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1, seed=0)
    assert TINY[0].name in read_manifest(out)["statistics"]


@pytest.mark.parametrize("damage", ["delete", "corrupt"])
def test_manifest_restored_from_backup(tmp_path: Path, damage: str,
                                       capfd: pytest.CaptureFixture[str]) -> None:
    """A deleted or corrupt manifest: the message names the backup and --force; with
    --force the run is restored and nothing is retrained."""
    out = tmp_path / "run"
    first = train_run(WORLD, TINY[:2], out, steps=64, episodes=5, workers=1, seed=0)
    manifest = out / "manifest.json"
    good = read_manifest(out)
    if damage == "delete":
        manifest.unlink()
    else:
        manifest.write_text('{"format": "moprl-run", "version": 1, "world": ')
    with pytest.raises(MoprlError, match=r"backup copy is in .*force restores it") as info:
        load_grid_run(out)
    assert info.value.hint == "restore"
    with pytest.raises(MoprlError, match=r"force restores it"):
        train_run(WORLD, TINY[:2], out, steps=64, episodes=5, workers=1, seed=0)
    from moprl.cli import main

    assert main(["plan", str(out), "F d4"]) == 2  # the command line names the flag
    assert "rerun the same 'moprl train' command with --force" in capfd.readouterr().err
    again = train_run(WORLD, TINY[:2], out, steps=64, episodes=5, workers=1, seed=0,
                      force=True)
    assert again.trained == [] and sorted(again.skipped) == sorted(first.trained)
    assert read_manifest(out)["statistics"] == good["statistics"]
    assert js(load_grid_run(out).statistics) == js(first.statistics)


def test_finished_run_usable_read_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Training again into a finished run that cannot be written does nothing and
    writes nothing; with work left it says the directory is not writable."""
    import moprl.learning.train as tr

    out = tmp_path / "run"
    first = train_run(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1, seed=0)
    files = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    real_access = os.access
    monkeypatch.setattr(tr.os, "access", lambda p, mode: False if mode & os.W_OK
                        else real_access(p, mode))
    again = train_run(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1, seed=0)
    assert again.trained == [] and again.skipped == [TINY[0].name]
    assert js(again.statistics) == js(first.statistics)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == files
    with pytest.raises(MoprlError, match=r"not writable and 2 subtask\(s\) still need"):
        train_run(WORLD, TINY[:2], tmp_path / "run2", steps=64, episodes=5, workers=1, seed=0)


def test_progress_reaches_the_parent_from_worker_processes(tmp_path: Path) -> None:
    """Two jobs on two local workers: every subtask reports its rollouts (steps
    growing to the budget) and then that it finished."""
    from dataclasses import replace

    subs = [s for s in SUBS if s.name in ("start->d1", "d3->g")]
    events: list[tuple[str, int, int, int]] = []
    train_run(WORLD, subs, tmp_path / "run", 512, 10, workers=2, seed=1,
              config=replace(PpoConfig(), group=1),
              on_progress=lambda *e: events.append(e))
    for s in subs:
        mine = [e for e in events if e[0] == s.name]
        assert [e[1] for e in mine if e[2] >= 0] == [256, 512]  # one per rollout
        assert mine[-1][1:3] == (512, -1)  # then: trained and estimated


def test_a_worker_watches_the_pool_owner_not_its_parent() -> None:
    """Forked by the fork server, a worker's parent is the server, which outlives the
    run while any worker holds it: the worker watches the process that started the
    pool instead and ends (status 1) once that one has ended, or at once when it is
    already gone."""
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    code = ("import sys, time; from moprl.learning.train import watch_parent; "
            "watch_parent(int(sys.argv[1])); time.sleep(60)")
    watcher = subprocess.Popen([sys.executable, "-c", code, str(sleeper.pid)])
    try:
        time.sleep(1.0)
        assert watcher.poll() is None  # the watched process lives: so does the watcher
        sleeper.kill()
        sleeper.wait()
        assert watcher.wait(timeout=10) == 1
        gone = subprocess.Popen([sys.executable, "-c", code, str(sleeper.pid)])
        assert gone.wait(timeout=10) == 1
    finally:
        for p in (sleeper, watcher):
            if p.poll() is None:
                p.kill()


def test_background_optima_run_at_idle_priority() -> None:
    """The optimum thread yields the cores to the training workers: its own nice
    value is 19, the caller's is unchanged (Linux schedules threads separately)."""
    import os
    import threading

    from moprl.learning.train import Background

    def nice() -> int:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    before = nice()
    assert Background(nice, idle=True).result() == 19
    assert Background(nice).result() == before and nice() == before


def test_train_keeps_the_optima_beside_the_run(tmp_path: Path) -> None:
    """The library's train job: the summary and each subtask's exact optimum at the
    run's cap, computed beside training and kept in the manifest (read back, not
    recomputed, on a second call)."""
    from moprl.learning.store import read_manifest
    from moprl.learning.train import train

    out = tmp_path / "run"
    first = train(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1)
    opt = first.optima[TINY[0].name]
    assert opt is not None and opt.success > 0.99 and first.summary.trained == [TINY[0].name]
    assert read_manifest(out)["optimum"]["subtasks"] == {
        k: None if v is None else v.to_json() for k, v in first.optima.items()}
    again = train(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1)
    assert again.optima == first.optima and again.summary.skipped == [TINY[0].name]
    assert train(WORLD, TINY[:1], out, steps=64, episodes=5, workers=1,
                 optimum=False).optima == {}
