"""Ray as users run it: a local instance on loopback only, and a cluster started apart.

* Every Ray instance the project starts for itself (``RayExecutor`` without an address, hence
  ``csc optimize --executor ray``; ``csc train --algo rllib-ppo`` through the same
  :func:`csc_env.runs.procs.start_local_ray`) has node address 127.0.0.1 and no listening port
  outside 127.0.0.0/8: checked on the sockets of every process of its own session.
* A cluster started apart, as docs/optimize.md gives it: ``ray get-auth-token --generate`` (in a
  temporary HOME, never the user's token), ``ray start --head --block`` on 127.0.0.1 in a session
  of its own, then ``csc optimize --executor ray --address`` (its front equals the process
  pool's) and ``csc train --algo rllib-ppo --address``; a missing or wrong token is one line,
  exit 2. The cluster is stopped by the pid of its ``ray start`` and then every process left in
  its session, never by name. Every address is on 127.0.0.1: no traffic leaves the machine.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny_nsga2.yaml"
SMALL = ROOT / "configs" / "small.yaml"
pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs /proc (Linux)")
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
OPT = ["--generations", "2", "--set", "optimizer.population=4", "--set", "optimizer.seeds_per_individual=1",
       "--set", "optimizer.reeval_seeds=1", "--no-progress"]


# ---------------------------------------------------------------------------- sockets of a session
def _hex_addr(h: str) -> str:
    """``/proc/net/tcp{,6}`` local address (hex) -> dotted / colon text."""
    ip, _, _port = h.partition(":")
    raw = bytes.fromhex(ip)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def _listening() -> dict[str, tuple[str, int]]:
    """``{socket inode: (address, port)}`` of every listening TCP socket of this network namespace."""
    out = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] == "0A":  # LISTEN
                out[f[9]] = (_hex_addr(f[1]), int(f[1].rsplit(":", 1)[1], 16))
    return out


def _session_pids(sid: int) -> list[int]:
    pids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                st = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(st[3]) == sid and st[0] != "Z":
                pids.append(int(d))
    return pids


def _ports_of(pids) -> list[tuple[int, str, int]]:
    """``(pid, address, port)`` of every listening socket the processes hold."""
    listening = _listening()
    out = []
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                ino = link[8:-1]
                if ino in listening:
                    out.append((pid, *listening[ino]))
    return out


def _is_loopback(addr: str) -> bool:
    return addr.startswith("127.") or addr in ("::1",) or addr.startswith("::ffff:127.")


def _stop_session(leader: subprocess.Popen, sid: int, timeout: float = 60) -> None:
    """SIGTERM the session's leader (``ray start --block`` stops its processes), then SIGKILL
    whatever of that session is left: only processes this test started."""
    if leader.poll() is None:
        leader.send_signal(signal.SIGTERM)
        try:
            leader.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            leader.kill()
    deadline = time.time() + 20
    while time.time() < deadline:
        left = _session_pids(sid)
        if not left:
            return
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.5)


def _short_dir(prefix: str) -> Path:
    """A short-named temp folder: Ray's socket paths under it must stay below 108 bytes."""
    return Path(tempfile.mkdtemp(prefix=prefix, dir="/tmp" if os.path.isdir("/tmp") else None))


# ---------------------------------------------------------------------------- a local Ray
LOCAL_SCRIPT = textwrap.dedent("""
    import json, os, sys
    sys.path.insert(0, sys.argv[1])
    import ray
    from csc_env.config import load_config
    from csc_env.optimize.executors import RayExecutor
    from test_ray_cluster import _ports_of, _session_pids

    cfg = load_config(sys.argv[2])
    ex = RayExecutor(cfg, "gradient", workers=1)         # what csc optimize --executor ray starts
    x = [[5, 5, 1, 1, 1, 1, 45.0, 60.0]]
    ex.evaluate(x, [0])                                  # a worker process is up
    nodes = [n["NodeManagerAddress"] for n in ray.nodes()]
    gcs = ray.get_runtime_context().gcs_address
    ports = _ports_of(_session_pids(os.getsid(0)))
    ex.close()
    print(json.dumps({"nodes": nodes, "gcs": gcs, "ports": ports,
                      "env": os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}))
""")


