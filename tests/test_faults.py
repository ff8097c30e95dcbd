"""Faults: killed runs and workers, damaged checkpoints, unreachable clusters, oversized pools.

The process tests start real ``csc optimize`` processes in their own session and count the
session's live (non-zombie) processes through ``/proc`` after the kill.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from csc_env.optimize.checkpoint import CheckpointWarning, load_checkpoint, save_checkpoint
from csc_env.config import ConfigError, load_config
from csc_env.runs.folders import open_finished_run, read_status

from csc_env.runs.procs import usable_cpus

ROOT = Path(__file__).resolve().parents[1]
#: ``--workers 2`` starts a pool only where two CPUs are usable (it is capped at the CPUs)
TWO_CPUS = pytest.mark.skipif(usable_cpus() < 2, reason="needs 2 usable CPUs: --workers 2 is "
                                                        "capped at the CPUs this process may use")
TINY = ROOT / "configs" / "tiny_nsga2.yaml"
# 24 worlds per individual: a generation of the tiny run lasts about a second
SLOW = ["--set", "optimizer.seeds_per_individual=24", "--set", "optimizer.reeval_seeds=2"]
SLOW_OVERRIDES = {"optimizer.seeds_per_individual": 24, "optimizer.reeval_seeds": 2}
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           OMP_NUM_THREADS="1")
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")


# ---------------------------------------------------------------------------- helpers
def _stat(pid: int) -> list[str] | None:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] != "Z"


def _session(sid: int) -> list[int]:
    """Live processes of session ``sid`` other than its leader."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit() and int(d) != sid:
            st = _stat(int(d))
            if st is not None and st[0] != "Z" and int(st[3]) == sid:
                out.append(int(d))
    return out


def _ctrl_c_default() -> None:
    """In the child: Ctrl-C as at a terminal. A test runner started in the background (``pytest
    &`` from a script) ignores SIGINT, and its children inherit that, so Python would never raise
    KeyboardInterrupt there."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _csc(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "csc_env.cli.main", *args], cwd=ROOT, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_ctrl_c_default, **kw)


def _wait_generation(out: Path, proc: subprocess.Popen, generation: int, timeout: float = 180) -> int:
    info = out / "checkpoint.json"
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        try:
            g = json.loads(info.read_text())["generation"]
            if g >= generation:
                return g
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.02)
    raise AssertionError(f"no checkpoint of generation {generation}: {proc.poll()} {proc.stderr.read()}")


def _temporaries(out: Path) -> list[str]:
    return sorted(p.name for p in out.glob(".*.tmp"))


# ---------------------------------------------------------------------------- workers die with their parent
@TWO_CPUS
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_csc_optimize_leaves_no_process_and_no_temporary(tmp_path, sig):
    out = tmp_path / "run"
    proc = _csc("optimize", "--config", str(TINY), "--workers", "2", "--out", str(out), "--no-progress", *SLOW)
    _wait_generation(out, proc, 1)
    before = _session(proc.pid)
    assert len(before) >= 3, before  # two pool workers and the resource tracker
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    left = before
    deadline = time.time() + 5.0  # "within a few seconds"
    while time.time() < deadline and left:
        time.sleep(0.1)
        left = [p for p in before if _alive(p)]
    assert left == [], f"still alive after 5 s: {left}"
    assert _session(proc.pid) == []
    assert _temporaries(out) == []
    if sig == signal.SIGTERM:  # handled like Ctrl-C: one line, the run marked interrupted
        assert proc.returncode == 130 and "Traceback" not in err, err
        assert err.strip().splitlines()[-1] == "csc optimize: interrupted"
        assert read_status(out)["state"] == "interrupted"
        with pytest.raises(ConfigError, match="the run interrupted"):
            open_finished_run(out)
    else:
        assert proc.returncode == -signal.SIGKILL
        with pytest.raises(ConfigError, match="the run was killed while running"):
            open_finished_run(out)
        # a kill -9 in the middle of an atomic write leaves a temporary: the next start removes it
        (out / ".checkpoint.pkl.x1y2z3.tmp").write_bytes(b"half a pickle")
        from csc_env.cli.main import main

        assert main(["optimize", "--resume", str(out), "--executor", "serial", "--no-progress"]) == 0
        assert _temporaries(out) == []
        assert open_finished_run(out, kind="optimize", needs=["pareto.json"]).status["generations"] == 3


WATCHED = textwrap.dedent("""
    import os, sys, time
    import csc_env.runs.procs as procs
    procs._set_pdeathsig = lambda *a: False      # the portable fallback alone: the watchdog
    procs.die_with_parent(int(sys.argv[1]), period_s=0.2)
    print(os.getpid(), flush=True)
    time.sleep(120)
