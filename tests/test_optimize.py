"""NSGA-II mission segregation (csc_env.optimize) on a tiny budget: population 8, 3 generations."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from csc_env.config import ConfigError, load_config
from csc_env.optimize.problem import (INTEGER_COLUMNS, IntegerRepair, SegregationProblem,
                                      design_bounds, evaluate_design, reeval_seeds, search_seeds,
                                      validate_design_vector)

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny_nsga2.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(TINY)


@pytest.fixture(scope="module")
def policy(cfg):
    from csc_baselines import make_policy

    return make_policy("gradient", cfg)


def _front(out: Path):
    pts = json.loads((out / "pareto.json").read_text())["points"]
    names = ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4", "psi0_deg", "v_m_s")
    X = np.array([[p[n] for n in names] for p in pts], float)
    F = np.array([[p["f1"], p["f2"]] for p in pts], float)
    return X, F


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory, cfg):
    from csc_env.optimize.run import optimize

    out = tmp_path_factory.mktemp("serial")
    summary = optimize(cfg, out, executor="serial", progress=False, log=lambda s: None)
    return out, summary


# ---------------------------------------------------------------------------- problem definition
def test_bounds_follow_config(cfg):
    # configs/small.yaml: n_cx, n_cy in [8, 32], team sizes [1, 4], psi0 [0, 90], v [15, 30]
    xl, xu = design_bounds(cfg)
    np.testing.assert_array_equal(xl, [8, 8, 1, 1, 1, 1, 0, 15])
    np.testing.assert_array_equal(xu, [32, 32, 4, 4, 4, 4, 90, 30])


def test_repair_rounds_only_integer_columns(cfg):
    prob = SegregationProblem(cfg)
    X = np.array([[10.4, 31.6, 1.5, 2.49, 3.51, 0.7, 12.345, 17.77],
                  [7.6, 32.4, 4.4, 1.0, 2.2, 3.9, 89.99, 29.5]])
    Y = IntegerRepair()._do(prob, X)
    # 1.5 rounds half to even -> 2; 7.6 rounds to 8 (bound), 32.4 -> 32; reals untouched
    np.testing.assert_array_equal(Y[0], [10, 32, 2, 2, 4, 1, 12.345, 17.77])
    np.testing.assert_array_equal(Y[1], [8, 32, 4, 1, 2, 4, 89.99, 29.5])
    assert list(INTEGER_COLUMNS) == [0, 1, 2, 3, 4, 5]


def test_integer_values_sampled_evenly_bounds_included(cfg):
    """Rounding over [lo - 0.5, hi + 0.5) gives the bounds the same share as inner integers."""
    from pymoo.operators.sampling.rnd import FloatRandomSampling

    prob = SegregationProblem(cfg)
    X = FloatRandomSampling()._do(prob, 20_000, random_state=np.random.default_rng(0))
    Y = IntegerRepair()._do(prob, X)
    shares = np.bincount(Y[:, 2].astype(int), minlength=5)[1:] / len(Y)  # N_S1 in [1, 4]
    np.testing.assert_allclose(shares, 0.25, atol=0.015)
    assert Y[:, :6].min(axis=0).tolist() == [8, 8, 1, 1, 1, 1]
    assert Y[:, :6].max(axis=0).tolist() == [32, 32, 4, 4, 4, 4]
    np.testing.assert_array_equal(Y[:, 6:], X[:, 6:])


def test_seeds_are_common_and_disjoint(cfg):
    # world_seed 0, k = 2 search seeds, 4 re-evaluation seeds after them
    assert search_seeds(cfg) == [0, 1]
    assert reeval_seeds(cfg) == [2, 3, 4, 5]


def test_objectives_are_means_over_seeds_of_single_missions(cfg, policy):
    """F = [f1, -mean f2], G = [mean g1, mean g2], against missions flown one world at a time."""
    from csc_env.experiment.missions import run_missions
    from csc_env.optimize.executors import SerialExecutor

    x = np.array([20, 14, 1, 3, 2, 4, 33.3, 22.2])
    prob = SegregationProblem(cfg, executor=SerialExecutor(cfg, "gradient"))
    out = {}
    prob._evaluate(x[None], out)
    design = validate_design_vector(x, cfg)
    singles = [run_missions(cfg, policy, design=design, world_seeds=[s], record_paths=False).metrics[0]
               for s in (0, 1)]
    assert out["F"][0, 0] == 10
    np.testing.assert_allclose(out["F"][0, 1], -np.mean([m.f2 for m in singles]), rtol=1e-12)
    np.testing.assert_allclose(out["G"][0], [np.mean([m.g1 for m in singles]),
                                             np.mean([m.g2 for m in singles])], rtol=1e-12)
    assert len(prob.records) == 1 and prob.records[0]["N_S4"] == 4
    assert prob.records[0]["feasible"] == bool(np.all(out["G"][0] <= 0))


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("x, words", [
    ([20, 14, 0, 3, 2, 4, 30, 20], "N_S1"),             # team size 0
    ([20.5, 14, 1, 3, 2, 4, 30, 20], "n_cX"),           # split not an integer
    ([20, 14, 1, 3, 2, 9, 30, 20], "N_S4"),             # above the team-size bound 4
    ([20, 14, 1, 3, 2, 4, 30, 99], "v_m_s"),            # speed above its bound
    ([20, 14, 1, 3, 2, 4, float("nan"), 20], "psi0"),   # not finite
    ([20, 14, 1, 3, 2, 4, 30], "8 entries"),             # too short
])
def test_bad_design_vector_named(cfg, x, words):
    with pytest.raises(ConfigError, match=words):
        validate_design_vector(x, cfg)


def test_bad_row_stops_the_population_before_any_mission(cfg):
    calls = []

    class Spy:
        def evaluate(self, X, seeds):
            calls.append(len(X))
            return []

    prob = SegregationProblem(cfg, executor=Spy())
    X = np.array([[20, 14, 1, 3, 2, 4, 30, 20], [20, 14, 1, 0, 2, 4, 30, 20]], float)
    with pytest.raises(ConfigError, match="individual 1.*N_S2"):
        prob._evaluate(X, {})
    assert calls == []


@pytest.mark.parametrize("overrides, words", [
    ({"optimizer.population": 3}, "optimizer.population"),
    ({"bounds.n_cx": [30, 10]}, "n_cx: lower bound 30 is above upper bound 10"),
    ({"bounds.team_size": [0, 4]}, "team_size: lower bound must be >= 1"),
    ({"bounds.speed_m_s": [30.0, 15.0]}, "speed_m_s: lower bound"),
    ({"bounds.n_cy": [8, 40]}, r"bounds.n_cy \(8, 40\) must lie in \[1, 39\]"),
    ({"optimizer.seeds_per_individual": 0}, "optimizer.seeds_per_individual"),
])
def test_bad_optimizer_config_named(overrides, words):
    with pytest.raises(ConfigError, match=words):
        load_config(TINY, overrides=overrides)


def test_bad_policy_and_out_dir_rejected_before_missions(cfg, tmp_path, serial_run):
    from csc_env.optimize.run import optimize

    with pytest.raises(ConfigError, match="optimizer.policy"):
        optimize(cfg.replace(**{"optimizer.policy": "nonsense"}), tmp_path / "a", executor="serial",
                 progress=False, log=lambda s: None)
    assert not (tmp_path / "a").exists()
    with pytest.raises(ConfigError, match="already holds a run"):
        optimize(cfg, serial_run[0], executor="serial", progress=False, log=lambda s: None)
    with pytest.raises(ConfigError, match="no config.yaml"):
        optimize(None, tmp_path / "empty", executor="serial", resume=True, progress=False)


@pytest.mark.parametrize("extra, words", [
    (["--population", "2"], "optimizer.population"),
    (["--generations", "0"], "optimizer.generations"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--address", "auto"], "use it with --executor ray"),
    (["--set", "bounds.psi0_deg=[90, 0]"], "psi0_deg: lower bound 90"),
    (["--set", "optimizer.population"], "expected KEY=VALUE"),
])
def test_cli_reports_bad_input(tmp_path, capsys, extra, words):
    from csc_env.cli.main import main

    rc = main(["optimize", "--config", str(TINY), "--out", str(tmp_path / "o"), "--no-progress"] + extra)
    assert rc == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cli_resume_keeps_the_run_settings(serial_run, capsys):
    from csc_env.cli.main import main

    assert main(["optimize", "--resume", str(serial_run[0]), "--population", "10"]) == 2
    assert "--resume keeps the run's own settings" in capsys.readouterr().err


# ---------------------------------------------------------------------------- the run and outputs
def test_run_outputs_are_consistent(serial_run, cfg):
    out, summary = serial_run
    for name in ("config.yaml", "checkpoint.pkl", "checkpoint.json", "evaluations.csv", "generations.csv",
                 "pareto.csv", "pareto.json", "summary.json", "pareto_front.png"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "evaluations.csv").open()))
    # population 8, 3 generations of 8 offspring: 24 evaluations, 2 missions each
    assert len(rows) == 24 and summary["evaluations"] == 24 and summary["missions"] == 48
    assert [int(r["generation"]) for r in rows] == [1] * 8 + [2] * 8 + [3] * 8
    for r in rows:  # integers stay integer and inside the bounds
        assert 1 <= int(r["N_S1"]) <= 4 and 8 <= int(r["n_cX"]) <= 32
        assert int(r["f1"]) == sum(int(r[f"N_S{i}"]) for i in range(1, 5))
    X, F = _front(out)
    assert len(X) >= 1
    # every front point is feasible, non-dominated among the feasible evaluations, and was evaluated
    feas = [(int(r["f1"]), float(r["f2"])) for r in rows if r["feasible"] == "True"]
    for f1, f2 in F:
        assert not any(a <= f1 and b >= f2 - 1e-9 and (a < f1 or b > f2 + 1e-9) for a, b in feas)
        assert any(a == f1 and abs(b - f2) < 1e-9 for a, b in feas)
    assert np.all(np.diff(F[:, 0]) >= 0)
    ref = summary["reference"]
    assert ref["x"]["n_cX"] == cfg.mission.design.n_cx and ref["search"]["f1"] == cfg.n_agents
    dominated = any(f1 <= ref["search"]["f1"] and f2 >= ref["search"]["f2"] for f1, f2 in F)
    assert ref["front_reaches"] == dominated


def test_reference_point_is_flown_in_the_same_model(serial_run, cfg, policy):
    from csc_env.experiment.missions import run_missions

    ref = serial_run[1]["reference"]
    for key, seeds in (("search", [0, 1]), ("reeval", [2, 3, 4, 5])):
        f2 = [run_missions(cfg, policy, world_seeds=[s], record_paths=False).metrics[0].f2 for s in seeds]
        np.testing.assert_allclose(ref[key]["f2"], np.mean(f2), rtol=1e-12)


def test_reevaluation_matches_independent_missions(serial_run, cfg, policy):
    out, _ = serial_run
    pts = json.loads((out / "pareto.json").read_text())["points"]
    p = pts[0]
    x = [p[n] for n in ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4", "psi0_deg", "v_m_s")]
    from csc_env.experiment.missions import run_missions

    f2 = [run_missions(cfg, policy, design=validate_design_vector(x, cfg), world_seeds=[s],
                       record_paths=False).metrics[0].f2 for s in (2, 3, 4, 5)]
    np.testing.assert_allclose(p["reeval_f2_mean"], np.mean(f2), rtol=1e-12)
    np.testing.assert_allclose(p["reeval_f2_sd"], np.std(f2, ddof=1), rtol=1e-9)


def test_same_seed_same_front_other_seed_differs(serial_run, cfg, tmp_path):
    from csc_env.optimize.run import optimize

    optimize(cfg, tmp_path / "again", executor="serial", progress=False, log=lambda s: None)
    X0, F0 = _front(serial_run[0])
    X1, F1 = _front(tmp_path / "again")
    np.testing.assert_array_equal(X0, X1)
    np.testing.assert_array_equal(F0, F1)
    optimize(cfg.replace(**{"optimizer.seed": 7}), tmp_path / "other", executor="serial",
             progress=False, log=lambda s: None)
    e0 = (serial_run[0] / "evaluations.csv").read_text()
    assert (tmp_path / "other" / "evaluations.csv").read_text() != e0


def test_two_processes_give_the_same_front(serial_run, cfg, tmp_path):
    from csc_env.optimize.run import optimize

    optimize(cfg, tmp_path / "p2", executor="process", workers=2, progress=False, log=lambda s: None)
    for a, b in zip(_front(serial_run[0]), _front(tmp_path / "p2")):
        np.testing.assert_array_equal(a, b)
    assert (serial_run[0] / "evaluations.csv").read_text() == (tmp_path / "p2" / "evaluations.csv").read_text()


def test_ray_executor_gives_the_same_front(serial_run, cfg, tmp_path):
    ray = pytest.importorskip("ray")
    from csc_env.optimize.run import optimize

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        optimize(cfg, tmp_path / "ray", executor="ray", workers=2, progress=False, log=lambda s: None)
    finally:
        ray.shutdown()
    for a, b in zip(_front(serial_run[0]), _front(tmp_path / "ray")):
        np.testing.assert_array_equal(a, b)
    assert (serial_run[0] / "evaluations.csv").read_text() == (tmp_path / "ray" / "evaluations.csv").read_text()


# ---------------------------------------------------------------------------- kill and resume
def _parse_all(out: Path) -> list[str]:
    """Parse every result file in ``out``; return the names of atomic_write temporaries left."""
    import dill
    import yaml
    from PIL import Image

    temporaries = []
    for p in sorted(out.iterdir()):
        if p.name.startswith(".") and p.name.endswith(".tmp"):
            temporaries.append(p.name)  # a temporary never carries a result file's name
            continue
        if p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".csv":
            rows = list(csv.reader(p.open()))
            assert rows and all(len(r) == len(rows[0]) for r in rows), p.name
        elif p.suffix == ".pkl":
            with p.open("rb") as fh:
                dill.load(fh)
        elif p.suffix == ".yaml":
            load_config(yaml.safe_load(p.read_text()))
        elif p.suffix == ".png":
            Image.open(p).verify()
        else:
            raise AssertionError(f"unexpected file {p.name}")
    return temporaries


def test_sigkill_then_resume_gives_the_uninterrupted_front(tmp_path):
    """SIGKILL a `csc optimize` after the checkpoint of generation 1, resume, compare the front."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from csc_env.optimize.run import optimize

    # 24 worlds per individual so that a generation lasts about a second and the kill lands mid-run
    sets = ["optimizer.seeds_per_individual=24", "optimizer.reeval_seeds=2"]
    cfg = load_config(TINY, overrides={"optimizer.seeds_per_individual": 24, "optimizer.reeval_seeds": 2})
    optimize(cfg, tmp_path / "whole", executor="serial", progress=False, log=lambda s: None)

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "csc_env.cli.main", "optimize", "--config", str(TINY), "--out", str(out),
           "--executor", "serial", "--no-progress"] + [a for s in sets for a in ("--set", s)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    info = out / "checkpoint.json"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if info.is_file() and json.loads(info.read_text())["generation"] >= 1:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
    generation = json.loads(info.read_text())["generation"]
    assert 1 <= generation < 3, "the run finished before it could be killed"
    assert not (out / "summary.json").exists() and not (out / "pareto.json").exists()
    _parse_all(out)  # every result file is whole

    from csc_env.cli.main import main

    assert main(["optimize", "--resume", str(out), "--executor", "serial", "--no-progress"]) == 0
    assert _parse_all(out) == []  # and no temporaries left behind
    for a, b in zip(_front(tmp_path / "whole"), _front(out)):
        np.testing.assert_array_equal(a, b)
    assert (tmp_path / "whole" / "evaluations.csv").read_text() == (out / "evaluations.csv").read_text()
    # a finished run resumes to the same results without evaluating anything new
    assert main(["optimize", "--resume", str(out), "--executor", "serial", "--no-progress"]) == 0
    for a, b in zip(_front(tmp_path / "whole"), _front(out)):
        np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------------- csc report
def test_pick_point_by_agent_budget():
    from csc_env.optimize.report import pick_point

    pts = [{"f1": 8, "f2": 0.50}, {"f1": 9, "f2": 0.55}, {"f1": 12, "f2": 0.60}]
    assert pick_point(pts, 10)["f1"] == 9        # most agents within the budget
    assert pick_point(pts, 12)["f1"] == 12
    assert pick_point(pts, None)["f1"] == 12     # best f2
    with pytest.raises(ConfigError, match="smallest uses 8"):
        pick_point(pts, 7)
    with pytest.raises(ConfigError, match="empty"):
        pick_point([], 10)


def test_report_flies_the_point_segregated_and_not(serial_run, cfg, policy, tmp_path):
    from csc_env.cli.main import main
    from csc_env.experiment.missions import run_missions

    run, _ = serial_run
    pts = json.loads((run / "pareto.json").read_text())["points"]
    budget = pts[0]["f1"]
    assert main(["report", str(run), "--agents", str(budget), "--out", str(tmp_path / "rep")]) == 0
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert rep["point"]["f1"] == budget and rep["point"]["index"] == max(
        (p for p in pts if p["f1"] <= budget), key=lambda p: (p["f1"], p["f2"]))["index"]
    for name in ("segregated_paths.png", "not_segregated_paths.png", "report.md"):
        assert (tmp_path / "rep" / name).is_file(), name
    x = [rep["point"][n] for n in ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4", "psi0_deg", "v_m_s")]
    design = validate_design_vector(x, cfg)
    for seg, tag in ((True, "segregated"), (False, "not_segregated")):
        f2 = [run_missions(cfg, policy, design=design, segregated=seg, world_seeds=[s],
                           record_paths=False).metrics[0].f2 for s in (2, 3, 4, 5)]
        np.testing.assert_allclose(rep[tag]["over_reeval_seeds"]["f2"], np.mean(f2), rtol=1e-12)
    assert rep["segregated"]["figure_world"]["f1"] == budget
    with pytest.raises(ConfigError, match="not a finished"):
        from csc_env.optimize.report import report

        report(tmp_path, agents=3)


def test_no_feasible_design_gives_an_empty_front(cfg, tmp_path):
    """g1 = mean ratio - (-1) > 0 always: nothing is feasible, the Pareto set is empty but written."""
    from csc_env.optimize.report import report
    from csc_env.optimize.run import optimize

    summary = optimize(cfg.replace(**{"mission.g1_limit": -1.0, "optimizer.generations": 1}),
                       tmp_path, executor="serial", progress=False, log=lambda s: None)
    assert summary["front_size"] == 0 and summary["evaluations"] == 8
    assert json.loads((tmp_path / "pareto.json").read_text())["points"] == []
    assert summary["reference"]["front_reaches"] is False
    rows = list(csv.DictReader((tmp_path / "evaluations.csv").open()))
    assert all(float(r["g1"]) > 0 and r["feasible"] == "False" for r in rows)
    with pytest.raises(ConfigError, match="empty"):
        report(tmp_path)


@pytest.mark.slow
def test_paper_scale_executors_agree_and_table4_reference(tmp_path):
    """Paper region (200 x 200 cells): serial and 2 processes agree; Table 4 flown as in run_missions."""
    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_env.config.paper import TABLE4_DESIGN
    from csc_env.optimize.run import optimize

    cfg = load_config(ROOT / "configs" / "paper_nsga2.yaml",
                      overrides={"optimizer.population": 10, "optimizer.generations": 2,
                                 "optimizer.reeval_seeds": 2})
    s1 = optimize(cfg, tmp_path / "s", executor="serial", progress=False, log=lambda s: None)
    optimize(cfg, tmp_path / "p", executor="process", workers=2, progress=False, log=lambda s: None)
    for a, b in zip(_front(tmp_path / "s"), _front(tmp_path / "p")):
        np.testing.assert_array_equal(a, b)
    ref = s1["reference"]
    assert ref["label"] == "Table 4 (paper)" and ref["search"]["f1"] == 54
    m = run_missions(cfg, make_policy("gradient", cfg), design=validate_design_vector(TABLE4_DESIGN, cfg),
                     world_seeds=[0], record_paths=False).metrics[0]
    np.testing.assert_allclose(ref["search"]["f2"], m.f2, rtol=1e-12)


def test_validate_accepts_every_repaired_vector_and_round_trips(cfg):
    """Property: whatever pymoo proposes in the search space, repair + validation give the design."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    prob = SegregationProblem(cfg)
    xl, xu = prob.xl, prob.xu

    @settings(max_examples=200, deadline=None)
    @given(st.lists(st.floats(0, 1), min_size=8, max_size=8))
    def check(u):
        x = xl + np.array(u) * (xu - xl)
        y = IntegerRepair()._do(prob, x[None])[0]
        d = validate_design_vector(y, cfg)
        assert (d.n_cx, d.n_cy, *d.team_sizes) == tuple(int(v) for v in y[:6])
        assert d.psi0_deg == y[6] == x[6] and d.speed_m_s == y[7] == x[7]

    check()


def test_resume_with_more_generations_extends_the_run(cfg, tmp_path):
    """3 generations, then resumed to 5: the same as 5 generations in one go."""
    from csc_env.optimize.run import optimize

    quiet = dict(executor="serial", progress=False, log=lambda s: None)
    optimize(cfg.replace(**{"optimizer.generations": 5}), tmp_path / "five", **quiet)
    optimize(cfg, tmp_path / "ext", **quiet)
    s = optimize(None, tmp_path / "ext", resume=True, generations=5, **quiet)
    assert s["generations"] == 5 and s["evaluations"] == 40
    assert load_config(tmp_path / "ext" / "config.yaml").optimizer.generations == 5
    for a, b in zip(_front(tmp_path / "five"), _front(tmp_path / "ext")):
        np.testing.assert_array_equal(a, b)
    assert (tmp_path / "five" / "evaluations.csv").read_text() == (tmp_path / "ext" / "evaluations.csv").read_text()
    with pytest.raises(ConfigError, match="already done 5 generations"):
        optimize(None, tmp_path / "ext", resume=True, generations=4, **quiet)


def test_learned_policy_is_an_inner_controller_through_the_pool(cfg):
    """The shipped PPO checkpoint as NSGA-II's inner controller, evaluated in 2 worker processes:
    the same objectives as the same policy flying the same worlds in this process (one torch
    thread, as in the workers, so the forward passes round alike)."""
    import torch

    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_env.optimize.executors import ProcessExecutor

    spec = f"ppo:{ROOT / 'train' / 'checkpoints' / 'ppo_small.zip'}"
    X = np.array([[20, 14, 1, 3, 2, 2, 33.3, 22.2], [16, 24, 2, 2, 2, 2, 10.0, 28.0]])
    with ProcessExecutor(cfg, spec, workers=2) as ex:
        prob = SegregationProblem(cfg, executor=ex)
        out = {}
        prob._evaluate(X, out)
    learned = make_policy(spec, cfg)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for row, x in enumerate(X):
            design = validate_design_vector(x, cfg)
            res = run_missions(cfg, learned, design=design, world_seeds=search_seeds(cfg),
                               record_paths=False)
            want = [sum(design.team_sizes), -np.mean([m.f2 for m in res.metrics])]
            np.testing.assert_allclose(out["F"][row], want, rtol=1e-12)
    finally:
        torch.set_num_threads(threads)
    assert out["F"][0, 1] != out["F"][1, 1]
