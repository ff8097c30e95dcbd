"""``csc simulate`` and ``csc compare`` on the small config, checked against run_missions."""

import csv
import json

import numpy as np
import pytest

from csc_baselines import make_policy
from csc_env.experiment.runner import summarise
from csc_env.config.paper import PAPER_F2, is_table4_point
from csc_env.cli.main import main
from csc_env.config import load_config
from csc_env.experiment.missions import run_missions

SMALL = "configs/small.yaml"


def test_simulate_writes_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "sim"
    rc = main(["simulate", "--config", SMALL, "--policy", "gradient", "--world-seed", "3",
               "--out", str(out), "--gif", "--gif-every", "10", "--quiet"])
    assert rc == 0
    for name in ("metrics.json", "paths.png", "uncertainty.png", "uncertainty.csv", "mission.gif"):
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*.tmp")), "temporary files left behind"
    doc = json.loads((out / "metrics.json").read_text())
    cfg = load_config(SMALL)
    ref = run_missions(cfg, make_policy("gradient", cfg), world_seeds=[3], policy_seed=0)
    m = ref.metrics[0]
    assert doc["world_seed"] == 3 and doc["sensor_seed"] == ref.sensor_seeds[0]
    assert doc["segregated"] is True and doc["fusion"] == "consensus"
    assert doc["metrics"]["f2"] == pytest.approx(m.f2, abs=1e-12)
    assert doc["metrics"]["detected_sighting"] == m.detected_sighting
    assert doc["metrics"]["detected_belief"] == m.detected_belief
    np.testing.assert_allclose(doc["metrics"]["q"], m.q, atol=1e-12)
    assert doc["paper_f2"] is None  # the small world is not the Table 4 point
    # the uncertainty CSV holds phibar_Si(t) of every step, as in the metrics
    with open(out / "uncertainty.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s"] + [f"mean_uncertainty_S{j}" for j in range(1, 5)]
    assert len(rows) == cfg.mission.n_steps + 2
    np.testing.assert_allclose([float(x) for x in rows[-1][1:]], m.mean_uncertainty[-1], atol=1e-6)
    assert "f2" in capsys.readouterr().out