""")
PARENT = textwrap.dedent("""
    import os, subprocess, sys, time
    w = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(os.getpid())], stdout=subprocess.PIPE, text=True)
    print(w.stdout.readline().strip(), flush=True)
    time.sleep(120)
""")


def test_watchdog_alone_kills_an_orphaned_worker():
    parent = subprocess.Popen([sys.executable, "-c", PARENT, WATCHED], env=ENV, stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    worker = int(parent.stdout.readline())
    assert _alive(worker)
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.time() + 5.0
    while time.time() < deadline and _alive(worker):
        time.sleep(0.05)
    assert not _alive(worker)


def test_pdeathsig_kills_a_pool_worker_of_a_killed_parent():
    # the pool's workers and the resource tracker are the session's processes
    script = textwrap.dedent("""
        import os, time, multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        from csc_env.runs.procs import pool_initializer
        if __name__ == "__main__":
            pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=pool_initializer,
                                       initargs=(os.getpid(),))
            list(pool.map(abs, range(8)))
            print("ready", flush=True)
            time.sleep(120)
    """)
    p = subprocess.Popen([sys.executable, "-c", script], env=ENV, stdout=subprocess.PIPE, text=True,
                         start_new_session=True)
    assert p.stdout.readline().strip() == "ready"
    before = _session(p.pid)
    assert len(before) >= 2
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    deadline = time.time() + 5.0
    while time.time() < deadline and any(_alive(q) for q in before):
        time.sleep(0.05)
    assert [q for q in before if _alive(q)] == []


def test_a_worker_arms_its_death_signal_without_starting_a_process():
    # a pool worker is the only process it adds: arming PR_SET_PDEATHSIG through
    # ctypes.util.find_library("c") ran `ldconfig -p` in a child of every worker (CI counted it)
    script = textwrap.dedent("""
        import signal, subprocess
        started = []
        def refuse(self, args, *a, **k):
            started.append(args)
            raise OSError("no process may start here")
        subprocess.Popen.__init__ = refuse
        from csc_env.runs import procs
        print(procs._set_pdeathsig(signal.SIGKILL), started)
    """)
    out = subprocess.run([sys.executable, "-c", script], env=ENV, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "[]"], out.stdout


def _nap_then_mark(task) -> int:
    """A task of a test pool: sleep, then leave a marker file (so a finished task shows)."""
    seconds, marker = task
    if seconds < 0:
        raise ValueError("a task's error")
    time.sleep(seconds)
    Path(marker).write_text("done")
    return seconds


@pytest.mark.parametrize("where", ["reader", "task"])
def test_an_interrupted_pool_stops_its_workers_without_waiting_for_their_tasks(tmp_path, where):
    import multiprocessing as mp

    from csc_env.runs.pool import TaskPool

    first = -1.0 if where == "task" else 0.0  # the first task fails, or the reader stops after it
    tasks = [(first, tmp_path / "m0")] + [(60.0, tmp_path / f"m{i}") for i in range(1, 5)]
    before = set(mp.active_children())  # other tests' processes, if any
    with pytest.raises(KeyboardInterrupt if where == "reader" else ValueError):
        with TaskPool(2) as pool:
            for _ in pool.imap(_nap_then_mark, tasks):
                raise KeyboardInterrupt  # Ctrl-C in the reader's loop
    # the 60-s tasks were running or queued: none finished, and no worker is left
    assert [p for p in mp.active_children() if p not in before] == []
    assert sorted(p.name for p in tmp_path.glob("m*")) == ([] if where == "task" else ["m0"])


def test_a_pool_queues_two_tasks_per_worker_ahead_and_keeps_the_order():
    from csc_env.runs.pool import TaskPool

    drawn = []

    def tasks():
        for i in range(-40, 0):
            drawn.append(i)
            yield i

    with TaskPool(2) as pool:
        results = pool.imap(abs, tasks())
        assert next(results) == 40
        assert len(drawn) == 2 * 2 + 1  # four queued at the start, one more for the one read
        assert list(results) == list(range(39, 0, -1))
    assert len(drawn) == 40


@pytest.mark.parametrize("sig,exc", [(signal.SIGTERM, "Terminated"), (signal.SIGINT, "KeyboardInterrupt")])
def test_a_signal_inside_signals_held_is_handled_when_the_block_ends(sig, exc):
    from csc_env.runs.procs import Terminated, signals_held, sigterm_raises

    def turns(seconds: float) -> None:
        # short sleeps in a loop: a signal whose Python handler is pending runs it at the next
        # turn, however late the kernel delivered it (another thread, a loaded machine)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            time.sleep(0.005)

    # Ctrl-C as at a terminal: a test runner started in the background by a shell without job
    # control inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    done = []
    try:
        with sigterm_raises():
            with pytest.raises(Terminated if exc == "Terminated" else KeyboardInterrupt):
                with signals_held():
                    os.kill(os.getpid(), sig)
                    turns(0.2)  # a handler would have run by now
                    done.append("the block went on")
            assert done == ["the block went on"]
            # the handlers are back: outside the block the signal raises (well before 10 s)
            with pytest.raises(Terminated if exc == "Terminated" else KeyboardInterrupt):
                os.kill(os.getpid(), sig)
                turns(10.0)
        if sig == signal.SIGINT:  # an ignored SIGINT stays ignored when the block ends
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            with signals_held():
                os.kill(os.getpid(), sig)
                turns(0.2)
            turns(0.2)
            assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old_int)


@pytest.mark.parametrize("where", ["zip entry", "torch.save"])
def test_a_signal_during_a_checkpoint_write_leaves_a_whole_checkpoint_then_interrupts(tmp_path, monkeypatch,
                                                                                      where):
    """SIGTERM inside torch's zip writer used to end in a RuntimeError from its cleanup (CI)."""
    pytest.importorskip("stable_baselines3")
    import zipfile

    import torch
    from stable_baselines3 import PPO

    from csc_env.runs.procs import Terminated, sigterm_raises
    from csc_train.sb3.ppo import save_model

    model = PPO("MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, device="cpu")
    owner, name = (zipfile.ZipFile, "writestr") if where == "zip entry" else (torch, "save")
    real = getattr(owner, name)

    def signalled(*a, **kw):  # the signal lands halfway through the checkpoint
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        return real(*a, **kw)

    monkeypatch.setattr(owner, name, signalled)
    with sigterm_raises(), pytest.raises(Terminated):
        save_model(model, tmp_path / "last.zip")
    monkeypatch.setattr(owner, name, real)
    assert PPO.load(tmp_path / "last.zip", device="cpu").n_steps == 16  # whole
    assert [p.name for p in tmp_path.iterdir()] == ["last.zip"]  # no temporary left


def test_atomic_write_removes_its_temporary_on_failure(tmp_path):
    from csc_env.runs.files import atomic_write

    with pytest.raises(RuntimeError):
        with atomic_write(tmp_path / "a.json") as fh:
            fh.write("half")
            raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- workers and ray
def test_cap_workers(monkeypatch):
    import csc_env.runs.procs as procs

    monkeypatch.setattr(procs, "usable_cpus", lambda: 4)
    notes = []
    assert procs.cap_workers(1000, 2, note=notes.append) == 2
    assert notes == ["note: --workers 1000 capped at 2 (2 task(s))"]
    assert procs.cap_workers(1000, 24, note=notes.append) == 4
    assert notes[-1] == "note: --workers 1000 capped at 4 (4 usable CPU(s))"
    assert procs.cap_workers(6, None, note=notes.append) == 4
    n = len(notes)
    assert procs.cap_workers(3, 10, note=notes.append) == 3 and len(notes) == n  # no note
    assert procs.cap_workers(2, 0, note=notes.append) == 1  # no task still needs one worker
    for bad in (0, -1, True, 2.5, "2"):
        with pytest.raises(ConfigError, match="--workers must be an integer >= 1"):
            procs.cap_workers(bad, 4)


def test_optimize_caps_workers_at_the_population(tmp_path, monkeypatch):
    import csc_env.runs.procs as procs
    from csc_env.optimize.run import optimize

    monkeypatch.setattr(procs, "usable_cpus", lambda: 64)
    log = []
    cfg = load_config(TINY, overrides={"optimizer.generations": 1, "optimizer.reeval_seeds": 1,
                                       "optimizer.population": 4})
    summary = optimize(cfg, tmp_path / "o", executor="process", workers=1000, progress=False, log=log.append)
    assert summary["workers"] == 4  # population 4: one task per individual
    assert "note: --workers 1000 capped at 4 (4 task(s))" in log


@pytest.mark.parametrize("address, needle", [
    ("127.0.0.1:1", r"--address 127.0.0.1:1: Ray cluster unreachable within 5 s \(Connection refused\)"),
    ("ray://127.0.0.1:1", r"Ray cluster unreachable"),
    ("no-port-here", r"expected auto, HOST:PORT or ray://HOST:PORT"),
])
def test_connect_ray_unreachable_is_one_line(address, needle):
    pytest.importorskip("ray")
    from csc_env.runs.procs import connect_ray

    with pytest.raises(ConfigError, match=needle) as err:
        connect_ray(address, timeout_s=5)
    assert "\n" not in str(err.value)


def test_connect_ray_times_out_on_a_silent_address():
    pytest.importorskip("ray")
    from csc_env.runs.procs import connect_ray

    # TEST-NET-1 (RFC 5737): routed nowhere, a connection attempt hangs until its timeout
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"192.0.2.1:6379: Ray cluster unreachable within 1 s"):
        connect_ray("192.0.2.1:6379", timeout_s=1)
    assert time.monotonic() - t0 < 60  # not the two minutes of ray.init


