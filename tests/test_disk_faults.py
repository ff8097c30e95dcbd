"""Full disks, read-only folders, paths too long, folders removed mid-run, oversized configs and
warnings: each ends a command with one line (exit 2, or the command's normal exit for a
warning), nothing half-written, the run folder marked ``failed`` with the reason.

* A real small filesystem: a 1 MiB tmpfs mounted by the test (root only; skipped with the
  reason otherwise) and filled, so the write fails with a real ``ENOSPC``.
* Everywhere else an injected ``OSError`` in :mod:`csc_env.runs.files` (the one writer of
  result files), for every command that writes.
* Size checks (:mod:`csc_env.config.limits`) against estimates worked out by hand.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from csc_env.cli.main import command_warnings, main
from csc_env.config import ConfigError, load_config
from csc_env.config import limits
from csc_env.runs import files
from csc_env.runs.folders import read_status

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
TINY = str(ROOT / "configs" / "tiny_nsga2.yaml")
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           OMP_NUM_THREADS="1")
ENV.pop(limits.MEMORY_LIMIT_ENV, None)
FAST = ["--set", "mission.duration_s=10"]


def _csc(*argv, cwd, env=None, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "csc_env.cli.main", *argv], cwd=cwd,
                          env=env or ENV, capture_output=True, text=True, timeout=timeout)


def _one_line(stderr: str) -> str:
    """The last line of stderr, after checking it is the only error line and no traceback."""
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.strip().splitlines() if not ln.startswith("csc-env: compiling")]
    assert len(lines) == 1, stderr
    return lines[0]


def _no_temporaries(folder: Path) -> None:
    left = [p.name for p in folder.rglob(".*") if p.is_file()] if folder.exists() else []
    assert not left, f"temporaries left behind: {left}"


# ---------------------------------------------------------------------------- a real full disk
@pytest.fixture
def small_fs(tmp_path):
    """A 1 MiB tmpfs at ``tmp_path/fs`` (unmounted after)."""
    d = tmp_path / "fs"
    d.mkdir()
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root on Linux")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _fill(fs: Path, leave_kib: int) -> Path:
    """A filler file leaving about ``leave_kib`` KiB free on ``fs``."""
    st = os.statvfs(fs)
    free = st.f_bavail * st.f_frsize
    filler = fs / "filler"
    with open(filler, "wb") as fh:
        fh.write(b"\0" * max(0, free - leave_kib * 1024))
    return filler


@pytest.mark.parametrize("cmd", ["simulate", "compare"])
def test_a_full_disk_is_one_line_a_failed_status_and_a_rerun_works(small_fs, tmp_path, cmd):
    out = small_fs / "out"
    argv = (["simulate", "--config", SMALL, "--gif", "--quiet", "--out", str(out), *FAST] if cmd == "simulate" else
            ["compare", "--config", SMALL, "--worlds", "2", "--quiet", "--out", str(out), *FAST])
    filler = _fill(small_fs, 60)  # the first figure does not fit
    r = _csc(*argv, cwd=tmp_path)
    line = _one_line(r.stderr)
    assert r.returncode == 2, r.stderr
    assert line.startswith(f"csc {cmd}: {out}/") and line.endswith(": No space left on device"), line
    st = read_status(out)
    assert st["state"] == "failed" and "No space left on device" in st["error"], st
    assert not (out / "manifest.json").exists()
    _no_temporaries(out)
    for p in out.iterdir():  # what is there is whole
        if p.suffix == ".json":
            json.loads(p.read_text())
    filler.unlink()  # space freed: the same command works
    r = _csc(*argv, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert read_status(out)["state"] == "finished"


def test_a_disk_full_to_the_last_byte_refuses_before_any_work(small_fs, tmp_path):
    _fill(small_fs, 0)
    try:
        with open(small_fs / "last", "wb") as fh:  # the last blocks too
            while True:
                fh.write(b"\0" * 4096)
                fh.flush()
    except OSError:
        pass
    r = _csc("simulate", "--config", SMALL, "--no-figures", "--quiet", "--out", str(small_fs / "s"), cwd=tmp_path)
    line = _one_line(r.stderr)
    assert r.returncode == 2
    assert line.startswith(f"csc simulate: --out {small_fs / 's'}: ") and "No space left on device" in line, line
    assert not (small_fs / "s").exists()


def test_a_read_only_filesystem_is_one_line(small_fs, tmp_path):
    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    r = _csc("compare", "--config", SMALL, "--worlds", "1", "--quiet", "--out", str(small_fs / "c"), cwd=tmp_path)
    assert r.returncode == 2
    assert _one_line(r.stderr) == f"csc compare: --out {small_fs / 'c'}: cannot create the folder (Read-only file system)"


# ---------------------------------------------------------------------------- injected errors
@pytest.fixture(scope="module")
def finished_optimize(tmp_path_factory):
    from csc_env.optimize.run import optimize

    out = tmp_path_factory.mktemp("opt") / "run"
    cfg = load_config(TINY, overrides={"optimizer.generations": 1, "optimizer.population": 4,
                                       "optimizer.reeval_seeds": 1, "optimizer.seeds_per_individual": 1})
    optimize(cfg, out, executor="serial", progress=False, log=lambda s: None)
    return out


def _argv(cmd: str, out: Path, run: Path) -> list[str]:
    return {
        "simulate": ["simulate", "--config", SMALL, "--quiet", "--out", str(out), *FAST],
        "compare": ["compare", "--config", SMALL, "--worlds", "1", "--no-figures", "--quiet",
                    "--out", str(out), *FAST],
        "evaluate": ["evaluate", "--config", SMALL, "--policies", "lawnmower", "--worlds", "1",
                     "--quiet", "--out", str(out), *FAST],
        "optimize": ["optimize", "--config", TINY, "--executor", "serial", "--generations", "1",
                     "--population", "4", "--set", "optimizer.reeval_seeds=1", "--set",
                     "optimizer.seeds_per_individual=1", "--no-progress", "--out", str(out)],
        "report": ["report", str(run), "--quiet", "--out", str(out)],
    }[cmd]


#: the file of each command whose write fails
TARGET = {"simulate": "paths.png", "compare": "compare.csv", "evaluate": "summary.csv",
          "optimize": "evaluations.csv", "report": "report.json"}
ERRNOS = [errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EIO]


def _inject(monkeypatch, fail) -> list:
    """Make :func:`csc_env.runs.files.atomic_write` raise ``fail(path)`` (an OSError or None)."""
    real = files._atomic_write
    calls = []

    def fake(path, mode="w", **kw):
        calls.append(Path(path).name)
        exc = fail(Path(path))
        if exc is not None:
            raise exc
        return real(path, mode, **kw)

    monkeypatch.setattr(files, "_atomic_write", fake)
    return calls


def _main(argv, capsys) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("code", ERRNOS, ids=[errno.errorcode[c] for c in ERRNOS])
@pytest.mark.parametrize("cmd", list(TARGET))
def test_a_failing_write_ends_every_command_with_one_line(tmp_path, monkeypatch, capsys, cmd, code,
                                                          finished_optimize):
    out = tmp_path / "out"
    calls = _inject(monkeypatch, lambda p: OSError(code, os.strerror(code)) if p.name == TARGET[cmd] else None)
    rc, err = _main(_argv(cmd, out, finished_optimize), capsys)
    assert TARGET[cmd] in calls
    assert rc == 2
    assert _one_line(err) == f"csc {cmd}: {out / TARGET[cmd]}: {os.strerror(code)}"
    st = read_status(out)
    assert st["state"] == "failed" and st["error"] == f"OSError: {out / TARGET[cmd]}: {os.strerror(code)}"
    assert not (out / TARGET[cmd]).exists() and not (out / "manifest.json").exists()
    _no_temporaries(out)


def test_a_status_that_cannot_be_written_is_said_in_the_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "s"
    state = {"broken": False}

    def fail(p):
        if p.name == "metrics.json":
            state["broken"] = True  # from here on the disk is full, status.json included
        return OSError(errno.ENOSPC, "No space left on device") if state["broken"] else None

    _inject(monkeypatch, fail)
    rc, err = _main(_argv("simulate", out, None), capsys)
    assert rc == 2
    assert _one_line(err) == (f"csc simulate: {out / 'metrics.json'}: No space left on device; "
                              f"{out / 'status.json'} could not be marked failed (No space left on device)")
    assert read_status(out)["state"] == "running"  # readers see a killed run, and say so
    _no_temporaries(out)


def test_a_run_folder_removed_mid_run_is_one_line(tmp_path, monkeypatch, capsys):
    import csc_env.cli.experiments as ex

    out = tmp_path / "c"
    real = ex.run_experiment

    def run_then_remove(*a, **kw):
        rows = real(*a, **kw)
        shutil.rmtree(out)  # the user deletes the folder while the command runs
        return rows

    monkeypatch.setattr(ex, "run_experiment", run_then_remove)
    rc, err = _main(_argv("compare", out, None), capsys)
    assert rc == 2
    line = _one_line(err)
    assert line.startswith(f"csc compare: {out}: the run folder was removed while the run was using it"), line
    assert not (out / "manifest.json").exists() and not (out / "status.json").exists()


def test_an_error_without_a_path_names_the_run_folder(tmp_path, monkeypatch, capsys):
    import csc_env.cli.experiments as ex

    out = tmp_path / "s"

    def gif_fails(*a, **kw):  # e.g. Pillow's writer hitting a full disk: no file name in the error
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ex, "write_mission_figures", gif_fails)
    rc, err = _main(_argv("simulate", out, None), capsys)
    assert rc == 2 and _one_line(err) == f"csc simulate: {out}: No space left on device"
    assert read_status(out)["state"] == "failed"


@pytest.mark.parametrize("where", ["component", "total"])
def test_a_path_too_long_is_one_line(tmp_path, capsys, where):
    out = tmp_path / ("a" * 300) if where == "component" else tmp_path.joinpath(*["b" * 200] * 25)
    rc, err = _main(_argv("simulate", out, None), capsys)
    assert rc == 2
    line = _one_line(err)
    assert line.startswith("csc simulate: --out ") and line.endswith(": File name too long"), line
    assert len(line) < 300  # the path is shortened, not pasted whole


def test_os_error_text():
    assert files.os_error_text(OSError(errno.ENOSPC, "No space left on device", "/x/y")) == \
        "/x/y: No space left on device"
    assert files.os_error_text(OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b")) == \
        "/a -> /b: Invalid cross-device link"
    assert files.os_error_text(OSError(errno.EIO, "Input/output error")) == "Input/output error"
    e = files.with_path(OSError(errno.ENOSPC, "No space left on device"), "/r/f.csv")
    assert e.filename == "/r/f.csv" and e.errno == errno.ENOSPC


# ---------------------------------------------------------------------------- sizes
def _cfg(**over):
    base = {"region.width_m": 1000.0, "region.height_m": 500.0, "region.cell_dx_m": 10.0,
            "region.cell_dy_m": 10.0, "mission.design.n_cx": 50, "mission.design.n_cy": 25,
            "bounds.n_cx": [10, 90], "bounds.n_cy": [10, 40], "mission.design.team_sizes": [2, 2, 2, 2]}
    return load_config(SMALL, overrides={**base, **over})


def test_estimate_worked_out_by_hand():
    # 100 x 50 = 5000 cells, 8 UAVs, one shared map: 5000 (96 + 16) + 8 x 512
    cfg = _cfg()
    est = limits.estimate_memory(cfg)
    assert est.parts == {"grid": 560_000, "agents": 4_096} and est.total == 564_096
    # 3 copies in each of 2 processes
    assert limits.estimate_memory(cfg, copies=3, processes=2).total == 6 * 564_096
    # per-agent maps (fusion none): 5000 (96 + 16 x 8 + 56 x 8) = 3 360 000
    assert limits.estimate_memory(_cfg(**{"fusion.mode": "none"})).parts["grid"] == 3_360_000
    # a communication range: per-agent maps and 8^2 x 33 bytes of graph
    est = limits.estimate_memory(_cfg(**{"fusion.comm_range_m": 300.0}))
    assert est.maps == 8 and est.parts["comm_graph"] == 2_112
    # observations: D = 4 x 21^2 + 8^2 + 6 = 1834 floats; 8 (4 D x 5 + 4096)
    assert limits.observation_size(cfg) == 1834
    assert limits.estimate_memory(cfg, observations=True).parts["observations"] == 8 * (4 * 1834 * 5 + 4096)
    # 31 frames of 5000 float32 cells; paths: (60 + 1) steps x 8 x 16
    est = limits.estimate_memory(cfg, frames=31, record_paths=True)
    assert est.parts["frames"] == 31 * 5000 * 4 and est.parts["paths"] == 61 * 8 * 16


def test_observation_size_is_the_builders():
    import csc_env

    for over in ({}, {"env.obs_window": 11, "env.obs_coarse": 4}):
        env = csc_env.parallel_env(SMALL, overrides=over)
        assert env.builder.size == limits.observation_size(env.cfg)


def test_check_size_names_the_fields_and_the_estimate(monkeypatch):
    monkeypatch.setenv(limits.MEMORY_LIMIT_ENV, "1M")
    cfg = _cfg()
    assert limits.check_size(cfg).total == 564_096
    with pytest.raises(ConfigError) as e:
        limits.check_size(cfg, what="the run", copies=2, copies_name="worlds per batch (--batch)")
    assert str(e.value) == (
        "the run needs about 1.08 MiB of memory (100 x 50 cells from region.width_m / region.cell_dx_m "
        "= 1000 / 10 and region.height_m / region.cell_dy_m = 500 / 10, 1 shared map x 2 worlds per "
        "batch (--batch)), more than the 1 MiB limit of CSC_MEMORY_LIMIT")
    monkeypatch.setenv(limits.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(ConfigError, match="CSC_MEMORY_LIMIT='lots': expected a size"):
        limits.check_size(cfg)


def test_caps_hold_whatever_the_memory(monkeypatch):
    monkeypatch.setenv(limits.MEMORY_LIMIT_ENV, "1000T")
    with pytest.raises(ConfigError, match=r"10000003 UAVs in one mission .* more than the limit of 10000"):
        load_config(SMALL, overrides={"mission.design.team_sizes": [10_000_000, 1, 1, 1]})
    with pytest.raises(ConfigError, match=r"region: 6000 x 6000 cells .* \(3.6e\+07 cells\), more than the limit of 25000000"):
        load_config(SMALL, overrides={"region.width_m": 300_000.0, "region.height_m": 300_000.0})


def test_env_constructor_refuses_before_allocating():
    import csc_env
    from csc_env.envs.csc_v0 import CSCParallelEnv

    with pytest.raises(ConfigError, match="more than the limit of 10000"):
        csc_env.parallel_env(SMALL, overrides={"mission.design.team_sizes": [10_000_000, 1, 1, 1]})
    with pytest.raises(ConfigError, match=r"needs about .* TiB of memory \(1000000 x 1000000 cells"):
        CSCParallelEnv(None, region__cell_dx_m=0.01, region__cell_dy_m=0.01)


def test_env_constructor_counts_observations(monkeypatch):
    import csc_env

    # 8 UAVs, window 201: D = 4 x 201^2 + 8^2 + 6 = 161 674 floats, 8 x (4 D x 5 + 4096) = 25.9 MB,
    # plus 1600 cells x 112 + 8 x 512 = 0.18 MB of grid and agents: 26.1 MB = 24.9 MiB
    over = {"env.obs_window": 201}
    csc_env.parallel_env(SMALL, overrides=over)
    monkeypatch.setenv(limits.MEMORY_LIMIT_ENV, "20M")
    with pytest.raises(ConfigError, match=r"csc_v0 needs about 24.9 MiB of memory \(8 UAVs .* x 161674 "
                                          r"observation floats \(env.obs_window = 201"):
        csc_env.parallel_env(SMALL, overrides=over)


CLI_SIZE_CASES = [
    pytest.param(["simulate", "--config", SMALL, "--set", "mission.design.team_sizes=[10000000,1,1,1]",
                  "--no-figures"], {},
                 "csc simulate: mission.design.team_sizes: 10000003 UAVs in one mission ([10000000, 1, 1, 1]), "
                 "more than the limit of 10000 (csc_env.config.limits.MAX_AGENTS; the mission would need about "
                 "4.77 GiB)", id="team_sizes_1e7"),  # 1600 x 112 + 10000003 x 512 = 5.12e9 B
    pytest.param(["simulate", "--set", "region.cell_dx_m=0.01", "--set", "region.cell_dy_m=0.01", "--no-figures"],
                 {"CSC_MEMORY_LIMIT": "16G"},  # 10^12 cells x 112 B = 1.12e14 B = 102 TiB
                 "csc simulate: the mission needs about 102 TiB of memory (1000000 x 1000000 cells from "
                 "region.width_m / region.cell_dx_m = 10000 / 0.01 and region.height_m / region.cell_dy_m = "
                 "10000 / 0.01, 1 shared map), more than the 16 GiB limit of CSC_MEMORY_LIMIT", id="grid_1e12"),
    pytest.param(["compare", "--config", SMALL, "--worlds", "1000", "--batch", "1000", "--policies", "gradient",
                  "--fusion", "none"], {"CSC_MEMORY_LIMIT": "1G"},
                 # 1000 x (1600 (96 + 16 x 8 + 56 x 8) + 8 x 512) = 1.079e9 B = 1.01 GiB
                 "csc compare: the run needs about 1.01 GiB of memory (40 x 40 cells from region.width_m / "
                 "region.cell_dx_m = 2000 / 50 and region.height_m / region.cell_dy_m = 2000 / 50, 8 maps, one "
                 "per UAV (fusion.mode = none, fusion.comm_range_m = None; 8 UAVs (mission.design.team_sizes = "
                 "[2, 2, 2, 2])) x 1000 worlds per batch (--batch)), more than the 1 GiB limit of "
                 "CSC_MEMORY_LIMIT", id="compare_batch"),
    pytest.param(["evaluate", "--config", SMALL, "--worlds", "1000000", "--policies", "lawnmower"],
                 {"CSC_MEMORY_LIMIT": "16G"},
                 # 10^6 x (1600 x 112 + 8 x 512) = 1.833e11 B = 171 GiB
                 "csc evaluate: the run needs about 171 GiB of memory (40 x 40 cells from region.width_m / "
                 "region.cell_dx_m = 2000 / 50 and region.height_m / region.cell_dy_m = 2000 / 50, 1 shared map "
                 "x 1000000 worlds flown at once (--worlds / --workers)), more than the 16 GiB limit of CSC_MEMORY_LIMIT",
                 id="evaluate_1e6_worlds"),
    pytest.param(["optimize", "--config", TINY, "--set", "bounds.team_size=[3, 5000]", "--no-progress"], {},
                 "csc optimize: mission.design.team_sizes: 20000 UAVs in one mission ([2, 2, 2, 2], the "
                 "optimizer's bounds.team_size x 4), more than the limit of 10000 "
                 # 4 seeds x (1600 x 112 + 20000 x 512) = 41.7e6 B = 39.7 MiB
                 "(csc_env.config.limits.MAX_AGENTS; the search would need about 39.7 MiB)", id="optimize_bounds"),
    pytest.param(["simulate", "--config", SMALL, "--gif", "--gif-every", "1", "--set", "mission.duration_s=100000",
                  "--set", "mission.dt_s=1"], {"CSC_MEMORY_LIMIT": "512M"},
                 # 100002 x 1600 x 4 (frames) + 100001 x 8 x 16 (paths) + 183296 = 653e6 B = 623 MiB
                 "csc simulate: the mission needs about 623 MiB of memory (100002 animation frames of 40 x 40 "
                 "cells from region.width_m / region.cell_dx_m = 2000 / 50 and region.height_m / "
                 "region.cell_dy_m = 2000 / 50 (--gif-every)), more than the 512 MiB limit of CSC_MEMORY_LIMIT",
                 id="simulate_gif_frames"),
]


@pytest.mark.parametrize("argv, env, message", CLI_SIZE_CASES)
def test_oversized_configs_answer_with_one_line(tmp_path, argv, env, message):
    # answers within the timeout (a size refused before any allocation), never a hang
    r = _csc(*argv, "--out", str(tmp_path / "o"), cwd=tmp_path, env={**ENV, **env}, timeout=120)
    assert r.returncode == 2, r.stderr
    assert _one_line(r.stderr) == message
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------- warnings
def test_a_warning_is_one_line_of_the_command_once(capsys):
    with command_warnings("optimize"):
        for _ in range(3):
            warnings.warn("checkpoint.pkl is damaged (empty)\nresuming from checkpoint.prev.pkl", UserWarning)
        warnings.warn_explicit("a library speaks", UserWarning, np.__file__, 1)
    err = capsys.readouterr().err
    assert err.splitlines() == [
        "csc optimize: warning: checkpoint.pkl is damaged (empty); resuming from checkpoint.prev.pkl",
        "csc optimize: warning: a library speaks (UserWarning from numpy)"]
    assert warnings.showwarning is not None and "command_warnings" not in repr(warnings.showwarning)


def test_a_warning_line_is_one_write_with_its_newline(monkeypatch, tmp_path):
    # Pool workers share the command's stderr: a line written as text then newline (print) can
    # interleave with another worker's ("...from a workercsc compare: warning: ...", seen in CI).
    from csc_env.runs import procs

    writes = []
    real_write = os.write
    monkeypatch.setattr(procs.os, "write", lambda fd, data: writes.append(data) or real_write(fd, data))
    with open(tmp_path / "err", "w") as stream:
        show = procs.warning_lines("compare", stream)
        show(UserWarning("from a worker"), UserWarning, procs.__file__, 1)
        show(UserWarning("from a worker"), UserWarning, procs.__file__, 1)  # once only
    assert writes == [b"csc compare: warning: from a worker\n"]
    assert (tmp_path / "err").read_text() == "csc compare: warning: from a worker\n"


def _warn_task(i: int) -> int:
    warnings.warn("from a worker", UserWarning)
    return i


def test_a_pool_worker_warning_is_a_line_of_the_command(monkeypatch, capfd):
    from csc_env.runs.pool import TaskPool

    monkeypatch.setenv("CSC_COMMAND", "compare")  # what csc's command_warnings sets
    with TaskPool(2) as pool:
        assert list(pool.imap(_warn_task, [1, 2, 3])) == [1, 2, 3]
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert err and set(err) == {"csc compare: warning: from a worker"}, err
