"""Robust segregation (csc_env.optimize.replication): aggregates, the race, adaptive NSGA-II runs.

The race is tested on hand-made per-world results whose decisions are worked out by hand; the
runs on the tiny budget (configs/tiny_nsga2.yaml, 40 x 40 cells) against missions flown one
world at a time, across executors and worker counts, and through an interrupted run resumed.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from csc_env.config import ConfigError, load_config
from csc_env.optimize.replication import RaceParams, aggregate, feasibility, replication_plan, within_budget

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny_nsga2.yaml"
NAMES = ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4", "psi0_deg", "v_m_s")
# the tiny budget with adaptive replication: 2 worlds to start, up to 8, 2 at a time, with the
# shipped rule's world and constraint corrections (so the runs below, across executors and
# through a resume, are those of configs/robust_nsga2.yaml's rule)
ADAPTIVE = {"optimizer.replication": "adaptive", "optimizer.seeds_per_individual": 8,
            "optimizer.initial_worlds": 2, "optimizer.worlds_step": 2, "optimizer.reeval_seeds": 3,
            "optimizer.world_correction": True, "optimizer.constraint_correction": True}
QUIET = dict(progress=False, log=lambda s: None)


# ---------------------------------------------------------------------------- aggregates
def test_aggregate_mean_quantile_mean_minus_se_and_share():
    f2 = np.array([0.5, 0.3, 0.7, 0.6, 0.4])
    g = np.array([[-0.1, -0.2], [0.2, -0.2], [-0.3, -0.2], [-0.05, -0.2], [0.1, -0.2]])
    val, G = aggregate(f2, g)
    assert val == pytest.approx(0.5) and G == pytest.approx([-0.03, -0.2])
    # inverted cdf: q = 0.2 of 5 worlds is the ceil(1)-th smallest (0.3), q = 0.3 the 2nd (0.4)
    assert aggregate(f2, g, objective="quantile", quantile=0.2)[0] == 0.3
    assert aggregate(f2, g, objective="quantile", quantile=0.3)[0] == 0.4
    # sd = sqrt((0 + .04 + .04 + .01 + .01) / 4) = 0.158114, se = sd / sqrt(5) = 0.0707107
    assert aggregate(f2, g, objective="mean_minus_se", k=1.0)[0] == pytest.approx(0.5 - 0.0707107, abs=1e-7)
    assert aggregate(f2, g, objective="mean_minus_se", k=0.0)[0] == pytest.approx(0.5)
    # g1 met (<= 0) on 3 of 5 worlds: a share of 0.6 holds (3rd smallest -0.05), 0.8 does not (4th, 0.1)
    assert aggregate(f2, g, constraint="share", share=0.6)[1] == pytest.approx([-0.05, -0.2])
    assert aggregate(f2, g, constraint="share", share=0.8)[1] == pytest.approx([0.1, -0.2])
    assert aggregate(f2[:1], g[:1], objective="mean_minus_se")[0] == 0.5  # one world: no sd


# ---------------------------------------------------------------------------- the race
P = RaceParams(cap=10, step=2, z=2.0, sd_floor=0.01)
OK = -0.5  # a constraint met by far on every world


def _arrays(rows, cap=10, g_rows=None):
    """(f2, g, n) of designs given as lists of per-world f2 (g: met by far unless given)."""
    D = len(rows)
    f2 = np.full((D, cap), np.nan)
    g = np.full((D, cap, 2), np.nan)
    n = np.array([len(r) for r in rows])
    for i, r in enumerate(rows):
        f2[i, :len(r)] = r
        g[i, :len(r)] = OK if g_rows is None or g_rows[i] is None else np.asarray(g_rows[i])
    return f2, g, n


def test_clearly_dominated_design_stops_close_rivals_get_more_worlds():
    # A (10 agents) beats B (12) by 0.20 +- 0.01 / sqrt(3) world by world: B stops.
    # A and C (12 agents) differ by (0, -0.01, +0.01) per world: mean 0, undecided: both get 2.
    f1 = np.array([10, 12, 12])
    f2, g, n = _arrays([[0.60, 0.62, 0.61], [0.40, 0.41, 0.42], [0.60, 0.63, 0.60]])
    det = {}
    add = replication_plan(f1, f2, g, n, P, details=det)
    assert add.tolist() == [2, 0, 2]
    assert det["dominated"].tolist() == [False, True, False]
    assert det["beats"][0, 1] and det["undecided"][0, 2] and not det["undecided"][0, 1]


def test_undecided_pair_tops_up_the_one_with_fewer_worlds_and_stops_at_the_cap():
    f1 = np.array([10, 12])
    f2, g, n = _arrays([[0.60, 0.62, 0.61, 0.60, 0.62], [0.60, 0.63, 0.60]])
    assert replication_plan(f1, f2, g, n, P).tolist() == [0, 2]
    f2, g, n = _arrays([[0.60, 0.62, 0.61], [0.60, 0.63, 0.60]], cap=3)
    assert replication_plan(f1, f2, g, n, RaceParams(cap=3)).tolist() == [0, 0]
    f2, g, n = _arrays([[0.6] * 9, [0.6] * 8 + [0.61]])  # 9 and 9 worlds: the step is cut at the cap
    f2[1, 8] = 0.59
    assert replication_plan(f1, f2, g, n, P).tolist() == [1, 1]


def test_a_pair_becomes_clear_as_its_common_worlds_grow():
    # d = f2_A - f2_B = 0.03, 0.005, 0.03, 0.005, ... world by world. m = 2: mean 0.0175,
    # sd 0.01768, se 0.0125, 0.0175 - 2 se < 0: undecided. m = 3: mean 0.02167, sd 0.01443,
    # se 0.00833, 0.02167 - 2 se = 0.005 > 0: A clearly beats B; from then on se only shrinks.
    base = np.array([0.50, 0.52, 0.49, 0.55, 0.51, 0.53, 0.50, 0.54])
    d = np.array([0.03, 0.005] * 4)
    f1 = np.array([10, 12])
    for m in range(2, 9):
        f2, g, n = _arrays([list(base[:m] + d[:m]), list(base[:m])])
        assert replication_plan(f1, f2, g, n, P).tolist() == ([2, 2] if m == 2 else [0, 0]), m


def test_identical_missions_are_a_tie_and_more_agents_with_the_same_record_is_dominated():
    rec = [0.55, 0.60, 0.52]
    f2, g, n = _arrays([rec, rec])
    assert replication_plan(np.array([10, 10]), f2, g, n, P).tolist() == [0, 0]
    det = {}
    assert replication_plan(np.array([10, 11]), f2, g, n, P, details=det).tolist() == [0, 0]
    assert det["dominated"].tolist() == [False, True]
    # same agents, same missions on the 3 common worlds, but one holds 5 worlds: it is judged on
    # a different mean, so the twin with 3 catches up
    f2, g, n = _arrays([rec + [0.7, 0.7], rec])
    assert replication_plan(np.array([10, 10]), f2, g, n, P).tolist() == [0, 2]


def test_feasibility_in_doubt_gets_worlds_a_clearly_infeasible_design_stops_and_dominates_nobody():
    # B: g2 = +0.3 on every world (clearly infeasible): it stops, and although its f2 is far
    # above C's it does not dominate C. C: g1 = -0.01 +- 0.05 (in doubt): C gets worlds.
    f1 = np.array([10, 12])
    g_b = [[OK, 0.3]] * 3
    g_c = [[-0.06, OK], [0.04, OK], [-0.01, OK]]
    f2, g, n = _arrays([[0.9, 0.9, 0.9], [0.5, 0.5, 0.5]], g_rows=[g_b, g_c])
    ok, bad = feasibility(g, n, P)
    assert ok.tolist() == [False, False] and bad.tolist() == [True, False]
    det = {}
    assert replication_plan(f1, f2, g, n, P, details=det).tolist() == [0, 2]
    assert not det["dominated"][1]


def test_share_constraints_decide_on_the_smoothed_share():
    # g met on 3 of 3 worlds, share 0.5: smoothed share (3+1)/(3+2) = 0.8, se = sqrt(.8 * .2 / 3)
    # = 0.231; 1 - 2 * 0.231 = 0.538 >= 0.5: clearly feasible. Share 0.8: 0.538 < 0.8, in doubt.
    g = np.full((1, 10, 2), np.nan)
    g[0, :3] = -0.1
    n = np.array([3])
    for share, ok_want in ((0.5, True), (0.8, False)):
        ok, bad = feasibility(g, n, RaceParams(cap=10, constraint="share", constraint_share=share))
        assert ok.tolist() == [ok_want] and bad.tolist() == [False]


def test_rivals_only_with_fewer_or_equal_agents():
    # B has more agents and a clearly higher f2: B is not dominated, A is not dominated by B
    # (B cannot dominate a design with fewer agents): nobody races
    f2, g, n = _arrays([[0.50, 0.51, 0.52], [0.70, 0.71, 0.72]])
    det = {}
    assert replication_plan(np.array([10, 12]), f2, g, n, P, details=det).tolist() == [0, 0]
    assert det["dominated"].tolist() == [False, False]


def test_budget_serves_the_fewest_worlds_first():
    add = np.array([2, 2, 0, 2, 1])
    n = np.array([6, 2, 2, 2, 9])
    # 5 worlds: designs 1 and 3 (2 worlds each) in full, then design 0 (6) gets the last one
    assert within_budget(add, n, 5).tolist() == [1, 2, 0, 2, 0]
    assert within_budget(add, n, 100).tolist() == add.tolist()
    assert within_budget(add, n, 0).tolist() == [0] * 5
    # the current front first: design 4 (9 worlds, on the front) before the others
    front = np.array([False, False, False, False, True])
    assert within_budget(add, n, 3, first=front).tolist() == [0, 2, 0, 0, 1]


def test_current_front_and_its_designs_get_worlds_up_to_the_cap():
    from csc_env.optimize.replication import current_front

    # A (10 agents, .60), B (12, .55: dominated by A), C (12, .70), D (11, .80 but infeasible)
    f1 = np.array([10, 12, 12, 11])
    f2m = np.array([0.60, 0.55, 0.70, 0.80])
    G = np.array([[-1, -1], [-1, -1], [-1, -1], [0.1, -1]])
    assert current_front(f1, f2m, G).tolist() == [True, False, True, False]
    # A and C far apart (no race between them), both on the front: A (3 worlds) gets a step,
    # C (at the cap, 10) nothing
    f2, g, n = _arrays([[0.60, 0.61, 0.59], [0.70] * 10])
    front = np.array([True, True])
    assert replication_plan(np.array([10, 12]), f2, g, n, P).tolist() == [0, 0]
    assert replication_plan(np.array([10, 12]), f2, g, n, P, front=front).tolist() == [2, 0]


def test_world_effects_by_hand():
    from csc_env.optimize.replication import world_effects

    rows = [[0.5, 0.4], [0.6, 0.5, 0.7], [0.7, 0.6, 0.8, 0.9]]
    # b_k - b_0: world 1: -0.1 (three designs), world 2: +0.1 (two), world 3: +0.2 (one);
    # centred on worlds 0..3 (mean 0.05): -0.05, -0.15, 0.05, 0.15; world 4 flown by nobody: 0
    np.testing.assert_allclose(world_effects(rows, 5), [-0.05, -0.15, 0.05, 0.15, 0.0], atol=1e-12)
    # a design flown on worlds 0, 1 only is then judged as if on all four: 0.45 + 0.1 = 0.55
    b = world_effects(rows, 5)
    assert np.mean(np.array(rows[0]) - b[:2]) == pytest.approx(0.55)


# ---------------------------------------------------------------------------- config
@pytest.mark.parametrize("overrides, words", [
    ({"optimizer.replication": "adaptive", "optimizer.initial_worlds": 3}, "initial_worlds (3) must not exceed seeds_per_individual (2)"),
    ({"optimizer.reeval_offset": 1}, "reeval_offset (1) must be >= seeds_per_individual (2)"),
    # negative: the re-evaluation worlds (reeval_seeds 4 in TINY) must end before world_seed
    ({"optimizer.reeval_offset": -3, "world_seed": 100},
     "reeval_offset (-3) must be >= seeds_per_individual (2), or at most -reeval_seeds (-4)"),
    ({"optimizer.reeval_offset": -50, "world_seed": 40},
     "optimizer.reeval_offset (-50) puts the re-evaluation worlds below 0 (world_seed 40)"),
    ({"optimizer.replication": "racing"}, "optimizer.replication"),
    ({"optimizer.initial_worlds": 0}, "optimizer.initial_worlds"),
    ({"optimizer.worlds_step": 0}, "optimizer.worlds_step"),
    ({"optimizer.race_z": 0}, "optimizer.race_z"),
    ({"optimizer.race_sd_floor": -0.1}, "optimizer.race_sd_floor"),
    ({"optimizer.objective": "median"}, "optimizer.objective"),
    ({"optimizer.objective_quantile": 1.0}, "optimizer.objective_quantile"),
    ({"optimizer.constraint_share": 0.0}, "optimizer.constraint_share"),
    ({"optimizer.constraint": "all"}, "optimizer.constraint"),
    ({"optimizer.constraint_correction": True, "optimizer.world_correction": False},
     "constraint_correction: true needs world_correction: true"),
    ({"optimizer.constraint_correction": "yes"}, "optimizer.constraint_correction"),
])
def test_bad_robust_settings_named(overrides, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        load_config(TINY, overrides=overrides)


def test_cli_names_an_inconsistent_setting(tmp_path, capsys):
    from csc_env.cli.main import main

    rc = main(["optimize", "--config", str(TINY), "--out", str(tmp_path / "o"), "--no-progress",
               "--set", "optimizer.replication=adaptive", "--set", "optimizer.initial_worlds=5"])
    assert rc == 2
    assert "initial_worlds (5) must not exceed seeds_per_individual (2)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_shipped_robust_config_is_the_papers_budget_adaptive():
    cfg = load_config(ROOT / "configs" / "robust_nsga2.yaml")
    o = cfg.optimizer
    assert (o.population, o.generations, o.crossover_prob, o.mutation_prob) == (50, 30, 0.8, 0.2)
    assert o.replication == "adaptive" and o.initial_worlds < o.seeds_per_individual
    assert o.world_correction and o.constraint_correction  # the rule of the six-seed comparison
    assert cfg.region.nx == 200  # the paper's world


def test_reeval_offset_moves_the_reevaluation_worlds():
    from csc_env.optimize.problem import reeval_seeds, search_seeds

    cfg = load_config(TINY, overrides={"optimizer.reeval_offset": 100})
    assert search_seeds(cfg) == [0, 1] and reeval_seeds(cfg) == [100, 101, 102, 103]
    # before the search worlds: a search from world 1100 judged on worlds 1000..1003
    cfg = load_config(TINY, overrides={"world_seed": 1100, "optimizer.reeval_offset": -100})
    assert search_seeds(cfg) == [1100, 1101] and reeval_seeds(cfg) == [1000, 1001, 1002, 1003]
    # the last re-evaluation world right before the first search world is allowed
    cfg = load_config(TINY, overrides={"world_seed": 10, "optimizer.reeval_offset": -4})
    assert reeval_seeds(cfg) == [6, 7, 8, 9] and search_seeds(cfg) == [10, 11]


# ---------------------------------------------------------------------------- adaptive runs
@pytest.fixture(scope="module")
def cfg():
    return load_config(TINY, overrides=ADAPTIVE)


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory, cfg):
    from csc_env.optimize.run import optimize

    out = tmp_path_factory.mktemp("adaptive")
    return out, optimize(cfg, out, executor="serial", **QUIET)


def _front(out: Path):
    pts = json.loads((out / "pareto.json").read_text())["points"]
    return (np.array([[p[n] for n in NAMES] for p in pts], float),
            np.array([[p["f1"], p["f2"], p["reeval_f2_mean"]] for p in pts], float))


def _same_run(a: Path, b: Path) -> None:
    for u, v in zip(_front(a), _front(b)):
        np.testing.assert_array_equal(u, v)
    assert (a / "evaluations.csv").read_text() == (b / "evaluations.csv").read_text()
    sa, sb = (json.loads((p / "summary.json").read_text()) for p in (a, b))
    assert sa["missions"] == sb["missions"] and sa["hypervolume"] == sb["hypervolume"]


def test_adaptive_run_records_worlds_and_missions(serial_run, cfg):
    from csc_env.optimize.run import load_checkpoint

    out, summary = serial_run
    rows = list(csv.DictReader((out / "evaluations.csv").open()))
    assert len(rows) == 24 == summary["evaluations"]
    worlds = {tuple(r[n] for n in NAMES): int(r["worlds"]) for r in rows}
    assert all(2 <= w <= 8 and w % 2 == 0 for w in worlds.values())
    assert summary["missions"] == sum(worlds.values())        # every world flown once, cached
    assert 2 * 24 <= summary["missions"] < 8 * 24
    by_worlds = {int(w): c for w, c in summary["replication"]["designs_by_worlds"].items()}
    assert by_worlds == {w: list(worlds.values()).count(w) for w in set(worlds.values())}
    problem = load_checkpoint(out)["algorithm"].problem      # the per-world results are checkpointed
    assert sorted(len(e["f2"]) for e in problem.designs.values()) == sorted(worlds.values())


def test_adaptive_objectives_are_means_over_each_designs_own_worlds(serial_run, cfg):
    """Every front point's search f2 is the mean of single missions on its first `worlds` worlds,
    less the mean world effect of those worlds (world_correction)."""
    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_env.optimize.problem import validate_design_vector
    from csc_env.optimize.replication import world_effects
    from csc_env.optimize.run import load_checkpoint

    policy = make_policy("gradient", cfg)
    problem = load_checkpoint(serial_run[0])["algorithm"].problem
    b = world_effects([e["f2"] for e in problem.designs.values()], 8)
    np.testing.assert_allclose(problem.world_effect, b, rtol=1e-12)
    pts = json.loads((serial_run[0] / "pareto.json").read_text())["points"]
    assert pts and all("worlds" in p for p in pts)
    for p in sorted(pts, key=lambda p: p["worlds"])[:2]:
        design = validate_design_vector([p[n] for n in NAMES], cfg)
        f2 = [run_missions(cfg, policy, design=design, world_seeds=[s], record_paths=False).metrics[0].f2
              for s in range(p["worlds"])]
        np.testing.assert_allclose(p["f2"], np.mean(f2) - np.mean(b[:p["worlds"]]), rtol=1e-12, atol=1e-15)


def test_world_correction_off_gives_the_plain_mean(cfg):
    from csc_env.optimize.executors import SerialExecutor
    from csc_env.optimize.problem import SegregationProblem

    c = cfg.replace(**{"optimizer.world_correction": False, "optimizer.constraint_correction": False})
    prob = SegregationProblem(c, executor=SerialExecutor(c, "gradient"))
    X = np.array([[20, 14, 1, 3, 2, 4, 33.3, 22.2], [16, 24, 2, 2, 2, 2, 10.0, 28.0]])
    out = {}
    prob._evaluate(X, out)
    for row, x in enumerate(X):
        r = SerialExecutor(c, "gradient").evaluate(x[None], [0, 1])[0]
        assert out["F"][row, 1] == -np.mean(r["f2_per_seed"])


def _hand_made_designs(prob):
    """Design A (key (1.0,), 4 agents) on 4 worlds whose g1 is 0.1 on the first two and -0.1 on the next two;
    design B ((2.0,), 6 agents) on the first two only, g1 = 0.05 on both; g2 met by far, f2 flat."""
    prob.designs = {
        (1.0,): {"x": [1.0], "f1": 4, "f2": [0.5] * 4, "g1": [0.1, 0.1, -0.1, -0.1], "g2": [-0.3] * 4,
                 "det": [0.9] * 4, "feas": [True] * 4, "records": []},
        (2.0,): {"x": [2.0], "f1": 6, "f2": [0.6] * 2, "g1": [0.05, 0.05], "g2": [-0.3] * 2,
                 "det": [0.9] * 2, "feas": [True] * 2, "records": []},
    }
    prob.update_world_effects()
    return prob.designs[(1.0,)], prob.designs[(2.0,)]


def test_constraint_correction_judges_g_net_of_the_world_effects_by_hand(cfg):
    """By hand: g1 - g1 on world 0 is (0, 0, -0.2, -0.2) for A and (0, 0) for B; per world the
    mean over the designs that flew it is (0, 0, -0.2, -0.2), centred on its mean (-0.1): world
    effects (0.1, 0.1, -0.1, -0.1) of 8. B's g1 net of them is 0.05 - 0.1 = -0.05: feasible, where
    its plain mean (0.05) is not; A's is 0 on every world."""
    from csc_env.optimize.problem import SegregationProblem

    prob = SegregationProblem(cfg)  # constraint_correction: on in ADAPTIVE
    a, b = _hand_made_designs(prob)
    np.testing.assert_allclose(prob.world_effect_g[:, 0], [0.1, 0.1, -0.1, -0.1, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(prob.world_effect_g[:, 1], 0.0, atol=1e-15)
    sb = prob.summary_of_design(b)
    assert sb["g1"] == pytest.approx(-0.05) and sb["g2"] == pytest.approx(-0.3) and sb["feasible"]
    assert prob.summary_of_design(a)["g1"] == pytest.approx(0.0, abs=1e-15)
    # off (the default): the plain means, B infeasible
    plain = SegregationProblem(cfg.replace(**{"optimizer.constraint_correction": False}))
    _, b0 = _hand_made_designs(plain)
    s0 = plain.summary_of_design(b0)
    assert s0["g1"] == pytest.approx(0.05) and not s0["feasible"]
    assert s0["f2"] == sb["f2"]  # f2 is corrected either way (world_correction)


def test_the_race_judges_feasibility_on_the_corrected_constraints(cfg, monkeypatch):
    """The race hands replication_plan the corrected per-world g: B's two worlds are then
    -0.05 each (in doubt, so it is flown on), not 0.05 (clearly infeasible: sd floor 0.03,
    0.05 - 2 x 0.03 / sqrt(2) > 0, so it would stop)."""
    import csc_env.optimize.problem as problem_mod
    from csc_env.optimize.problem import SegregationProblem

    seen = []

    def spy(f1, f2, g, n, p, front=None, details=None):
        seen.append((np.array(n), g.copy(), replication_plan(f1, f2, g, n, p, front=front)))
        return np.zeros(len(n), int)  # and fly nothing

    monkeypatch.setattr(problem_mod, "replication_plan", spy)
    for on, g_b, flown_on in ((True, -0.05, True), (False, 0.05, False)):
        c = cfg.replace(**{"optimizer.constraint_correction": on, "optimizer.race_sd_floor": 0.03,
                           "optimizer.race_budget": 0})
        prob = SegregationProblem(c)
        _hand_made_designs(prob)
        monkeypatch.setattr(problem_mod, "design_key", lambda x: (float(x[0]),))
        seen.clear()
        prob.race(np.array([[1.0], [2.0]]))
        _, g, add = seen[0]
        np.testing.assert_allclose(g[1, :2, 0], [g_b, g_b], atol=1e-15)
        assert (add[1] > 0) == flown_on


def test_constraint_corrected_run_reports_its_effects_and_judges_the_front_on_them(cfg, tmp_path):
    """A tiny adaptive run with constraint_correction: summary.json's g effects are world_effects
    of the checkpointed per-world g; every front point's g1, g2 are its per-world means less the
    mean effect of its worlds, and it is feasible on them."""
    from csc_env.optimize.replication import world_effects
    from csc_env.optimize.run import load_checkpoint, optimize

    # a small race budget leaves designs below the cap of 8 on the front, where the correction
    # is not 0 (the effects are centred on the worlds flown, so a design on all 8 has none)
    c = cfg.replace(**{"optimizer.race_budget": 4})  # constraint_correction: on in ADAPTIVE
    summary = optimize(c, tmp_path / "cc", executor="serial", **QUIET)
    problem = load_checkpoint(tmp_path / "cc")["algorithm"].problem
    rep = summary["replication"]
    assert rep["constraint_correction"] is True
    for col in ("g1", "g2"):
        b = world_effects([e[col] for e in problem.designs.values()], 8)
        np.testing.assert_allclose(rep[f"world_effects_{col}"], b, rtol=1e-12, atol=1e-15)
    eff = np.column_stack([rep["world_effects_g1"], rep["world_effects_g2"]])
    assert np.abs(eff).max() > 0  # the worlds differ: the correction is not a no-op here
    pts = json.loads((tmp_path / "cc" / "pareto.json").read_text())["points"]
    assert pts and min(p["worlds"] for p in pts) < 8

    def corrected(e, j, col):
        n = len(e[col])
        return np.mean(e[col]) - eff[:n, j].mean()

    for p in pts:
        # the designs behind the point: integer columns rounded as the search rounds them
        same = [e for e in problem.designs.values()
                if [int(round(v)) for v in e["x"][:6]] == [p[n] for n in NAMES[:6]]
                and e["x"][6:] == pytest.approx([p["psi0_deg"], p["v_m_s"]], rel=1e-12)]
        assert any(len(e["g1"]) == p["worlds"]
                   and all(p[col] == pytest.approx(corrected(e, j, col), abs=1e-12)
                           for j, col in enumerate(("g1", "g2"))) for e in same)
        assert p["g1"] <= 0 and p["g2"] <= 0


def test_summary_hypervolume_against_an_independent_computation(serial_run):
    """HV of (f1, re-evaluated mean f2) from (17, 0), computed here as a sum of rectangles."""
    out, summary = serial_run
    hv = summary["hypervolume"]
    assert hv["reference_point"] == {"f1": 17.0, "f2": 0.0}   # 4 * team_size max (4) + 1
    pts = [p for p in json.loads((out / "pareto.json").read_text())["points"] if p["reeval_feasible"]]
    # integer f1: the dominated region is, for each unit strip [a, a + 1) below 17, as high as the
    # best re-evaluated f2 of the points with f1 <= a
    exact = sum(max([p["reeval_f2_mean"] for p in pts if p["f1"] <= a] + [0.0]) for a in range(17))
    assert hv["reeval"] == pytest.approx(exact, rel=1e-12) and hv["reeval"] > 0


def test_reeval_fronts_on_the_runs_own_worlds_is_its_reevaluation_and_on_others_its_missions(serial_run, cfg):
    """benchmarks/reeval_fronts.py: on the run's own re-evaluation worlds it gives the run's
    re-evaluated means, feasibility and hypervolume; on other worlds each design's means are its
    missions flown there one world at a time, and the hypervolume is the sum of strips by hand."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from reeval_fronts import reevaluate
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    from csc_env.experiment.runner import fly
    from csc_env.optimize.problem import reeval_seeds, validate_design_vector
    from csc_env.policy import make_policy

    out, summary = serial_run
    pts = json.loads((out / "pareto.json").read_text())["points"]
    own = reevaluate(out, reeval_seeds(cfg))
    assert own["hv"] == pytest.approx(summary["hypervolume"]["reeval"], rel=1e-12)
    assert own["hv_run"] == summary["hypervolume"]["reeval"]
    assert [q["f2"] for q in own["points"]] == pytest.approx([p["reeval_f2_mean"] for p in pts], abs=1e-9)
    assert [q["feasible"] for q in own["points"]] == [p["reeval_feasible"] for p in pts]

    worlds = [700, 701, 702, 703]
    other = reevaluate(out, worlds, executor="process", workers=2)
    assert other["missions"] == len(pts) * 4
    pol = make_policy(cfg.optimizer.policy, cfg)
    for q in other["points"]:
        design = validate_design_vector(q["x"], cfg)
        rows = [fly(cfg, pol, [w], design=design)[0] for w in worlds]
        for m in ("f2", "g1", "g2"):
            assert q[m] == pytest.approx(np.mean([r[m] for r in rows]), abs=1e-12)
        assert q["feasible"] == (q["g1"] <= 0 and q["g2"] <= 0)  # the tiny config's mean constraints
    ok = [q for q in other["points"] if q["feasible"]]
    exact = sum(max([q["f2"] for q in ok if q["f1"] <= a] + [0.0]) for a in range(17))
    assert other["hv"] == pytest.approx(exact, rel=1e-12)


def test_two_processes_give_the_same_adaptive_run(serial_run, cfg, tmp_path):
    from csc_env.optimize.run import optimize

    optimize(cfg, tmp_path / "p2", executor="process", workers=2, **QUIET)
    _same_run(serial_run[0], tmp_path / "p2")


def test_interrupted_mid_generation_then_resumed_is_the_uninterrupted_run(serial_run, cfg, tmp_path, monkeypatch):
    """A run stopped in the middle of generation 2's race resumes to the same run."""
    import csc_env.optimize.run as run_mod
    from csc_env.optimize.executors import SerialExecutor

    out = tmp_path / "stopped"
    calls = {"n": 0}

    class Stopper(SerialExecutor):
        def evaluate_each(self, X, seed_lists):
            # after generation 1's checkpoint: the 1st call flies generation 2's offspring on
            # their initial worlds, the 2nd is a round of its race: stop there
            if (out / "checkpoint.json").is_file():
                calls["n"] += 1
                if calls["n"] == 2:
                    raise KeyboardInterrupt
            return super().evaluate_each(X, seed_lists)

    monkeypatch.setattr(run_mod, "make_executor", lambda kind, cfg, spec, **kw: Stopper(cfg, spec))
    with pytest.raises(KeyboardInterrupt):
        run_mod.optimize(cfg, out, executor="serial", **QUIET)
    info = json.loads((out / "checkpoint.json").read_text())
    assert info["generation"] == 1 and not (out / "summary.json").exists()
    assert calls["n"] == 2
    monkeypatch.undo()
    run_mod.optimize(None, out, executor="serial", resume=True, **QUIET)
    _same_run(serial_run[0], out)


def test_race_budget_bounds_the_missions(cfg, tmp_path):
    """race_budget 3: each generation adds at most 3 worlds to the 8 offspring's 2 each."""
    from csc_env.optimize.run import optimize

    s = optimize(cfg.replace(**{"optimizer.race_budget": 3}), tmp_path / "b", executor="serial", **QUIET)
    gens = list(csv.DictReader((tmp_path / "b" / "generations.csv").open()))
    per_gen = np.diff([0] + [int(r["missions"]) for r in gens])
    assert s["missions"] == int(gens[-1]["missions"]) and s["replication"]["race_budget"] == 3
    assert all(m <= 2 * 8 + 3 for m in per_gen), per_gen  # (a design proposed again flies nothing)


def test_fixed_mode_robust_objective_changes_what_nsga2_sees(cfg, tmp_path):
    """quantile objective + share constraints with fixed replication: F and G as aggregate() says."""
    from csc_env.optimize.executors import SerialExecutor
    from csc_env.optimize.problem import SegregationProblem

    c = load_config(TINY, overrides={"optimizer.seeds_per_individual": 4, "optimizer.objective": "quantile",
                                     "optimizer.objective_quantile": 0.25, "optimizer.constraint": "share",
                                     "optimizer.constraint_share": 0.75})
    prob = SegregationProblem(c, executor=SerialExecutor(c, "gradient"))
    x = np.array([20, 14, 1, 3, 2, 4, 33.3, 22.2])
    out = {}
    prob._evaluate(x[None], out)
    r = SerialExecutor(c, "gradient").evaluate(x[None], [0, 1, 2, 3])[0]
    assert out["F"][0, 1] == -min(r["f2_per_seed"])            # q = 0.25 of 4 worlds: the smallest
    assert out["G"][0, 0] == sorted(r["g1_per_seed"])[2]       # share 0.75 of 4: the 3rd smallest
    assert out["G"][0, 1] == sorted(r["g2_per_seed"])[2]
    assert prob.missions == 4 and prob.records[0]["f2_mean"] == pytest.approx(np.mean(r["f2_per_seed"]))


def test_paired_summary_of_seeds_by_hand():
    # benchmarks/compare_robust.py: per-seed paired differences of re-evaluated hypervolume from
    # (81, 0), and the same with each seed's fronts counted from their common start
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import compare_robust as cr

    def run(points, hv):
        return {"hv_reeval": hv, "hv_reference_point": {"f1": 81.0, "f2": 0.0},
                "front": [{"f1": f1, "reeval_f2_mean": f2, "reeval_feasible": ok}
                          for f1, f2, ok in points]}

    runs = {  # seed 1: one-world starts at 17 (an infeasible 15 ignored), fixed-10 at 19
        "one-world-s1": run([(15, 0.3, False), (17, 0.4, True), (20, 0.5, True)], 64 * .4 + 61 * .1),
        "adaptive-s1": run([(18, 0.42, True), (21, 0.55, True)], 63 * .42 + 60 * .13),
        "fixed-10-s1": run([(19, 0.45, True), (20, 0.52, True)], 62 * .45 + 61 * .07),
        "one-world-s2": run([(20, 0.5, True)], 61 * .5),
        "adaptive-s2": run([(22, 0.6, True)], 59 * .6),
        "fixed-10-s2": run([(20, 0.6, True)], 61 * .6),
    }
    for label, r in runs.items():  # from its own start: the run's hypervolume
        own = min(p["f1"] for p in r["front"] if p["reeval_feasible"])
        assert cr.common_start_hv(r, own) == pytest.approx(r["hv_reeval"], rel=1e-12), label
    # from 19: the one-world front's (17, 0.4) covers 19..20 only
    assert cr.common_start_hv(runs["one-world-s1"], 19) == pytest.approx(62 * .4 + 61 * .1)
    lines = cr.paired_summary(runs)
    rows = {ln.split(" | ")[0].strip("| "): ln.strip("| ").split(" | ") for ln in lines[3:]}
    # adaptive - fixed-10: 2.09 and -1.2 (mean 0.445, se 3.29 / 2); from the common start (19 and
    # 22): 1.67 and 0 (mean 0.835, se 0.835), ahead on one seed (a tie is not ahead)
    assert rows["adaptive - fixed-10"][1:] == ["2", "+0.445 ± 1.645", "1 of 2", "+0.835 ± 0.835", "1 of 2"]
    # fixed-10 - one-world: 0.47 and 6.1; from the common start: 1.27 and 5.9
    assert rows["fixed-10 - one-world"][1:] == ["2", "+3.285 ± 2.815", "2 of 2", "+3.585 ± 2.315", "2 of 2"]
    # adaptive - one-world: 2.56 and 4.9; from the common start: 2.94 and 5.9
    assert rows["adaptive - one-world"][1:] == ["2", "+3.730 ± 1.170", "2 of 2", "+4.420 ± 1.480", "2 of 2"]
    assert cr.paired_summary({k: v for k, v in runs.items() if k.endswith("s1")}) == []
