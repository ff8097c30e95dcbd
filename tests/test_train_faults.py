"""``csc train`` faults: a damaged resume, misused flags, a run folder it does not own.

Each case runs the real ``csc`` entry point (``csc_env.cli.main.main``) and asserts exit status 2,
one line on stderr naming the culprit, no traceback, and (for the resume cases) that no training
happened: the run's ``state.json`` and checkpoint are untouched. The cases call it in this process
(``csc``, :mod:`cli_in_process`): a subprocess pays for a new interpreter and torch's import,
about 3 s a case on one core, for an error found before any training. A subprocess
(``csc_process``) is used where a process is needed: the kill tests, and two of the error cases
(a damaged checkpoint, a missing run folder) to cover the console entry point.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import yaml

from cli_in_process import run_csc as csc

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           OMP_NUM_THREADS="1")


def _tiny(folder: Path, **extra) -> str:
    # one rollout = n_steps 20 x 2 copies x 8 UAVs = 320 agent-steps
    tree = {"env_config": SMALL, "env_overrides": {"mission.duration_s": 20.0}, "n_copies": 2,
            "total_timesteps": 320, "seed": 3, "checkpoint_every_steps": 320,
            "ppo": {"n_steps": 20, "batch_size": 160, "n_epochs": 1, "net_arch": [8]},
            "eval": {"every_steps": 320, "worlds": 1, "first_world_seed": 500}, **extra}
    p = folder / "tiny.yaml"
    p.write_text(yaml.safe_dump(tree))
    return str(p)


def csc_process(*argv, timeout=300):
    """``csc ARGV`` in a new process, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "csc_env.cli.main", *map(str, argv)], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=timeout)


def one_line_exit_2(r, *words):
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """One finished 320-step run (trained once for the module)."""
    from csc_train.sb3.ppo import Args, train

    base = tmp_path_factory.mktemp("train_faults")
    train(Args(config=_tiny(base), out=str(base / "run"), progress=False, log=lambda s: None))
    return base / "run"