def test_cli_optimize_ray_unreachable_exits_2(tmp_path):
    pytest.importorskip("ray")
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "optimize", "--config", str(TINY), "--executor",
                        "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "r"), "--no-progress"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "Ray cluster unreachable" in r.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------- checkpoints
def _two_generations(folder: Path) -> None:
    save_checkpoint(folder, {"generation": 1, "data": list(range(100))}, info={"generation": 1})
    save_checkpoint(folder, {"generation": 2, "data": list(range(200))}, info={"generation": 2})


def test_checkpoint_round_trip_and_sidecar(tmp_path):
    _two_generations(tmp_path)
    state, meta = load_checkpoint(tmp_path)
    assert state["generation"] == 2 and meta["generation"] == 2 and not meta["fallback"]
    assert meta["bytes"] == (tmp_path / "checkpoint.pkl").stat().st_size
    import hashlib

    assert meta["sha256"] == hashlib.sha256((tmp_path / "checkpoint.pkl").read_bytes()).hexdigest()
    prev = json.loads((tmp_path / "checkpoint.prev.json").read_text())
    assert prev["generation"] == 1


def _truncate(p: Path):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _empty(p: Path):
    p.write_bytes(b"")


def _random(p: Path):
    p.write_bytes(np.random.default_rng(0).bytes(p.stat().st_size))


