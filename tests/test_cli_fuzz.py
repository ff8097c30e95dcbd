"""Nothing a user types ends in a traceback: exit 0, or exit 2 with a short error naming the culprit.

* a hypothesis fuzz over ``csc`` argument lists, in process (``csc_env.cli.main.main(argv)``), with
  value pools mixing valid and bad values (the computations they start are kept tiny);
* the cases of issue 9 through a subprocess, one by one.

The cases that needed the phase-2 wiring into the rewritten CLIs (run folders and
``check_out`` in every subcommand, the ``ppo:`` loader's checks, ``csc train --name``) pass now.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cli_in_process import run_csc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
TINY = str(ROOT / "configs" / "tiny_nsga2.yaml")
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           OMP_NUM_THREADS="1")
SCRATCH = Path(tempfile.mkdtemp(prefix="csc-fuzz-"))
A_FILE = SCRATCH / "a_regular_file"
A_FILE.write_text("not a folder")
MISSING = str(SCRATCH / "no_such.yaml")

OUTS = [str(SCRATCH / "out"), str(A_FILE), str(A_FILE / "sub"), "/proc/csc_out", str(SCRATCH / ("x" * 300))]
NUMBERS = ["0", "-1", "1", "2", "nan", "inf", "x", "", "1e9", "1.5", "true"]
SETS = ["mission.g1_limit=.nan", "mission.design.n_cx=true", "bounds.speed_m_s=[40, .nan]",
        "sensor.p_detect=0.95", "nonsense", "mission.segregated=1", "region.width_m=wide",
        "optimizer.population=4", "prior.prior_path=" + str(A_FILE),
        "mission.design.team_sizes=[10000000,1,1,1]", "region.cell_dx_m=0.01", "region.cell_dy_m=0.001"]


def _flags(spec: dict) -> st.SearchStrategy:
    """A list of ``[flag, value]`` pieces drawn from ``spec`` (flag -> value pool or None)."""
    pieces = []
    for flag, pool in spec.items():
        pieces.append(st.just([flag]) if pool is None else st.sampled_from(pool).map(lambda v, f=flag: [f, v]))
    return st.lists(st.one_of(*pieces), max_size=4).map(lambda ls: [a for piece in ls for a in piece])


COMMANDS = {
    "simulate": ({"--config": [SMALL, MISSING, str(A_FILE)], "--world-seed": NUMBERS, "--policy":
                  ["gradient", "bogus", "ppo:", "ppo:" + str(A_FILE), "random"], "--fusion": ["sum", "avg"],
                  "--set": SETS, "--out": OUTS, "--gif-every": NUMBERS},
                 ["--config", SMALL, "--no-figures", "--quiet", "--set", "mission.duration_s=10"]),
    "compare": ({"--worlds": ["0", "-1", "1", "x"], "--first-world": NUMBERS, "--workers": ["0", "1", "1000"],
                 "--policies": ["gradient", "bogus", "ppo:", ""], "--batch": NUMBERS, "--set": SETS,
                 "--out": OUTS, "--fusion": ["sum", "avg", ""]},
                ["--config", SMALL, "--worlds", "1", "--no-figures", "--quiet", "--set", "mission.duration_s=10"]),
    "optimize": ({"--workers": ["0", "-2", "1", "x"], "--executor": ["serial", "thread"], "--population":
                  ["2", "4", "x"], "--generations": ["0", "1", "-1"], "--set": SETS, "--out": OUTS,
                  "--address": ["auto"], "--resume": [str(SCRATCH), str(A_FILE), MISSING]},
                 ["--config", TINY, "--executor", "serial", "--no-progress", "--generations", "1",
                  "--set", "optimizer.reeval_seeds=1", "--set", "optimizer.seeds_per_individual=1"]),
    "report": ({"--agents": NUMBERS, "--out": OUTS}, [str(SCRATCH)]),
    "evaluate": ({"--worlds": ["0", "-1", "x"], "--first-world": ["-1", "x"], "--policies":
                  ["bogus", "ppo:", ""], "--out": OUTS}, ["--config", SMALL]),
}


TRAIN_YAML = SCRATCH / "tiny_train.yaml"  # one 320-step rollout, one evaluation world
TRAIN_YAML.write_text(
    f"env_config: {SMALL}\nenv_overrides: {{mission.duration_s: 20.0}}\nn_copies: 2\n"
    "total_timesteps: 320\nseed: 3\ncheckpoint_every_steps: 320\n"
    "ppo: {n_steps: 20, batch_size: 160, n_epochs: 1, net_arch: [8]}\n"
    "eval: {every_steps: 320, worlds: 1, first_world_seed: 500}\n")
TRAIN_SETS = ["n_copies=true", "ppo.gamma=.nan", "ppo.n_steps.x=1", "nonsense=1", "seed=-1",
              "eval.worlds=0", "ppo.net_arch=[]", "adapter=x"]
COMMANDS["train"] = ({"--total-steps": ["0", "-1", "x", "", "1e9", "99999999999999999999"],
                      "--seed": ["-1", "x", "nan", "99999999999999999999", "4"],
                      "--name": ["ok", "../x", "", "/abs", "a/b", ".."],
                      "--resume": [str(SCRATCH), str(A_FILE), MISSING, "ok", ""],
                      "--set": TRAIN_SETS, "--out": OUTS, "--config": [str(TRAIN_YAML), MISSING, str(A_FILE), SMALL],
                      "--adapter": ["batched", "x"]},
                     ["--config", str(TRAIN_YAML), "--quiet", "--runs-dir", str(SCRATCH / "runs")])


def _argv(cmd: str) -> st.SearchStrategy:
    spec, base = COMMANDS[cmd]
    return _flags(spec).map(lambda extra: [cmd, *base, *extra])


def _check(argv: list[str]) -> None:
    cwd = os.getcwd()
    os.chdir(SCRATCH)  # default output folders land in the scratch folder
    try:
        rc, _, err = run_csc(*argv)
    finally:
        os.chdir(cwd)
    assert "Traceback" not in err, (argv, err)
    assert rc in (0, 2), (argv, rc, err)
    if rc == 2:
        last = err.strip().splitlines()[-1] if err.strip() else ""
        assert last.startswith(("csc ", "usage:", "  ")) or ": error:" in last, (argv, err)


FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@FUZZ
@given(argv=st.one_of(_argv("optimize"), _argv("report")))
def test_fuzz_optimize_and_report(argv):
    _check(argv)


@FUZZ
@example(argv=["simulate", "--config", SMALL, "--no-figures", "--quiet", "--out", str(A_FILE)])
@example(argv=["evaluate", "--config", SMALL, "--worlds", "0"])
@given(argv=st.one_of(_argv("simulate"), _argv("compare"), _argv("evaluate")))
def test_fuzz_simulate_compare_evaluate(argv):
    _check(argv)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@example(argv=["train", "--config", str(TRAIN_YAML), "--name", "../x", "--runs-dir", str(SCRATCH / "runs")])
@example(argv=["train", "--resume", str(A_FILE)])
@given(argv=_argv("train"))
def test_fuzz_train(argv):
    pytest.importorskip("stable_baselines3")
    _check(argv)
    assert not (SCRATCH / "x").exists() and not Path("/abs").exists()


# ---------------------------------------------------------------------------- issue 9, case by case
def _damaged_zips(folder: Path) -> dict[str, Path]:
    src = ROOT / "train" / "checkpoints" / "ppo_small.zip"
    made = {}
    with zipfile.ZipFile(src) as z:
        names = z.namelist()
        for tag, fn in {"no_data": lambda n, d: None if n == "data" else d,
                        "half_policy": lambda n, d: d[: len(d) // 2] if n == "policy.pth" else d,
                        "broken_json": lambda n, d: b"{broken" if n == "data" else d}.items():
            path = folder / f"{tag}.zip"
            with zipfile.ZipFile(path, "w") as out:
                for n in names:
                    r = fn(n, z.read(n))
                    if r is not None:
                        out.writestr(n, r)
            made[tag] = path
    return made



CASES = [
    # (id, argv with {file} {tmp} placeholders, words in the error line)
    pytest.param("simulate_out_file", ["simulate", "--config", SMALL, "--no-figures", "--quiet", "--out", "{file}"],
                 "is an existing file"),
    pytest.param("simulate_out_unwritable", ["simulate", "--config", SMALL, "--no-figures", "--quiet", "--out",
                                             "/proc/csc_out"], "/proc/csc_out"),
    pytest.param("compare_out_file", ["compare", "--config", SMALL, "--worlds", "1", "--no-figures", "--quiet",
                                      "--out", "{file}"], "is an existing file"),
    pytest.param("optimize_out_file", ["optimize", "--config", TINY, "--out", "{file}", "--no-progress"],
                 "is an existing file, not a folder"),
    pytest.param("optimize_out_unwritable", ["optimize", "--config", TINY, "--out", "/proc/csc_out", "--no-progress"],
                 "--out /proc/csc_out: cannot create the folder"),
    pytest.param("evaluate_worlds_0", ["evaluate", "--config", SMALL, "--worlds", "0", "--out", "{tmp}/e"],
                 "--worlds"),
    pytest.param("evaluate_first_world", ["evaluate", "--config", SMALL, "--first-world", "-1", "--out", "{tmp}/e"],
                 "--first-world"),
    pytest.param("evaluate_bogus", ["evaluate", "--config", SMALL, "--policies", "bogus", "--out", "{tmp}/e"],
                 "bogus"),
    pytest.param("evaluate_ppo_empty", ["evaluate", "--config", SMALL, "--policies", "ppo:", "--out", "{tmp}/e"],
                 "ppo"),
    pytest.param("simulate_ppo_no_data", ["simulate", "--config", SMALL, "--policy", "ppo:{no_data}", "--out",
                                          "{tmp}/s", "--no-figures", "--quiet"], "no_data.zip"),
    pytest.param("simulate_ppo_half_policy", ["simulate", "--config", SMALL, "--policy", "ppo:{half_policy}", "--out",
                                              "{tmp}/s", "--no-figures", "--quiet"], "half_policy.zip"),
    pytest.param("evaluate_ppo_broken_json", ["evaluate", "--config", SMALL, "--policies", "ppo:{broken_json}",
                                              "--worlds", "1", "--out", "{tmp}/e"], "broken_json.zip"),
    pytest.param("train_name_escapes", ["train", "--config", str(ROOT / "configs" / "ppo_small.yaml"), "--name",
                                        "../escape", "--runs-dir", "{tmp}/runs", "--total-steps", "1"],
                 "--name"),
    pytest.param("set_true_for_int", ["simulate", "--config", SMALL, "--set", "mission.design.n_cx=true",
                                      "--out", "{tmp}/s", "--no-figures", "--quiet"],
                 "mission.design.n_cx: must be an integer, not a boolean"),
    pytest.param("nan_bound", ["optimize", "--config", TINY, "--set", "bounds.speed_m_s=[40, .nan]",
                               "--out", "{tmp}/o", "--no-progress"], "bounds.speed_m_s.1: must be a finite number"),
    pytest.param("nan_g1", ["simulate", "--config", SMALL, "--set", "mission.g1_limit=.nan", "--out", "{tmp}/s",
                            "--no-figures", "--quiet"], "mission.g1_limit: must be a finite number"),
    pytest.param("prior_3d", ["simulate", "--config", SMALL, "--set", "prior.prior_path={prior3d}", "--out",
                              "{tmp}/s", "--no-figures", "--quiet"], "prior3d.npy): expected a 2-D"),
    pytest.param("resume_empty_checkpoint", ["optimize", "--resume", "{emptyrun}", "--no-progress"],
                 "checkpoint.pkl there"),
    # issue 20: sizes, paths too long
    pytest.param("team_sizes_1e7", ["simulate", "--set", "mission.design.team_sizes=[10000000,1,1,1]", "--out",
                                    "{tmp}/s", "--no-figures", "--quiet"],
                 "mission.design.team_sizes: 10000003 UAVs in one mission ([10000000, 1, 1, 1]), more than the "
                 "limit of 10000"),
    pytest.param("grid_1e12", ["simulate", "--set", "region.cell_dx_m=0.01", "--set", "region.cell_dy_m=0.01",
                               "--out", "{tmp}/s", "--no-figures", "--quiet"],
                 "TiB of memory (1000000 x 1000000 cells from region.width_m / region.cell_dx_m"),
    pytest.param("compare_team_sizes_1e7", ["compare", "--config", SMALL, "--set",
                                            "mission.design.team_sizes=[10000000,1,1,1]", "--out", "{tmp}/c"],
                 "more than the limit of 10000"),
    pytest.param("optimize_grid_1e12", ["optimize", "--config", TINY, "--set", "region.cell_dx_m=0.01", "--set",
                                        "region.cell_dy_m=0.01", "--out", "{tmp}/o", "--no-progress"],
                 "TiB of memory (200000 x 200000 cells"),
    pytest.param("out_too_long", ["compare", "--config", SMALL, "--worlds", "1", "--out", "{tmp}/" + "y" * 300],
                 "characters): File name too long"),
]


@pytest.mark.parametrize("case, argv, words", CASES)
def test_issue_case_is_one_line_exit_2(tmp_path, monkeypatch, case, argv, words):
    """Through the entry point in this process (``run_csc``), from ``tmp_path``; the console script
    itself is covered by ``test_the_console_script_gives_the_same_line``."""
    import numpy as np

    subs = {"file": str(A_FILE), "tmp": str(tmp_path)}
    if any("{no_data}" in a or "{half_policy}" in a or "{broken_json}" in a for a in argv):
        subs.update({k: str(v) for k, v in _damaged_zips(tmp_path).items()})
    if any("{prior3d}" in a for a in argv):
        np.save(tmp_path / "prior3d.npy", np.full((1, 40, 40), 0.5))
        subs["prior3d"] = str(tmp_path / "prior3d.npy")
    if any("{emptyrun}" in a for a in argv):
        run = tmp_path / "emptyrun"
        run.mkdir()
        (run / "config.yaml").write_text(Path(TINY).read_text().replace("base: small.yaml", f"base: {SMALL}"))
        subs["emptyrun"] = str(run)
    argv = [a.format(**subs) for a in argv]
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_csc(*argv)
    assert "Traceback" not in err, err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], err


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--config", SMALL, "--set", "mission.g1_limit=.nan", "--out", "s", "--no-figures", "--quiet"],
     "mission.g1_limit: must be a finite number"),
    (["train", "--config", str(ROOT / "configs" / "ppo_small.yaml"), "--name", "../escape", "--runs-dir", "runs",
      "--total-steps", "1"], "--name")])
def test_the_console_script_gives_the_same_line(tmp_path, argv, words):
    """Two of the cases above as a user runs them: ``csc`` in a new process, exit 2, one line."""
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", *argv], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], r.stderr
    assert not (tmp_path / "s").exists() and not (tmp_path / "escape").exists()


def test_report_says_why_it_refuses_a_killed_run(tmp_path):
    from csc_env.runs.folders import RunFolder

    run = RunFolder(tmp_path / "r", kind="optimize").open(fresh=True)
    (tmp_path / "r" / "pareto.json").write_text('{"points": []}')  # an old final left beside
    run.release()  # as after kill -9: status "running", no holder
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "report", str(tmp_path / "r")], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "the run was killed while running" in r.stderr
