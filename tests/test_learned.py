"""csc train --algo bc (the YAML form of behaviour cloning, its run folder) and the policy spec
``learned`` (the shipped learned policy of the config flown, or a one-line error)."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from csc_env.cli.main import main
from csc_env.config import ConfigError, load_config
from csc_env.policy import make_policy

ROOT = Path(__file__).resolve().parents[1]
BC_SMALL = str(ROOT / "configs" / "bc_small.yaml")


def _tiny_yaml(tmp_path, **extra):
    tree = yaml.safe_load(Path(BC_SMALL).read_text())
    tree.update({"train_config": str(ROOT / "configs" / "ppo_small.yaml"), "episodes": 2,
                 "copies": 2, "dagger_rounds": 1, "dagger_episodes": 2, "epochs": 1,
                 "eval": {"worlds": 2}, **extra})
    tree["env_overrides"] = {**tree["env_overrides"], "mission.duration_s": 10.0}
    p = tmp_path / "bc_tiny.yaml"
    p.write_text(yaml.safe_dump(tree))
    return str(p)


def test_csc_train_bc_end_to_end(tmp_path, capsys):
    # the YAML's algo key alone picks behaviour cloning; the run folder holds the policy, its
    # record and one learning-curve row per round; ppo:RUN/final.zip flies it
    cfg = _tiny_yaml(tmp_path)
    assert main(["train", "--config", cfg, "--runs-dir", str(tmp_path), "--name", "r",
                 "--quiet"]) == 0
    run = tmp_path / "r"
    assert "ppo:" + str(run / "final.zip") in capsys.readouterr().out
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [r["round"] for r in rows] == ["0", "1"]
    assert [r["flown_by"] for r in rows] == ["teacher", "student"]
    # 2 missions per round x 8 UAVs x 10 steps
    assert [int(r["agent_steps"]) for r in rows] == [160, 320]
    assert [int(r["samples"]) for r in rows] == [160, 320]
    assert all(0.0 < float(r["eval_f2_mean"]) < 1.0 for r in rows)
    record = json.loads((run / "final.json").read_text())
    assert record["observation"] == {"obs_window": 21, "obs_coarse": 8}
    assert record["eval_worlds"] == [10000, 10001]
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["bc"]["algo"] == "bc" and saved["bc"]["episodes"] == 2
    # the student flies the evaluation worlds with the f2 its last row recorded
    from csc_env.experiment.missions import run_missions

    pol = make_policy(f"ppo:{run / 'final.zip'}", load_config(
        str(ROOT / "configs" / "small.yaml"), overrides={"mission.duration_s": 10.0}))
    res = run_missions(load_config(str(ROOT / "configs" / "small.yaml"),
                                   overrides={"mission.duration_s": 10.0}),
                       pol, world_seeds=[10000, 10001], record_paths=False)
    assert np.mean([m.f2 for m in res.metrics]) == pytest.approx(float(rows[-1]["eval_f2_mean"]),
                                                                 abs=1e-12)
    # a second run into the same folder is refused
    assert main(["train", "--config", cfg, "--runs-dir", str(tmp_path), "--name", "r",
                 "--quiet"]) == 2
    assert "already holds a finished run" in capsys.readouterr().err  # the run folder is owned


def test_algo_flag_and_yaml_must_agree(tmp_path, capsys):
    assert main(["train", "--algo", "ppo", "--config", BC_SMALL, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--algo ppo contradicts" in err and "algo: bc" in err
    assert main(["train", "--algo", "bc", "--config", BC_SMALL, "--total-steps", "5",
                 "--quiet"]) == 2
    assert "--total-steps do not apply to --algo bc" in capsys.readouterr().err


@pytest.mark.parametrize("extra, field", [
    ({"episode": 3}, "episode: unknown key"),
    ({"epochs": 0}, "epochs"),
    ({"learning_rate": -1.0}, "learning_rate"),
    ({"algo": "ppo"}, "algo"),
    ({"keep_fraction": [0.5, 0.5]}, "keep_fraction"),
    ({"eval": {"worlds": 2, "first_world_seed": 2 ** 31 - 1}}, "below 2**31"),
    ({"teacher": "nope"}, "teacher: unknown policy 'nope'"),
    ({"env_overrides": {"env.obs_window": -3}}, "env.obs_window"),
    ({"data_configs": ["no_such.yaml"]}, "data_configs[0]"),
])
def test_bad_bc_config_is_one_line_naming_the_field(tmp_path, extra, field):
    from csc_train.bc.config import load_bc_config

    with pytest.raises(ConfigError) as err:
        load_bc_config(_tiny_yaml(tmp_path, **extra))
    assert field in str(err.value)
    assert "\n" not in str(err.value)


def test_shipped_bc_configs_load():
    from csc_train.bc.config import load_bc_config
    from csc_train.bc.imitation import bc_args

    for name in ("bc_small", "bc_paper"):
        bc = load_bc_config(str(ROOT / "configs" / f"{name}.yaml"))
        # the small config's teacher is the team planner (greedy only ties the lawnmower there)
        assert bc.algo == "bc"
        assert bc.teacher == {"bc_small": "planner", "bc_paper": "greedy"}[name]
        a = bc_args(bc, "/tmp/x.zip")
        assert Path(a.config).name == "ppo_small.yaml" and Path(a.config).is_file()
        assert a.eval_worlds == tuple(range(10000, 10008))
    assert [Path(c).name for c in bc_args(load_bc_config(
        str(ROOT / "configs" / "bc_paper.yaml")), "x").data_configs] == ["paper.yaml"]


# --------------------------------------------------------------------------- learned


def test_learned_resolves_by_region_grid_and_altitude():
    from csc_train.registry import learned_checkpoint

    paper = load_config(str(ROOT / "configs" / "paper.yaml"))
    small = load_config(str(ROOT / "configs" / "small.yaml"))
    assert learned_checkpoint(paper) == "learned_paper"
    assert learned_checkpoint(small) == "learned_small"
    # what the optimiser and the evaluation vary does not change the policy
    varied = paper.replace(**{"mission.segregated": False, "mission.design.speed_m_s": 45.0,
                              "mission.design.team_sizes": [3, 20, 5, 7],
                              "fusion.mode": "sum"})
    assert learned_checkpoint(varied) == "learned_paper"
    # the paper NSGA-II preset's base is the paper's world
    from csc_env.config.presets import resolve_config

    assert learned_checkpoint(load_config(resolve_config("paper_nsga2"))) == "learned_paper"


@pytest.mark.parametrize("override", [{"uav.altitude_m": 800.0},
                                      {"region.width_m": 4000.0, "region.height_m": 4000.0},
                                      {"region.cell_dx_m": 25.0, "region.cell_dy_m": 25.0}])
def test_learned_without_a_shipped_policy_is_one_line_naming_the_configs(override):
    cfg = load_config(str(ROOT / "configs" / "small.yaml"), overrides=override)
    with pytest.raises(ConfigError) as err:
        make_policy("learned", cfg)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("policy 'learned': no shipped learned policy")
    assert "configs/paper.yaml" in msg and "configs/small.yaml" in msg


def test_learned_cli_error_exit_status_2(capsys):
    assert main(["simulate", "--config", str(ROOT / "configs" / "small.yaml"),
                 "--set", "uav.altitude_m=800", "--policy", "learned", "--quiet",
                 "--out", "/tmp/never_written_learned"]) == 2
    assert "configs with one: configs/paper.yaml, configs/small.yaml" in capsys.readouterr().err
    assert not Path("/tmp/never_written_learned").exists()


@pytest.mark.parametrize("preset, window", [("small", 21), ("paper", 21)])
def test_learned_flies_the_shipped_checkpoint(preset, window):
    from csc_train.shipped import shipped_checkpoint
    from csc_train.sb3.policy import SB3Policy

    cfg = load_config(str(ROOT / "configs" / f"{preset}.yaml"))
    pol = make_policy("learned", cfg)
    assert pol.name == "learned"
    assert pol.observation["obs_window"] == window
    ref = SB3Policy.load(shipped_checkpoint(f"learned_{preset}"), cfg)
    # same weights as the shipped file
    for a, b in zip(pol.policy.state_dict().values(), ref.policy.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy())
    assert shipped_checkpoint(f"learned_{preset}").stat().st_size <= 20 * 2 ** 20


@pytest.mark.parametrize("preset, checkpoint", [("small", "ppo_small"), ("paper", "scratch_paper")])
def test_learned_scratch_flies_the_shipped_reward_only_checkpoint(preset, checkpoint):
    from csc_train.registry import learned_checkpoint
    from csc_train.sb3.policy import SB3Policy
    from csc_train.shipped import shipped_checkpoint

    cfg = load_config(str(ROOT / "configs" / f"{preset}.yaml"))
    assert learned_checkpoint(cfg, "learned-scratch") == checkpoint
    pol = make_policy("learned-scratch", cfg)
    assert pol.name == "learned-scratch"
    ref = SB3Policy.load(shipped_checkpoint(checkpoint), cfg)
    for a, b in zip(pol.policy.state_dict().values(), ref.policy.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy())
    assert shipped_checkpoint(checkpoint).stat().st_size <= 20 * 2 ** 20


def test_learned_scratch_without_a_shipped_policy_is_one_line(capsys):
    cfg = load_config(str(ROOT / "configs" / "small.yaml"), overrides={"uav.altitude_m": 800.0})
    with pytest.raises(ConfigError) as err:
        make_policy("learned-scratch", cfg)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(
        "policy 'learned-scratch': no shipped from-scratch learned policy for this config (2000 x 2000 m")
    assert "configs with one: configs/paper.yaml, configs/small.yaml" in msg
    assert main(["simulate", "--config", str(ROOT / "configs" / "small.yaml"), "--set", "uav.altitude_m=800",
                 "--policy", "learned-scratch", "--quiet", "--out", "/tmp/never_written_scratch"]) == 2
    assert "policy 'learned-scratch': no shipped" in capsys.readouterr().err
    assert not Path("/tmp/never_written_scratch").exists()


def test_same_bc_config_and_seed_give_the_same_policy(tmp_path):
    # one csc train --config reproduces a shipped policy: same seed, same weights and curve
    cfg = _tiny_yaml(tmp_path)
    for name in ("a", "b"):
        assert main(["train", "--config", cfg, "--out", str(tmp_path / name), "--quiet"]) == 0
    from stable_baselines3 import PPO

    wa, wb = (PPO.load(str(tmp_path / n / "final.zip"), device="cpu").policy.state_dict()
              for n in ("a", "b"))
    assert all(np.array_equal(wa[k].numpy(), wb[k].numpy()) for k in wa)
    rows = [[(r["samples"], r["eval_f2_mean"]) for r in
             csv.DictReader((tmp_path / n / "evaluations.csv").open())] for n in ("a", "b")]
    assert rows[0] == rows[1]


def test_bc_set_into_a_value_is_one_line():
    # the bc config reads its YAML and --set overrides through csc_train.config.config_tree, as the
    # training config does: a dotted path into a value is a one-line error, not a traceback
    from csc_train.bc.config import load_bc_config

    with pytest.raises(ConfigError, match=r"--set seed\.x: 'seed' is a value, not a section of the bc config"):
        load_bc_config(str(ROOT / "configs" / "bc_small.yaml"), overrides={"seed.x": 1})