@pytest.mark.parametrize("policy", ["lawnmower", "random"])
def test_simulate_no_segregation(tmp_path, policy):
    out = tmp_path / policy
    assert main(["simulate", "--config", SMALL, "--policy", policy, "--no-segregation",
                 "--fusion", "sum", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    cfg = load_config(SMALL, overrides={"fusion.mode": "sum"})
    ref = run_missions(cfg, make_policy(policy, cfg), segregated=False, world_seeds=[0],
                       policy_seed=0)
    assert doc["segregated"] is False and len(doc["metrics"]["q"]) == 1
    assert doc["metrics"]["f2"] == pytest.approx(ref.metrics[0].f2, abs=1e-12)
    assert (out / "paths.png").exists()


def test_simulate_bad_input(tmp_path, capsys):
    assert main(["simulate", "--config", SMALL, "--policy", "zigzag", "--out",
                 str(tmp_path)]) == 2
    assert "--policy" in capsys.readouterr().err
    assert main(["simulate", "--config", SMALL, "--set", "uav.altitude_m=-5", "--out",
                 str(tmp_path)]) == 2
    assert "uav.altitude_m" in capsys.readouterr().err
    assert main(["simulate", "--config", SMALL, "--set", "nonsense", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "--config", "no/such.yaml", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "--config", SMALL, "--world-seed", "-1", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "--config", SMALL, "--gif", "--gif-every", "0", "--out",
                 str(tmp_path)]) == 2
    assert "--gif-every" in capsys.readouterr().err
    assert not (tmp_path / "metrics.json").exists()


def _read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_compare_tables_agree_with_run_missions(tmp_path):
    out = tmp_path / "cmp"
    rc = main(["compare", "--config", SMALL, "--worlds", "3", "--policies", "gradient,random",
               "--fusion", "consensus,sum", "--batch", "2", "--out", str(out), "--quiet"])
    assert rc == 0
    for name in ("compare.csv", "compare.md", "compare.json", "per_world.csv", "ratios.csv",
                 "compare.png"):
        assert (out / name).stat().st_size > 0, name
    per = _read_csv(out / "per_world.csv")
    assert len(per) == 2 * 2 * 2 * 3  # policies x fusion x segregation x worlds
    summ = _read_csv(out / "compare.csv")
    assert len(summ) == 8
    for fusion in ("consensus", "sum"):
        cfg = load_config(SMALL, overrides={"fusion.mode": fusion})
        for seg in (True, False):
            ref = run_missions(cfg, make_policy("random", cfg), segregated=seg,
                               world_seeds=[0, 1, 2], policy_seed=0, record_paths=False)
            f2 = [m.f2 for m in ref.metrics]
            got = [float(r["f2"]) for r in per if r["policy"] == "random"
                   and r["fusion"] == fusion and r["segregated"] == str(seg)]
            np.testing.assert_allclose(got, f2, atol=1e-12)
            row = [r for r in summ if r["policy"] == "random" and r["fusion"] == fusion
                   and r["segregated"] == str(seg)][0]
            assert float(row["f2_mean"]) == pytest.approx(np.mean(f2), abs=1e-12)
            assert float(row["f2_sd"]) == pytest.approx(np.std(f2, ddof=1), abs=1e-12)
            assert float(row["f2_min"]) == pytest.approx(min(f2), abs=1e-12)
            assert float(row["f2_max"]) == pytest.approx(max(f2), abs=1e-12)
    md = (out / "compare.md").read_text()
    assert md.count("\n| gradient |") == 4 + 2 and "paired" in md
    doc = json.loads((out / "compare.json").read_text())
    assert doc["worlds"] == [0, 1, 2] and len(doc["ratios"]) == 4


def test_compare_with_two_workers_matches_one(tmp_path):
    args = ["compare", "--config", SMALL, "--worlds", "3", "--policies", "lawnmower",
            "--fusion", "consensus", "--no-figures", "--quiet"]
    assert main(args + ["--out", str(tmp_path / "w1")]) == 0
    assert main(args + ["--out", str(tmp_path / "w2"), "--workers", "2"]) == 0
    a, b = _read_csv(tmp_path / "w1" / "per_world.csv"), _read_csv(tmp_path / "w2" / "per_world.csv")

    def rows(t):
        return sorted((r["segregated"], int(r["world_seed"]), r["f2"]) for r in t)

    assert len(a) == 6 and rows(a) == rows(b)


def test_compare_bad_input(tmp_path, capsys):
    assert main(["compare", "--config", SMALL, "--worlds", "0", "--out", str(tmp_path)]) == 2
    assert "--worlds" in capsys.readouterr().err
    assert main(["compare", "--config", SMALL, "--fusion", "average", "--out", str(tmp_path)]) == 2
    assert "--fusion" in capsys.readouterr().err
    assert main(["compare", "--config", SMALL, "--policies", "gradient,zigzag",
                 "--out", str(tmp_path)]) == 2
    assert not (tmp_path / "compare.csv").exists()


def test_summary_statistics_by_hand():
    rows = [{"policy": "p", "fusion": "consensus", "segregated": True, "f1": 4, "n_targets": 10,
             "feasible": f, "f2": v, "detected_sighting": d, "detected_belief": d,
             "false_belief": 0, "g1": -v, "g2": 0.1}
            for v, d, f in ((0.2, 4, True), (0.4, 6, False), (0.6, 8, True))]
    s = summarise(rows, paper=False)[0]
    assert s["f2_mean"] == pytest.approx(0.4) and s["f2_sd"] == pytest.approx(0.2)
    assert (s["f2_min"], s["f2_max"]) == (0.2, 0.6)
    assert s["detected_sighting_mean"] == pytest.approx(6.0)
    assert s["feasible_fraction"] == pytest.approx(2 / 3)
    assert s["paper_f2"] is None


def test_table4_point_detection():
    assert is_table4_point(load_config("configs/paper.yaml"))
    assert not is_table4_point(load_config(SMALL))
    assert PAPER_F2 == {True: 0.5389, False: 0.1299}


def test_write_mission_figures_public_api(tmp_path):
    # the NSGA-II report calls it; per-agent maps (fusion none) and no recorded paths must work
    from csc_env.experiment.plots import write_mission_figures

    cfg = load_config(SMALL, overrides={"fusion.mode": "none"})
    res = run_missions(cfg, make_policy("gradient", cfg), world_seeds=[1, 2], record_paths=False)
    files = write_mission_figures(res, tmp_path / "fig", prefix="best_", title="t")
    assert [f.name for f in files] == ["best_paths.png", "best_uncertainty.png",
                                       "best_uncertainty.csv"]
    assert all(f.stat().st_size > 0 for f in files)
    with pytest.raises(ValueError, match="paths"):
        write_mission_figures(res, tmp_path / "fig", gif=True)


def _table4(worlds, fusion="consensus"):
    cfg = load_config("configs/paper.yaml", overrides={"fusion.mode": fusion})
    out = {}
    for seg in (True, False):
        res = run_missions(cfg, make_policy("gradient", cfg), segregated=seg, world_seeds=worlds,
                           policy_seed=0, record_paths=False)
        out[seg] = np.array([m.f2 for m in res.metrics])
    return out


def test_table4_segregation_wins_tiny_budget():
    # 3 paper-scale worlds: segregation removes well over twice the uncertainty, every world
    f2 = _table4([0, 1, 2])
    assert np.all(f2[True] > 2 * np.maximum(f2[False], 0.0))
    assert 0.35 < f2[True].mean() < 0.65


@pytest.mark.slow
def test_table4_headline_numbers_over_30_worlds():
    # the paper: 53.89 % segregated, 12.99 % not (Table 4 point, consensus fusion)
    f2 = _table4(list(range(30)))
    assert abs(100 * f2[True].mean() - 53.89) <= 5.0
    assert abs(100 * f2[False].mean() - 12.99) <= 5.0
    assert f2[True].mean() / f2[False].mean() > 2.5
    # with sum fusion the advantage vanishes: both remove almost everything
    s = _table4(list(range(30)), fusion="sum")
    assert abs(s[True].mean() - s[False].mean()) < 0.02 and s[False].mean() > 0.95
