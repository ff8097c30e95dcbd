"""The results tooling of docs/results/rl (benchmarks/rl_table.py) and the paper-scale SB3 PPO
config, on tiny inputs."""

import csv
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import rl_table  # noqa: E402


def _folder(tmp_path, name, rows, worlds=(0, 1, 2)):
    d = tmp_path / name
    d.mkdir()
    (d / "summary.json").write_text(json.dumps({
        "world_seeds": list(worlds),
        "summary": [{"policy": p, "f2_mean": m, "f2_sd": s} for p, m, s in rows]}))
    return str(d)


def test_table_pools_seeds_and_orders_rows(tmp_path):
    a = _folder(tmp_path, "a", [("lawnmower", 0.679, 0.013), ("greedy", 0.678, 0.021),
                                ("ppo:s1.zip", 0.70, 0.01), ("ppo:s2.zip", 0.71, 0.02),
                                ("ppo:s3.zip", 0.66, 0.03)])
    b = _folder(tmp_path, "b", [("planner", 0.724, 0.010)])
    out = tmp_path / "t.md"
    assert rl_table.main(["--out", str(out), "--order", "planner,greedy",
                          "--group", "bc (3 seeds)=ppo:s*", f"small={a}+{b}"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "| policy | small (3 worlds) |"
    # explicit order first, then the folders' order, then the pooled row
    assert [l.split("|")[1].strip() for l in lines[2:]] == [
        "`planner`", "`greedy`", "`lawnmower`", "bc (3 seeds)"]
    # mean of 70, 71, 66 = 69.0; sd (ddof 1) = sqrt(((1)^2 + 2^2 + 3^2) / 2) = sqrt(7) = 2.6
    assert lines[-1] == "| bc (3 seeds) | 69.0 ± 2.6 |"
    assert lines[2] == "| `planner` | **72.4 ± 1.0** |"
    with pytest.raises(SystemExit, match="--order: no folder flew zigzag"):
        rl_table.main(["--out", str(out), "--order", "zigzag", f"small={a}"])
    c = _folder(tmp_path, "c", [("random", 0.4, 0.1)], worlds=(5, 6, 7))
    with pytest.raises(SystemExit, match="different worlds"):
        rl_table.main(["--out", str(out), f"small={a}+{c}"])


@pytest.mark.parametrize("config", ["ppo_paper", "ppo_scratch_paper"])
def test_ppo_paper_config_trains_end_to_end(tmp_path, config):
    # one rollout of configs/ppo_paper.yaml: 4 copies x 54 UAVs x 120 steps = 25 920 agent-steps;
    # ppo_scratch_paper is the same with the difference reward (learned-scratch's recipe)
    pytest.importorskip("stable_baselines3")
    from csc_env.cli.main import main

    run = tmp_path / "r"
    assert main(["train", "--config", str(ROOT / "configs" / f"{config}.yaml"),
                 "--total-steps", "25920", "--set", "eval.worlds=1", "--set",
                 "eval.every_steps=25920", "--out", str(run), "--quiet"]) == 0
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [25920]
    assert 0.0 < float(rows[0]["f2_mean"]) < 1.0
    assert (run / "final.zip").is_file()
    import yaml

    credit = yaml.safe_load((run / "config.yaml").read_text())
    assert ("difference" in str(credit)) == (config == "ppo_scratch_paper")


def test_the_es_plateau_probe_flies_members_averages_and_ensembles(tmp_path):
    """benchmarks/probe_es_plateau.py: members alone fly as fly_population does; an ensemble or a
    weight average of one member twice is that member; the folder holds every row."""
    import numpy as np
    import torch

    import probe_es_plateau as probe
    from csc_env.config import load_config
    from csc_train.es.search import fly_population
    from csc_train.sb3.policy import SB3Policy

    cfg = load_config("small", overrides={"mission.duration_s": 10.0})
    base, actor, thetas = probe.load_members(["bc_small", "exit_small"])
    obs = SB3Policy(base).observation_settings(cfg)
    seeds = [3, 4]
    alone = probe.fly(cfg, obs, actor, thetas, seeds, ensemble=False)
    np.testing.assert_array_equal(alone, fly_population(cfg, obs, actor, thetas, seeds, seeds))
    assert not np.allclose(alone[0], alone[1])
    twice = thetas[:1].repeat(2, 1)
    np.testing.assert_array_equal(probe.fly(cfg, obs, actor, twice, seeds, ensemble=True)[0],
                                  alone[0])
    np.testing.assert_array_equal(probe.fly(cfg, obs, actor, twice.mean(0, keepdim=True), seeds,
                                            ensemble=False)[0], alone[0])
    out = tmp_path / "probe"
    assert probe.main(["bc_small", "exit_small", "--worlds", "2", "--first-world", "3",
                       "--set", "mission.duration_s=10", "--out", str(out)]) == 0
    rec = json.loads((out / "probe.json").read_text())
    assert list(rec["rows"]) == ["member 0: bc_small", "member 1: exit_small",
                                 "weight average", "logit ensemble"]
    np.testing.assert_allclose(rec["rows"]["member 1: exit_small"]["per_world"], alone[1])
    assert rec["rows"]["member 0: bc_small"]["diff_mean"] == 0.0
    with pytest.raises(SystemExit, match="at least two"):
        probe.main(["bc_small", "--out", str(out)])


def test_the_plateau_probe_hysteresis_holds_actions_by_its_margin(tmp_path):
    """A margin below every logit gap flies as the member alone; an unbounded one holds every
    UAV's first action for the whole mission (checked against a hand flight at constant turn
    rates); the rows land in the record."""
    import numpy as np
    import torch

    import probe_es_plateau as probe
    from csc_env.config import load_config
    from csc_env.core import Simulation, make_world
    from csc_env.envs.observation import ObservationBuilder
    from csc_train.sb3.policy import SB3Policy
    from csc_train.sb3.vec_env import action_to_unit

    cfg = load_config("small", overrides={"mission.duration_s": 10.0})
    base, actor, thetas = probe.load_members(["exit_small", "bc_small"])
    obs = SB3Policy(base).observation_settings(cfg)
    seeds = [3, 4]
    alone = probe.fly(cfg, obs, actor, thetas[:1], seeds, ensemble=False)
    tiny = probe.fly(cfg, obs, actor, thetas[:1], seeds, ensemble=False, hysteresis=1e-30)
    np.testing.assert_array_equal(tiny, alone)
    held = probe.fly(cfg, obs, actor, thetas[:1], seeds, ensemble=False, hysteresis=1e30)
    sim = Simulation(cfg, batch=2, record=False)
    sim.reset(worlds=[make_world(cfg, w) for w in seeds], sensor_seeds=seeds)
    x = ObservationBuilder(sim, obs.env, speed_max=obs.speed_max).build()
    with torch.no_grad():
        first = actor.forward(thetas[:1], torch.as_tensor(x, dtype=torch.float32)
                              .reshape(1, -1, x.shape[-1]))[0].argmax(-1).numpy()
    u = action_to_unit(first, actor.space).reshape(2, -1) * cfg.uav.turn_rate_max_rad_s
    while not sim.done:
        sim.step(u)
    np.testing.assert_array_equal(held[0], sim.removed().sum(1))
    assert not np.allclose(held, alone)
    out = tmp_path / "probe"
    assert probe.main(["exit_small", "bc_small", "--worlds", "2", "--first-world", "3",
                       "--set", "mission.duration_s=10", "--hysteresis", "1e30",
                       "--out", str(out)]) == 0
    rec = json.loads((out / "probe.json").read_text())
    np.testing.assert_allclose(rec["rows"]["member 0, hysteresis 1e+30"]["per_world"], held[0])
    with pytest.raises(SystemExit, match="above 0"):
        probe.main(["exit_small", "bc_small", "--hysteresis", "0", "--out", str(out)])


def test_the_seeded_planner_probe_plans_afresh_when_memoryless_and_distils(tmp_path):
    """benchmarks/probe_seeded_planner.py: ``--memoryless`` acts on the present state alone (a
    new instance at step 3 acts as the one that flew steps 0..2); ``--distil`` writes a policy
    that flies (the planner-seeded policy itself is tested in tests/test_planner.py)."""
    pytest.importorskip("stable_baselines3")
    import numpy as np

    import probe_seeded_planner as probe
    from csc_env.config import load_config
    from csc_env.core import Simulation
    from csc_env.policy import SimView, make_policy

    cfg = load_config("small", overrides={"mission.duration_s": 10.0})
    flown = probe.seeded_planner(cfg, make_policy("gradient", cfg), memoryless=True,
                                 first_sweeps=1)
    sim = Simulation(cfg, batch=1, record=False)
    sim.reset(world_seeds=[2], sensor_seeds=[2])
    for _ in range(3):
        sim.step(flown.act(SimView(sim)))
    late = probe.seeded_planner(cfg, make_policy("gradient", cfg), memoryless=True,
                                first_sweeps=1)
    late.reset(SimView(sim))
    np.testing.assert_array_equal(late.act(SimView(sim)), flown.act(SimView(sim)))
    out = tmp_path / "exit.zip"
    assert probe.main(["--distil", "1", "--missions", "2", "--eval-worlds", "1", "--worlds", "1",
                       "--reseed", "4", "--set", "mission.duration_s=10",
                       "--save", str(out)]) == 0
    from csc_env.experiment.missions import run_missions

    f2 = run_missions(cfg, make_policy(f"ppo:{out}", cfg), world_seeds=[0],
                      record_paths=False).metrics[0].f2
    assert 0.0 < f2 < 1.0


def test_the_joint_probe_gives_teammates_labels_by_hand():
    """benchmarks/probe_joint_fit.py: each UAV's nearest teammates (lower index only when causal)
    in its heading frame, with their labels this step; other teams and empty slots give 0."""
    from types import SimpleNamespace

    import numpy as np

    import probe_joint_fit as probe

    sim = SimpleNamespace(
        pos=np.array([[[0.0, 0.0], [100.0, 0.0], [0.0, -200.0], [10.0, 0.0]]]),
        heading=np.array([[0.0, np.pi / 2, 0.0, 0.0]]),
        layout=SimpleNamespace(team_of_agent=np.array([0, 0, 0, 1])))
    labels = np.array([[0.3, -0.3, 0.15, 0.3]])
    out = probe.mate_labels(sim, labels, 2, False, 100.0, 0.3).reshape(4, 2, 6)
    # UAV 0 faces east: UAV 1 is 1 half-window ahead, facing 90 degrees left of it; UAV 2 is
    # 2 to its right (south), facing as it does; UAV 3 (another team, nearest) is not read
    np.testing.assert_allclose(out[0], [[1, 1, 0, 0, 1, -1], [1, 0, 2, 1, 0, 0.5]], atol=1e-12)
    np.testing.assert_array_equal(out[3], 0.0)  # alone in its team
    causal = probe.mate_labels(sim, labels, 2, True, 100.0, 0.3).reshape(4, 2, 6)
    np.testing.assert_array_equal(causal[0], 0.0)  # no teammate of lower index
    # UAV 1 faces north: UAV 0 is one half-window to its left, facing 90 degrees right of it
    np.testing.assert_allclose(causal[1], [[1, 0, -1, 0, -1, 1], [0] * 6], atol=1e-12)
    # UAV 2 (facing east) has UAV 0 2 to its left and UAV 1 one ahead and 2 to its left
    np.testing.assert_allclose(causal[2], [[1, 0, -2, 1, 0, 1], [1, 1, -2, 0, 1, -1]],
                               atol=1e-12)


def test_the_joint_probe_widens_a_network_that_computes_as_before():
    """probe_joint_fit.append_zero_inputs: the widened actor and critic read the new inputs at
    weight 0, so they give what the checkpoint gives whatever those inputs hold."""
    pytest.importorskip("stable_baselines3")
    import numpy as np
    import torch
    from stable_baselines3 import PPO

    import probe_joint_fit as probe
    from csc_train.bc.imitation import _actor_out
    from csc_train.shipped import resolve_checkpoint

    path = str(resolve_checkpoint("learned_small"))
    model, wide = PPO.load(path, device="cpu"), PPO.load(path, device="cpu")
    n = int(model.observation_space.shape[0])
    probe.append_zero_inputs(wide, n, 12)
    x = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (5, n)), dtype=torch.float32)
    xw = torch.cat([x, torch.full((5, 12), 3.0)], dim=1)
    with torch.no_grad():
        torch.testing.assert_close(_actor_out(wide.policy, xw), _actor_out(model.policy, x))
        torch.testing.assert_close(wide.policy.predict_values(xw), model.policy.predict_values(x))
    readers = [m for m in wide.policy.modules() if isinstance(m, torch.nn.Linear)
               and m.in_features == n + 12]
    # one layer, the trunk the actor and the critic share, widened once
    assert len(readers) == 1
    assert wide.policy.pi_features_extractor is wide.policy.vf_features_extractor


