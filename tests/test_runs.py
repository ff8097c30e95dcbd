"""Run folders are owned (csc_env.runs.folders): the lock with real processes, status, manifest, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from csc_env.config import ConfigError
from csc_env.runs.folders import (LOCK_FILE, MANIFEST_FILE, STATUS_FILE, RunFolder, RunLockedError, check_out_dir,
                          open_finished_run, read_status, sha256_file)

ROOT = Path(__file__).resolve().parents[1]

HOLDER = textwrap.dedent("""
    import sys, time
    from csc_env.runs.folders import RunFolder
    run = RunFolder(sys.argv[1], kind="test", command="holder --out X")
    run.open(fresh=True)
    print("locked", flush=True)
    sys.stdin.read()          # hold the folder until the test closes our stdin (or kills us)
    run.finish([])
    run.release()
    print("released", flush=True)
""")


def _holder(folder: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert p.stdout.readline().strip() == "locked", p.stderr.read()
    return p


def test_second_run_fails_at_once_naming_the_holder(tmp_path):
    folder = tmp_path / "run"
    p = _holder(folder)
    try:
        rec = json.loads((folder / LOCK_FILE).read_text())
        assert rec["pid"] == p.pid and rec["command"] == "holder --out X" and rec["started_at"]
        with pytest.raises(RunLockedError) as err:
            RunFolder(folder, kind="test").open(fresh=True)
        msg = str(err.value)
        assert "\n" not in msg
        assert f"PID {p.pid}" in msg and f"started {rec['started_at']}" in msg and "holder --out X" in msg
        # a reader is told the run is in progress, by whom
        with pytest.raises(ConfigError, match=rf"run still in progress \(PID {p.pid}"):
            open_finished_run(folder)
        assert read_status(folder)["state"] == "running"  # the refused run wrote nothing
    finally:
        p.communicate("", timeout=30)
    assert p.returncode == 0
    # released: the next run takes the folder (a finished run: reuse was asked for)
    RunFolder(folder, kind="test").open(fresh=True, reuse=True).release()


def test_kill_9_leaves_no_stale_lock_and_readers_see_a_killed_run(tmp_path):
    folder = tmp_path / "run"
    p = _holder(folder)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert read_status(folder)["state"] == "running"  # what the dead process last wrote
    with pytest.raises(ConfigError, match="the run was killed while running"):
        open_finished_run(folder)
    run = RunFolder(folder, kind="test").acquire()  # the kernel released the lock
    assert json.loads((folder / LOCK_FILE).read_text())["pid"] == os.getpid()
    run.release()


def test_two_processes_racing_for_one_folder_only_one_wins(tmp_path):
    folder = tmp_path / "race"
    script = textwrap.dedent("""
        import sys, time
        from csc_env.runs.folders import RunFolder, RunLockedError
        time.sleep(max(0.0, float(sys.argv[2]) - time.time()))
        try:
            RunFolder(sys.argv[1]).open(fresh=True)
        except RunLockedError as exc:
            print("refused", exc, flush=True); sys.exit(2)
        print("won", flush=True); time.sleep(2)
    """)
    start = time.time() + 1.0
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, "-c", script, str(folder), str(start)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=60) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    assert sum(o.startswith("won") for o, _ in outs) == 1


def test_status_manifest_and_reader(tmp_path):
    folder = tmp_path / "r"
    with RunFolder(folder, kind="optimize").open(fresh=True) as run:
        assert read_status(folder)["state"] == "running"
        (folder / "a.csv").write_text("x\n1\n")
        (folder / "b.json").write_text("{}")
        run.finish(["a.csv", "b.json"], generations=3)
    st = read_status(folder)
    assert st["state"] == "finished" and st["generations"] == 3 and st["kind"] == "optimize"
    assert st["ended_at"] >= st["started_at"]
    man = json.loads((folder / MANIFEST_FILE).read_text())
    assert man["files"]["a.csv"] == {"bytes": 4, "sha256": sha256_file(folder / "a.csv")}
    run = open_finished_run(folder, kind="optimize", needs=["a.csv"])
    assert set(run.files) == {"a.csv", "b.json"} and run.file("a.csv") == folder / "a.csv"
    with pytest.raises(ConfigError, match="a 'optimize' run, not a 'train' run"):
        open_finished_run(folder, kind="train")
    with pytest.raises(ConfigError, match="pareto.json is not among the run's final files"):
        open_finished_run(folder, needs=["pareto.json"])
    (folder / "a.csv").write_text("x\n2\n")  # same size, other content
    with pytest.raises(ConfigError, match="stale run: a.csv changed after the run finished"):
        open_finished_run(folder)
    (folder / "a.csv").unlink()
    with pytest.raises(ConfigError, match="stale run: final file a.csv is missing"):
        open_finished_run(folder)


@pytest.mark.parametrize("exc, state", [(RuntimeError("boom\nsecond line"), "failed"),
                                        (KeyboardInterrupt(), "interrupted")])
def test_failed_and_interrupted_runs_are_refused(tmp_path, exc, state):
    folder = tmp_path / "r"
    with pytest.raises(type(exc)):
        with RunFolder(folder).open(fresh=True):
            raise exc
    st = read_status(folder)
    assert st["state"] == state
    with pytest.raises(ConfigError, match=rf"the run {state}.*its results are incomplete") as err:
        open_finished_run(folder)
    assert "\n" not in str(err.value)
    if state == "failed":
        assert "RuntimeError: boom" in str(err.value)


def test_begin_resume_removes_the_previous_finals_before_any_work(tmp_path):
    folder = tmp_path / "r"
    with RunFolder(folder).open(fresh=True) as run:
        for name in ("config.yaml", "pareto.csv", "summary.json"):
            (folder / name).write_text(name)
        run.finish(["config.yaml", "pareto.csv", "summary.json"])
    (folder / "old_plot.png").write_text("legacy final, not in the manifest")
    run = RunFolder(folder).open(fresh=False)  # begin_resume without keep: every final goes
    run.release()
    assert not (folder / "pareto.csv").exists() and not (folder / MANIFEST_FILE).exists()
    assert (folder / "old_plot.png").exists()  # not named: not ours to delete
    with pytest.raises(ConfigError, match="killed while running"):
        open_finished_run(folder)
    # with keep (the run's config) and extra_finals (a legacy final without a manifest entry)
    folder2 = tmp_path / "r2"
    with RunFolder(folder2).open(fresh=True) as run:
        for name in ("config.yaml", "pareto.csv"):
            (folder2 / name).write_text(name)
        run.finish(["config.yaml", "pareto.csv"])
    (folder2 / "pareto_front.png").write_text("png")
    with RunFolder(folder2).acquire() as run:
        gone = run.begin_resume(extra_finals=["pareto_front.png"], keep=["config.yaml"])
        assert sorted(gone) == ["pareto.csv", "pareto_front.png"]
        assert (folder2 / "config.yaml").read_text() == "config.yaml"
        assert read_status(folder2)["state"] == "running"


def test_fresh_run_refuses_an_old_run_unless_reuse_then_the_stale_files_go(tmp_path):
    folder = tmp_path / "r"
    with RunFolder(folder, outputs=("*.csv", "fig_*.png")).open(fresh=True) as run:
        (folder / "metrics.csv").write_text("1")
        (folder / "fig_map.png").write_text("png")
        (folder / "notes.txt").write_text("the user's own file")
        run.finish(["metrics.csv"])
    with pytest.raises(ConfigError, match=r"already holds a finished run \(fig_map.png, manifest.json, "
                                          r"metrics.csv, status.json\)"):
        RunFolder(folder, outputs=("*.csv", "fig_*.png")).open(fresh=True)
    assert (folder / "metrics.csv").exists()  # refused: nothing touched
    run = RunFolder(folder, outputs=("*.csv", "fig_*.png")).open(fresh=True, reuse=True)
    assert not (folder / "metrics.csv").exists() and not (folder / "fig_map.png").exists()
    assert not (folder / MANIFEST_FILE).exists() and (folder / "notes.txt").exists()
    assert read_status(folder)["state"] == "running"
    run.release()


def test_a_folder_from_an_older_run_without_status_is_refused_and_cleared_on_reuse(tmp_path):
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "metrics.json").write_text("{}")
    (folder / "uncertainty.csv").write_text("1")
    with pytest.raises(ConfigError, match=r"already holds another run's files \(metrics.json, uncertainty.csv\)"):
        RunFolder(folder, outputs=("*.json", "*.csv")).open(fresh=True)
    with pytest.raises(ConfigError, match="no status.json"):
        open_finished_run(folder)
    RunFolder(folder, outputs=("*.json", "*.csv")).open(fresh=True, reuse=True).release()
    assert sorted(p.name for p in folder.iterdir()) == [LOCK_FILE, STATUS_FILE]


def test_a_refused_start_leaves_no_folder_behind(tmp_path):
    folder = tmp_path / "new"
    with pytest.raises(ConfigError, match="bad flag"):
        with RunFolder(folder).acquire():
            raise ConfigError("bad flag")  # checked after the lock, before the run started
    assert not folder.exists()
    existing = tmp_path / "kept"
    existing.mkdir()
    with pytest.raises(ConfigError):
        with RunFolder(existing).acquire():
            raise ConfigError("bad flag")
    assert existing.is_dir() and not (existing / STATUS_FILE).exists()


def test_stale_temporaries_are_removed_when_the_folder_is_taken(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / ".checkpoint.pkl.ab12cd.tmp").write_bytes(b"half")
    (folder / ".hidden_but_not_tmp").write_text("x")
    RunFolder(folder).acquire().release()
    assert sorted(p.name for p in folder.iterdir()) == [".hidden_but_not_tmp", LOCK_FILE]


def test_check_out_dir(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(ConfigError, match=r"--out .*a_file: is an existing file, not a folder"):
        check_out_dir(f)
    with pytest.raises(ConfigError, match=r"--out .*a_file/sub: .*a_file is a file, not a folder"):
        check_out_dir(f / "sub")
    with pytest.raises(ConfigError, match=r"--out /proc/csc_out: cannot create the folder"):
        check_out_dir("/proc/csc_out")
    assert check_out_dir(tmp_path / "x" / "y").is_dir()
    assert list((tmp_path / "x" / "y").iterdir()) == []  # the write probe is gone
    assert not check_out_dir(tmp_path / "z", create=False).exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_check_out_dir_unwritable(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match="folder is not writable"):
            check_out_dir(ro)
    finally:
        ro.chmod(0o700)


def test_read_only_filesystem_is_not_writable():
    # /sys is mounted read-only in most containers and on every Linux for an existing folder
    if not Path("/sys/kernel").is_dir():
        pytest.skip("no /sys")
    with pytest.raises(ConfigError, match=r"--out /sys/kernel(/csc)?: (folder is not writable|cannot create)"):
        check_out_dir("/sys/kernel")


# ---------------------------------------------------------------------------- results commands own their --out
def _csc_run(*argv, cwd):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "csc_env.cli.main", *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_simulate_no_figures_into_an_old_folder_leaves_only_the_new_results(tmp_path):
    small = Path(__file__).resolve().parents[1] / "configs" / "small.yaml"
    out = tmp_path / "sim"
    fly = ["simulate", "--config", small, "--quiet", "--set", "mission.duration_s=10", "--out", out]
    r = _csc_run(*fly, "--world-seed", 1, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert {"paths.png", "uncertainty.png", "uncertainty.csv", "metrics.json"} <= {p.name for p in out.iterdir()}
    (out / "notes.txt").write_text("mine")  # not a result file: left alone
    r = _csc_run(*fly, "--world-seed", 2, "--no-figures", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["lock.json", "manifest.json", "metrics.json",
                                                    "notes.txt", "status.json"]
    assert json.loads((out / "metrics.json").read_text())["world_seed"] == 2
    run = open_finished_run(out, kind="simulate")
    assert set(run.files) == {"metrics.json"}


def test_simulate_into_a_folder_from_before_run_folders_clears_its_figures(tmp_path):
    small = Path(__file__).resolve().parents[1] / "configs" / "small.yaml"
    out = tmp_path / "old"
    out.mkdir()
    for name in ("paths.png", "uncertainty.png", "uncertainty.csv", "metrics.json", "mission.gif"):
        (out / name).write_text("old world")
    r = _csc_run("simulate", "--config", small, "--quiet", "--no-figures", "--set", "mission.duration_s=10",
                 "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert not any((out / n).exists() for n in ("paths.png", "uncertainty.png", "uncertainty.csv", "mission.gif"))
    assert json.loads((out / "metrics.json").read_text())["policy"] == "gradient"


def test_a_results_command_refuses_another_kind_of_run_folder(tmp_path):
    small = Path(__file__).resolve().parents[1] / "configs" / "small.yaml"
    with RunFolder(tmp_path / "opt", kind="optimize").open(fresh=True) as run:
        (tmp_path / "opt" / "pareto.json").write_text("{}")
        run.finish(["pareto.json"])
    before = sorted(p.name for p in (tmp_path / "opt").iterdir())
    for cmd in (["simulate", "--no-figures"], ["compare", "--worlds", "1", "--no-figures"],
                ["evaluate", "--worlds", "1", "--policies", "random"]):
        r = _csc_run(*cmd, "--config", small, "--quiet", "--out", tmp_path / "opt", cwd=tmp_path)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        line, = r.stderr.strip().splitlines()
        assert "holds a csc optimize run, not" in line, line
    assert sorted(p.name for p in (tmp_path / "opt").iterdir()) == before
    open_finished_run(tmp_path / "opt", kind="optimize")  # untouched: still whole