def _flip_sidecar_hash(p: Path):
    side = p.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["sha256"] = "0" * 64
    side.write_text(json.dumps(meta))


def _no_sidecar(p: Path):
    p.with_suffix(".json").unlink()


def _broken_sidecar(p: Path):
    p.with_suffix(".json").write_text("{not json")


DAMAGE = {"truncated": (_truncate, "truncated or overwritten"), "emptied": (_empty, "empty"),
          "random_bytes": (_random, "sha256 mismatch"), "hash_mismatch": (_flip_sidecar_hash, "sha256 mismatch"),
          "no_sidecar": (_no_sidecar, "no checkpoint.json"), "broken_sidecar": (_broken_sidecar, "checkpoint.json is damaged")}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_latest_checkpoint_falls_back_with_a_warning(tmp_path, damage):
    _two_generations(tmp_path)
    spoil, why = DAMAGE[damage]
    spoil(tmp_path / "checkpoint.pkl")
    with pytest.warns(CheckpointWarning, match=rf"checkpoint.pkl is damaged \({why}.*resuming from the previous"):
        state, meta = load_checkpoint(tmp_path)
    assert state["generation"] == 1 and meta["fallback"] and meta["generation"] == 1


@pytest.mark.parametrize("damage", ["truncated", "emptied", "random_bytes"])
def test_both_checkpoints_damaged_is_one_line(tmp_path, damage):
    _two_generations(tmp_path)
    spoil, why = DAMAGE[damage]
    spoil(tmp_path / "checkpoint.pkl")
    spoil(tmp_path / "checkpoint.prev.pkl")
    with pytest.raises(ConfigError) as err:
        load_checkpoint(tmp_path)
    msg = str(err.value)
    assert "\n" not in msg and "the run cannot be resumed" in msg
    assert f"checkpoint.pkl is damaged ({why}" in msg and f"checkpoint.prev.pkl ({why}" in msg


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "code ran"))