def test_the_joint_probe_far_window_by_hand():
    """probe_joint_fit.far_window: heading-up samples every S cells of the map pooled in S x S
    blocks, uncertainty inside the team's sub-area only and the block's share in it; 0 outside
    the region."""
    from types import SimpleNamespace

    import numpy as np

    import probe_joint_fit as probe

    phi = np.arange(64.0).reshape(1, 1, 8, 8)  # phi[iy, ix] = 8 iy + ix
    sim = SimpleNamespace(
        grid=SimpleNamespace(dx=1.0, dy=1.0), phi=phi, map_of_agent=np.array([0, 0]),
        pos=np.array([[[3.0, 3.0], [0.5, 3.0]]]), heading=np.array([[0.0, 0.0]]),
        layout=SimpleNamespace(team_of_agent=np.array([0, 0]),
                               rects=np.array([[0, 3, 0, 8]])))  # sub-area: ix < 3
    out = probe.far_window(sim, 3, 2).reshape(2, 2, 3, 3)
    phi_w, share = out[0, 0], out[0, 1]
    # UAV 0 faces east from block (1, 1), whose cells ix = 2 (in the sub-area) and 3 (not)
    assert (phi_w[1, 1], share[1, 1]) == ((18 + 26) / 4, 0.5)
    assert (phi_w[2, 1], share[2, 1]) == ((16 + 17 + 24 + 25) / 4, 1.0)  # 2 cells behind
    assert (phi_w[0, 1], share[0, 1]) == (0.0, 0.0)  # 2 cells ahead: outside the sub-area
    assert (phi_w[1, 0], share[1, 0]) == ((34 + 42) / 4, 0.5)  # 2 cells to its left (north)
    assert (phi_w[1, 2], share[1, 2]) == ((2 + 10) / 4, 0.5)  # 2 cells to its right (south)
    # UAV 1 at x = 0.5: the samples 2 cells behind it are outside the region
    np.testing.assert_array_equal(out[1, :, 2, :], 0.0)
    assert out[1, 1, 1, 1] == 1.0