@pytest.fixture
def run_copy(finished_run, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(finished_run, dst)
    return dst


def test_a_finished_run_is_sealed(finished_run):
    from csc_env.runs.folders import open_finished_run

    st = open_finished_run(finished_run, kind="train")
    assert st.status["state"] == "finished" and st.status["timesteps"] == 320
    assert {"config.yaml", "state.json", "evaluations.csv", "best.zip", "final.zip"} <= set(st.files)


def _rezip(path: Path, drop=(), replace=None):
    with zipfile.ZipFile(path) as z:
        items = [(n, z.read(n)) for n in z.namelist()]
    with zipfile.ZipFile(path, "w") as z:
        for n, d in items:
            if n in drop:
                continue
            z.writestr(n, (replace or {}).get(n, d))


DAMAGE = {
    "last_zip_truncated": ("checkpoints/last.zip", lambda p: p.write_bytes(p.read_bytes()[:200]),
                           "last.zip"),
    "last_zip_random": ("checkpoints/last.zip", lambda p: p.write_bytes(os.urandom(4000)), "last.zip"),
    "last_zip_empty": ("checkpoints/last.zip", lambda p: p.write_bytes(b""), "last.zip"),
    "last_zip_no_data": ("checkpoints/last.zip", lambda p: _rezip(p, drop=("data",)), "no data"),
    "last_zip_half_policy": ("checkpoints/last.zip", lambda p: _rezip(
        p, replace={"policy.pth": zipfile.ZipFile(p).read("policy.pth")[:1000]}), "last.zip"),
    "last_zip_broken_json": ("checkpoints/last.zip", lambda p: _rezip(p, replace={"data": b"{broken"}),
                             "not valid JSON"),
    "state_not_json": ("state.json", lambda p: p.write_text("{not json"), "state.json"),
    "state_a_list": ("state.json", lambda p: p.write_text("[1, 2]"), "state.json"),
    "state_missing_key": ("state.json", lambda p: p.write_text(json.dumps(
        {k: v for k, v in json.loads(p.read_text()).items() if k != "stream_seed"})), "'stream_seed'"),
    "state_bad_type": ("state.json", lambda p: p.write_text(json.dumps(
        {**json.loads(p.read_text()), "timesteps": "many"})), "'timesteps'"),
    "state_binary": ("state.json", lambda p: p.write_bytes(b"\xff\xfe\x00\x81"), "state.json"),
    "config_not_yaml": ("config.yaml", lambda p: p.write_text("train: [unclosed"), "config.yaml"),
    "config_a_list": ("config.yaml", lambda p: p.write_text("- 1\n- 2\n"), "config.yaml"),
    "config_bad_field": ("config.yaml", lambda p: p.write_text(yaml.safe_dump(
        {**yaml.safe_load(p.read_text()), "train": {**yaml.safe_load(p.read_text())["train"],
                                                    "n_copies": True}})), "n_copies"),
    "config_binary": ("config.yaml", lambda p: p.write_bytes(b"\x00\xff\xfe" * 50), "config.yaml"),
    "config_missing": ("config.yaml", lambda p: p.unlink(), "config.yaml"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damaged_resume_is_one_line_before_any_training(run_copy, case):
    name, damage, words = DAMAGE[case]
    damage(run_copy / name)
    state_before = (run_copy / "state.json").read_bytes() if (run_copy / "state.json").exists() else None
    run = csc_process if case == "last_zip_truncated" else csc
    r = run("train", "--resume", run_copy, "--total-steps", 640, "--quiet")
    line = one_line_exit_2(r, words)
    assert line.startswith("csc train: ")
    # nothing trained: the state is as it was, no second leg's progress file
    if state_before is not None:
        assert (run_copy / "state.json").read_bytes() == state_before
    assert not (run_copy / "progress_from_320.csv").exists()


def test_resume_refuses_config_name_out_and_seed(run_copy, tmp_path):
    other = _tiny(tmp_path, seed=5)
    one_line_exit_2(csc("train", "--resume", run_copy, "--config", other), "--config", "cannot change")
    one_line_exit_2(csc("train", "--resume", run_copy, "--seed", 1), "cannot change")
    one_line_exit_2(csc("train", "--resume", run_copy, "--name", "x"), "--name")


@pytest.mark.parametrize("name", ["../escape", "/tmp/abs", "a/b", "..", ".", ""])
def test_name_must_stay_inside_runs_dir(tmp_path, name):
    r = csc("train", "--config", _tiny(tmp_path), "--name", name, "--runs-dir", tmp_path / "runs")
    one_line_exit_2(r, "--name")
    assert not (tmp_path / "escape").exists() and not (tmp_path / "runs").exists()


def test_resume_targets_that_are_not_train_runs(tmp_path):
    one_line_exit_2(csc_process("train", "--resume", tmp_path / "missing"), "no run folder")
    (tmp_path / "empty").mkdir()
    one_line_exit_2(csc("train", "--resume", tmp_path / "empty"), "no run", "state.json")
    (tmp_path / "afile").write_text("x")
    one_line_exit_2(csc("train", "--resume", tmp_path / "afile"), "no run folder")
    # another command's run folder
    from csc_env.runs.folders import RunFolder

    with RunFolder(tmp_path / "sim", kind="simulate").open(fresh=True) as run:
        (tmp_path / "sim" / "metrics.json").write_text("{}")
        run.finish(["metrics.json"])
    one_line_exit_2(csc("train", "--resume", tmp_path / "sim"), "csc simulate run")


def test_a_new_run_refuses_a_folder_holding_a_run(run_copy, tmp_path):
    one_line_exit_2(csc("train", "--config", _tiny(tmp_path), "--out", run_copy), "already holds a run")
    # a folder holding another command's results, or only a stray tb/ of an older run
    (tmp_path / "old" / "tb").mkdir(parents=True)
    one_line_exit_2(csc("train", "--config", _tiny(tmp_path), "--out", tmp_path / "old"), "tb")


def test_train_config_fields_are_strict(tmp_path):
    from csc_env.config import ConfigError
    from csc_train.config import load_train_config

    for key, value, needle in [("n_copies", True, "must be an integer, not a boolean"),
                               ("ppo.n_steps", 2.5, "must be an integer"),
                               ("ppo.gamma", float("nan"), "must be a finite number"),
                               ("ppo.normalize_advantage", 1, "must be true or false"),
                               ("deterministic_torch", "yes", "must be true or false"),
                               ("ppo.net_arch", [16, True], "must be an integer, not a boolean"),
                               ("ppo.learning_rate", float("inf"), "must be a finite number"),
                               ("ppo.n_steps.x", 1, "'n_steps' is a value, not a section")]:
        with pytest.raises(ConfigError, match=needle.replace("(", r"\(")):
            load_train_config(_tiny(tmp_path), overrides={key: value})


def test_resume_of_a_finished_run_extends_it_and_reseals(run_copy):
    from csc_env.runs.folders import open_finished_run

    r = csc("train", "--resume", run_copy, "--total-steps", 640, "--quiet")
    assert r.returncode == 0, r.stderr
    st = open_finished_run(run_copy, kind="train")
    assert st.status["timesteps"] == 640 and json.loads((run_copy / "state.json").read_text())["timesteps"] == 640


def test_resume_asking_fewer_steps_than_done_seals_the_run_as_it_is(run_copy):
    """A kill late in a run, then --resume --total-steps below what it did: no training, no
    traceback (the final evaluation's callback had never been set up)."""
    from csc_env.runs.folders import open_finished_run

    r = csc("train", "--resume", run_copy, "--total-steps", 640, "--quiet")  # 640 done now
    assert r.returncode == 0, r.stderr
    # as a kill leaves a run evaluated every other rollout: its last checkpoint is past its last
    # evaluation, so the sealing evaluates the model once more
    state = json.loads((run_copy / "state.json").read_text())
    state["evaluations"] = [e for e in state["evaluations"] if e["timesteps"] < 640]
    (run_copy / "state.json").write_text(json.dumps(state))
    r = csc("train", "--resume", run_copy, "--total-steps", 320)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "note: the run has done 640 agent-steps, at least the 320 asked: no more training" in r.stdout + r.stderr
    st = open_finished_run(run_copy, kind="train")
    assert st.status["timesteps"] == 640 and json.loads((run_copy / "state.json").read_text())["timesteps"] == 640
    assert (run_copy / "final.zip").is_file()
    assert [e["timesteps"] for e in json.loads((run_copy / "state.json").read_text())["evaluations"]][-1] == 640


def test_ppo_checkpoint_of_an_unfinished_run_is_refused(run_copy):
    from csc_env.runs.folders import RunFolder

    run = RunFolder(run_copy, kind="train").acquire()
    run.begin_resume(extra_finals=("final.zip",), keep=("config.yaml", "state.json", "best.zip"))
    run.release()  # as after kill -9 of a resumed leg: status running, nobody holds the lock
    r = csc("simulate", "--config", SMALL, "--policy", f"ppo:{run_copy / 'best.zip'}",
            "--out", run_copy.parent / "s", "--no-figures", "--quiet")
    one_line_exit_2(r, "killed while running")
    assert not (run_copy / "final.zip").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_killed_training_is_marked_and_leaves_no_temporary(tmp_path, sig):
    cfg = _tiny(tmp_path, total_timesteps=3_200_000, checkpoint_every_steps=320)
    # Ctrl-C as at a terminal in the child: a test runner started in the background ignores
    # SIGINT, and its children would inherit that
    p = subprocess.Popen([sys.executable, "-m", "csc_env.cli.main", "train", "--config", cfg, "--out",
                          tmp_path / "run", "--quiet"], cwd=ROOT, env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 240
    while time.time() < deadline and not (tmp_path / "run" / "checkpoints" / "last.zip").exists():
        assert p.poll() is None, p.stderr.read()
        time.sleep(0.2)
    assert (tmp_path / "run" / "checkpoints" / "last.zip").exists()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert "Traceback" not in err, err
    from csc_env.runs.folders import read_status

    st = read_status(tmp_path / "run")
    if sig == signal.SIGKILL:
        assert st["state"] == "running"  # readers see it as killed: nobody holds the lock
        from csc_env.config import ConfigError
        from csc_env.runs.folders import open_finished_run

        with pytest.raises(ConfigError, match="killed while running"):
            open_finished_run(tmp_path / "run")
    else:
        assert p.returncode == 130, err
        assert st["state"] == "interrupted", st
    # resumable afterwards, and the new owner removes any temporary a kill left
    r = csc("train", "--resume", tmp_path / "run", "--total-steps", 640, "--quiet")
    assert r.returncode == 0, r.stderr
    assert not list((tmp_path / "run").rglob(".*.tmp"))