def test_crafted_checkpoint_is_not_unpickled(tmp_path):
    import pickle

    _two_generations(tmp_path)
    marker = tmp_path / "pwned"
    (tmp_path / "checkpoint.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.warns(CheckpointWarning, match="sha256 mismatch|truncated or overwritten"):
        state, _ = load_checkpoint(tmp_path)
    assert state["generation"] == 1 and not marker.exists()
    # alone (no previous checkpoint, no sidecar): refused without running it
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "checkpoint.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ConfigError, match="no checkpoint.json .*the run cannot be resumed"):
        load_checkpoint(lone)
    assert not marker.exists()


def test_a_verified_pickle_that_fails_validation_falls_back(tmp_path):
    save_checkpoint(tmp_path, {"generation": 1})
    save_checkpoint(tmp_path, ["not", "a", "state"])

    def validate(state):
        if not isinstance(state, dict):
            raise ValueError("not a csc optimize checkpoint")

    with pytest.warns(CheckpointWarning, match=r"does not load \(ValueError: not a csc optimize checkpoint\)"):
        state, _ = load_checkpoint(tmp_path, validate=validate)
    assert state == {"generation": 1}


def test_a_kill_between_the_checkpoint_writes_always_leaves_a_good_pair(tmp_path, monkeypatch):
    """Abort save_checkpoint after each of its writes in turn: load_checkpoint still succeeds."""
    import csc_env.optimize.checkpoint as ck
    import csc_env.runs.files as cio

    for stop_after in range(1, 4):  # the writes: prev sidecar, new pickle, new sidecar
        folder = tmp_path / f"k{stop_after}"
        folder.mkdir()
        _two_generations(folder)
        calls = {"n": 0}
        real = cio.atomic_write

        from contextlib import contextmanager

        @contextmanager
        def dying(path, mode="w", **kw):
            calls["n"] += 1
            with real(path, mode, **kw) as fh:
                yield fh
            if calls["n"] == stop_after:
                raise KeyboardInterrupt("killed")

        monkeypatch.setattr(ck, "atomic_write", dying)
        monkeypatch.setattr(cio, "atomic_write", dying)
        with pytest.raises(KeyboardInterrupt):
            ck.save_checkpoint(folder, {"generation": 3}, info={"generation": 3})
        monkeypatch.undo()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CheckpointWarning)
            state, meta = load_checkpoint(folder)
        assert state["generation"] in (2, 3), stop_after