def test_a_local_ray_listens_on_loopback_only(tmp_path):
    script = tmp_path / "local_ray.py"
    script.write_text(LOCAL_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    rt = _short_dir("csc-rt-")
    env.update(PYTHONPATH=str(ROOT), RAY_TMPDIR=str(rt), OMP_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, str(script), str(Path(__file__).parent), str(SMALL)],
                         env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        out, err = p.communicate(timeout=300)
    finally:
        _stop_session(p, p.pid)
        shutil.rmtree(rt, ignore_errors=True)
    assert p.returncode == 0, err
    res = json.loads(out.strip().splitlines()[-1])
    assert res["nodes"] == ["127.0.0.1"], res
    assert res["gcs"].startswith("127.0.0.1:"), res
    assert res["ports"], "no listening socket seen: the check would prove nothing"
    outside = [p for p in res["ports"] if not _is_loopback(p[1])]
    assert not outside, f"Ray ports outside loopback: {outside}"
    assert res["env"] is None  # the loopback setting does not leak into the caller's environment


# ---------------------------------------------------------------------------- a cluster started apart
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Ray head on 127.0.0.1 with token authentication, in a HOME of its own."""
    base = tmp_path_factory.mktemp("cl")
    home = base / "home"
    home.mkdir()
    env = dict(os.environ, HOME=str(home), **LOOPBACK)
    for var in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE", "RAY_ADDRESS"):
        env.pop(var, None)
    ray_bin = Path(sys.executable).with_name("ray")
    r = subprocess.run([str(ray_bin), "get-auth-token", "--generate"], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    token = home / ".ray" / "auth_token"
    assert token.is_file()
    port = _free_port()
    temp = _short_dir("csc-cl-")
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", f"--port={port}",
                             "--node-ip-address=127.0.0.1", f"--temp-dir={temp}", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats",
                             f"--ray-client-server-port={_free_port()}"],
                            env=env, cwd=base, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        deadline = time.time() + 180
        while time.time() < deadline and head.poll() is None:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=2).close()
                if list(temp.glob("session_*/logs/raylet.out")):
                    break
            except OSError:
                pass
            time.sleep(1)
        assert head.poll() is None, head.stderr.read()
        time.sleep(3)  # the raylet registers with the GCS
        yield {"address": f"127.0.0.1:{port}", "env": env, "home": home, "token": token,
               "head": head, "base": base}
    finally:
        _stop_session(head, head.pid)
        shutil.rmtree(temp, ignore_errors=True)
        assert not _session_pids(head.pid)


def _csc(cluster, *argv, env=None, timeout=600):
    e = dict(cluster["env"] if env is None else env, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "csc_env.cli.main", *argv], cwd=cluster["base"], env=e,
                          capture_output=True, text=True, timeout=timeout)


def test_cluster_head_is_on_loopback(cluster):
    ports = _ports_of(_session_pids(cluster["head"].pid))
    assert ports
    outside = [p for p in ports if not _is_loopback(p[1])]
    assert not outside, f"cluster ports outside loopback: {outside}"


@pytest.mark.parametrize("replication", ["fixed", "adaptive"])
def test_csc_optimize_on_the_cluster_gives_the_process_pool_front(cluster, tmp_path, replication):
    """The tiny budget with one world per design, and with adaptive replication (the rule of
    configs/robust_nsga2.yaml, tests/test_robust_optimize.py): the same run as the pool's."""
    opt = list(OPT)
    if replication == "adaptive":
        from test_robust_optimize import ADAPTIVE

        opt = ["--generations", "2", "--no-progress"]
        for k, v in ADAPTIVE.items():
            opt += ["--set", f"{k}={v}"]
    a = _csc(cluster, "optimize", "--config", str(TINY), "--executor", "ray", "--address",
             cluster["address"], "--out", str(tmp_path / "ray"), *opt)
    assert a.returncode == 0, a.stderr
    b = _csc(cluster, "optimize", "--config", str(TINY), "--executor", "process", "--workers", "2",
             "--out", str(tmp_path / "pool"), *opt)
    assert b.returncode == 0, b.stderr
    ra = json.loads((tmp_path / "ray" / "pareto.json").read_text())
    rb = json.loads((tmp_path / "pool" / "pareto.json").read_text())
    assert ra["points"] == rb["points"] and ra["points"]
    assert (tmp_path / "ray" / "evaluations.csv").read_text() == (tmp_path / "pool" / "evaluations.csv").read_text()
    sa, sb = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("ray", "pool"))
    assert sa["executor"] == "ray" and sb["executor"] == "process"
    assert sa["missions"] == sb["missions"] and sa["hypervolume"] == sb["hypervolume"]
    if replication == "adaptive":  # the designs really got different numbers of worlds
        worlds = {int(r["worlds"]) for r in csv.DictReader((tmp_path / "ray" / "evaluations.csv").open())}
        assert len(worlds) > 1, worlds


@pytest.mark.parametrize("how", ["missing", "wrong"])
def test_a_missing_or_wrong_token_is_one_line(cluster, tmp_path, how):
    env = dict(cluster["env"])
    if how == "missing":
        env["HOME"] = str(tmp_path)  # no ~/.ray/auth_token here
    else:
        env["RAY_AUTH_TOKEN"] = "0" * 64
    r = _csc(cluster, "optimize", "--config", str(TINY), "--executor", "ray", "--address",
             cluster["address"], "--out", str(tmp_path / "o"), *OPT, env=env, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"csc optimize: --address {cluster['address']}: cannot connect to Ray:")
    assert ("no token" in lines[0]) if how == "missing" else ("incorrect" in lines[0]), lines[0]
    assert not (tmp_path / "o").exists()  # refused before the folder was taken


@pytest.mark.slow  # about 50 s of RLlib start-up under load; the optimize run above is the tiny one
def test_csc_train_rllib_on_the_cluster(cluster, tmp_path):
    pytest.importorskip("ray.rllib")
    from tiny_marl import tiny_rllib_config

    import yaml

    cfg = tiny_rllib_config(tmp_path, iters=1)
    cfg.write_text(yaml.safe_dump({**yaml.safe_load(cfg.read_text()), "num_env_runners": 1}))
    r = _csc(cluster, "train", "--algo", "rllib-ppo", "--config", str(cfg),
             "--address", cluster["address"], "--runs-dir", str(tmp_path / "runs"), "--name", "c")
    assert r.returncode == 0, r.stderr
    ck = tmp_path / "runs" / "c" / "checkpoint"
    assert (ck / "csc_policy.json").is_file()
    assert cluster["head"].poll() is None  # the cluster is left running
    bad = dict(cluster["env"], HOME=str(tmp_path))
    r = _csc(cluster, "train", "--algo", "rllib-ppo", "--config", str(cfg),
             "--address", cluster["address"], "--runs-dir", str(tmp_path / "runs"), "--name", "d",
             env=bad, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "cannot connect to Ray" in lines[0], r.stderr