def test_the_value_probe_measures_gaps_and_regrets_by_hand():
    """benchmarks/probe_value_fit.py: the spread of the teacher's values and the labels' regret,
    worked by hand; soft targets are the values' softmax."""
    import numpy as np

    import probe_value_fit as probe

    values = np.array([[0.0, -0.1, 0.2, 0.05, -0.3],
                       [0.0, 0.0, -0.2, -0.1, -0.4]])
    s = probe.value_stats(values, np.array([0, 1]))
    # best - second: 0.2 - 0.05 and 0 - 0; best - worst: 0.5 and 0.4
    assert s["gap_best_second"]["mean"] == pytest.approx(0.075)
    assert s["spread_best_worst"]["mean"] == pytest.approx(0.45)
    # label 0 of row 0 is worth 0, the best 0.2; label 1 of row 1 ties the best
    assert s["label_is_best"] == 0.5 and s["label_regret_mean"] == pytest.approx(0.1)
    # a uniform choice: 0.2 - (-0.03) and 0 - (-0.14)
    assert s["uniform_regret_mean"] == pytest.approx(0.185)
    p = probe.softmax(values, 0.1)
    e = np.exp(values[0] / 0.1)
    np.testing.assert_allclose(p[0], e / e.sum(), rtol=1e-12)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert p[1, 0] == p[1, 1] > p[1, 3] > p[1, 2] > p[1, 4]