def test_damaged_checkpoint_falls_back_and_gives_the_uninterrupted_front(tmp_path, monkeypatch):
    import csc_env.optimize.run as run_mod
    from csc_env.optimize.run import optimize

    cfg = load_config(TINY)
    optimize(cfg, tmp_path / "whole", executor="serial", progress=False, log=lambda s: None)

    real_save = run_mod._save_checkpoint

    def save_then_die(out, state):
        real_save(out, state)
        if state["generations_done"] == 2:
            raise KeyboardInterrupt("killed after generation 2")

    monkeypatch.setattr(run_mod, "_save_checkpoint", save_then_die)
    out = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        optimize(cfg, out, executor="serial", progress=False, log=lambda s: None)
    monkeypatch.undo()
    assert read_status(out)["state"] == "interrupted"
    _truncate(out / "checkpoint.pkl")
    log = []
    with pytest.warns(CheckpointWarning, match="resuming from the previous checkpoint"):
        optimize(None, out, executor="serial", resume=True, progress=False, log=log.append)
    assert any("resuming" in s and "after generation 1" in s for s in log), log
    for name in ("pareto.csv", "evaluations.csv", "generations.csv"):
        a, b = (tmp_path / "whole" / name).read_text(), (out / name).read_text()
        if name == "generations.csv":  # wall times differ; everything else is equal
            drop = lambda t: [[c for j, c in enumerate(r.split(",")) if j not in (4, 5)] for r in t.splitlines()]
            a, b = drop(a), drop(b)
        assert a == b, name
    assert open_finished_run(out, kind="optimize").status["generations"] == 3


def test_resume_with_both_checkpoints_damaged_exits_2(tmp_path):
    from csc_env.cli.main import main
    from csc_env.optimize.run import optimize

    out = tmp_path / "r"
    optimize(load_config(TINY), out, executor="serial", progress=False, log=lambda s: None)
    (out / "checkpoint.pkl").write_bytes(b"")
    (out / "checkpoint.prev.pkl").write_bytes(b"\x80\x04garbage")
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "optimize", "--resume", str(out), "--no-progress",
                        "--executor", "serial"], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "checkpoint.pkl is damaged (empty)" in lines[0]
    # the refused resume did not touch the finished run
    assert open_finished_run(out, kind="optimize", needs=["pareto.json"])


def test_a_damaged_checkpoint_is_one_warning_line_of_csc_optimize(tmp_path):
    """issue 20: the fallback is reported as a line of the command, not Python's warning lines."""
    from csc_env.optimize.run import optimize

    out = tmp_path / "w"
    cfg = load_config(TINY, overrides={"optimizer.generations": 2})
    optimize(cfg, out, executor="serial", progress=False, log=lambda s: None)
    _truncate(out / "checkpoint.pkl")
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "optimize", "--resume", str(out), "--generations",
                        "3", "--no-progress", "--executor", "serial"], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and "CheckpointWarning" not in r.stderr and "warnings.warn" not in r.stderr
    warn = [ln for ln in r.stderr.splitlines() if "warning" in ln.lower()]
    assert len(warn) == 1, r.stderr  # once, as one line
    assert warn[0].startswith(f"csc optimize: warning: {out / 'checkpoint.pkl'} is damaged (truncated or overwritten")
    assert warn[0].endswith("; resuming from the previous checkpoint checkpoint.prev.pkl")
    assert open_finished_run(out, kind="optimize").status["generations"] == 3


def test_a_full_disk_mid_search_is_one_line_and_the_run_resumes(tmp_path, monkeypatch, capsys):
    """issue 20: ENOSPC while writing generation 2's checkpoint: one line, exit 2, the status says
    failed with the reason, the checkpoint of generation 1 stays whole, and --resume finishes."""
    import errno

    from csc_env.cli.main import main
    from csc_env.runs import files

    out = tmp_path / "full"
    real = files._atomic_write
    seen = {"checkpoints": 0}

    def fake(path, mode="w", **kw):
        if Path(path).name == "checkpoint.pkl":
            seen["checkpoints"] += 1
            if seen["checkpoints"] == 2:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, mode, **kw)

    monkeypatch.setattr(files, "_atomic_write", fake)
    argv = ["optimize", "--config", str(TINY), "--executor", "serial", "--no-progress", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"csc optimize: {out / 'checkpoint.pkl'}: No space left on device"]
    st = read_status(out)
    assert st["state"] == "failed" and st["error"] == f"OSError: {out / 'checkpoint.pkl'}: No space left on device"
    assert json.loads((out / "checkpoint.json").read_text())["generation"] == 1
    assert not _temporaries(out)
    monkeypatch.undo()  # space freed
    assert main(["optimize", "--resume", str(out), "--executor", "serial", "--no-progress"]) == 0
    assert open_finished_run(out, kind="optimize").status["generations"] == 3


# ---------------------------------------------------------------------------- owned run folders, for real
def test_reusing_a_run_folder_deletes_the_old_run_first(tmp_path):
    from csc_env.optimize.run import optimize

    cfg = load_config(TINY, overrides={"optimizer.generations": 2})
    optimize(cfg, tmp_path / "a", executor="serial", progress=False, log=lambda s: None)
    (tmp_path / "a" / "notes.txt").write_text("the user's")
    with pytest.raises(ConfigError, match="already holds a run"):
        optimize(cfg, tmp_path / "a", executor="serial", progress=False, log=lambda s: None)
    other = cfg.replace(**{"optimizer.seed": 2, "optimizer.generations": 1})
    optimize(other, tmp_path / "a", executor="serial", progress=False, log=lambda s: None, reuse=True)
    optimize(other, tmp_path / "b", executor="serial", progress=False, log=lambda s: None)
    for name in ("config.yaml", "evaluations.csv", "pareto.csv"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text(), name
    assert not (tmp_path / "a" / "checkpoint.prev.pkl").exists()  # one generation: no previous one
    assert (tmp_path / "a" / "notes.txt").exists()
    assert open_finished_run(tmp_path / "a").status["generations"] == 1


def test_second_csc_optimize_into_the_same_folder_fails_at_once(tmp_path):
    out = tmp_path / "shared"
    # 12 generations (about 12 s idle): the first run is still live when the second has started
    # up, even on a loaded machine (3 generations ended first there)
    first = _csc("optimize", "--config", str(TINY), "--out", str(out), "--executor", "serial", "--no-progress",
                 "--generations", "12", *SLOW)
    deadline = time.time() + 60
    while time.time() < deadline and (read_status(out) or {}).get("state") != "running":
        time.sleep(0.02)
    holder = json.loads((out / "lock.json").read_text())
    second = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "optimize", "--config", str(TINY), "--out",
                             str(out), "--executor", "serial", "--no-progress", "--seed", "2"],
                            cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2 and "Traceback" not in second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1
    assert f"is in use by another run (PID {first.pid}, started {holder['started_at']}" in lines[0]
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    run = open_finished_run(out, kind="optimize")
    assert load_config(out / "config.yaml").optimizer.seed == 1  # the first run's config, untouched


def test_killed_extension_leaves_no_stale_finals_and_report_refuses(tmp_path):
    from csc_env.optimize.run import optimize

    out = tmp_path / "ext"
    optimize(load_config(TINY, overrides=SLOW_OVERRIDES), out, executor="serial", progress=False,
             log=lambda s: None)
    assert open_finished_run(out)
    proc = _csc("optimize", "--resume", str(out), "--generations", "8", "--executor", "serial", "--no-progress")
    _wait_generation(out, proc, 4)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    for name in ("pareto.csv", "pareto.json", "summary.json", "pareto_front.png", "manifest.json"):
        assert not (out / name).exists(), name  # the 3-generation finals went when the extension began
    assert load_config(out / "config.yaml").optimizer.generations == 8
    with pytest.raises(ConfigError, match="the run was killed while running"):
        open_finished_run(out)
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "report", str(out)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not list(out.glob("report_*"))


# ---------------------------------------------------------------------------- compare: workers, signals, status
def _wait_children(proc: subprocess.Popen, n: int, timeout: float = 180) -> list[int]:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        kids = _session(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} children: {proc.poll()} {proc.stderr.read()}")


COMPARE = ("compare", "--config", str(ROOT / "configs" / "small.yaml"), "--worlds", "40", "--policies",
           "gradient", "--fusion", "consensus", "--batch", "1", "--no-figures", "--quiet")


@TWO_CPUS
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=["SIGKILL", "SIGTERM", "SIGINT"])
def test_killing_csc_compare_with_workers_leaves_no_process_and_a_true_status(tmp_path, sig):
    out = tmp_path / "cmp"
    proc = _csc(*COMPARE[:4], "5000", *COMPARE[5:], "--workers", "2", "--out", str(out))
    before = _wait_children(proc, 2)
    time.sleep(0.5)
    before = sorted(set(before) | set(_session(proc.pid)))
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    left = before
    deadline = time.time() + 5.0
    while time.time() < deadline and left:
        time.sleep(0.1)
        left = [p for p in before if _alive(p)]
    assert left == [], f"still alive after 5 s: {left}"
    assert _session(proc.pid) == [] and _temporaries(out) == []
    assert not (out / "compare.json").exists()
    if sig == signal.SIGKILL:
        with pytest.raises(ConfigError, match="the run was killed while running"):
            open_finished_run(out)
    else:
        assert proc.returncode == 130 and "Traceback" not in err, err
        assert err.strip().splitlines()[-1] == "csc compare: interrupted"
        assert read_status(out)["state"] == "interrupted"
    # the folder is reusable by a new compare, which replaces the remains
    from csc_env.cli.main import main

    assert main([*COMPARE[:4], "1", *COMPARE[5:], "--out", str(out)]) == 0
    assert open_finished_run(out, kind="compare").status["state"] == "finished"


def test_compare_with_1000_workers_starts_no_more_than_the_cap(tmp_path):
    from csc_env.runs.procs import usable_cpus

    out = tmp_path / "cmp"
    proc = _csc(*COMPARE[:4], "2", *COMPARE[5:], "--workers", "1000", "--out", str(out))
    most = 0
    while proc.poll() is None:
        most = max(most, len(_session(proc.pid)))
        time.sleep(0.05)
    assert proc.returncode == 0, proc.stderr.read()
    # 2 worlds x 2 (seg., not) = 4 tasks, capped at the CPUs; plus the resource tracker
    assert most <= min(4, usable_cpus()) + 1, most


def test_second_compare_into_a_live_folder_fails_at_once_naming_the_holder(tmp_path):
    out = tmp_path / "cmp"
    first = _csc(*COMPARE[:4], "5000", *COMPARE[5:], "--workers", "1", "--out", str(out))  # long: killed below
    deadline = time.time() + 120
    while time.time() < deadline and (read_status(out) or {}).get("state") != "running":
        time.sleep(0.05)
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", *COMPARE, "--out", str(out)], cwd=ROOT,
                       env=ENV, capture_output=True, text=True, timeout=120)
    first.kill()
    first.communicate(timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    line, = r.stderr.strip().splitlines()
    assert "is in use by another run" in line and f"PID {first.pid}" in line, line
