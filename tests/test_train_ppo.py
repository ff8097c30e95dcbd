"""Tiny-budget PPO runs through both adapters: train, save, load, predict, resume, reproduce."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from csc_env.config import ConfigError, load_config
from csc_train.config import load_train_config

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")


def _tiny(tmp_path, name="tiny.yaml", **extra):
    """A few hundred agent-steps: 2 copies x 8 UAVs x 20-step missions, one mission a rollout."""
    tree = {"env_config": SMALL, "env_overrides": {"mission.duration_s": 20.0}, "n_copies": 2, "total_timesteps": 640, "seed": 3,
            "checkpoint_every_steps": 320,
            "ppo": {"n_steps": 20, "batch_size": 160, "n_epochs": 2, "net_arch": [16, 16]},
            "eval": {"every_steps": 320, "worlds": 2, "first_world_seed": 500}}
    for k, v in extra.items():
        tree[k] = v
    p = tmp_path / name
    p.write_text(yaml.safe_dump(tree))
    return str(p)


def _curve(run: Path, name="progress.csv"):
    rows = list(csv.DictReader(open(run / name)))
    keys = [k for k in rows[0] if not k.startswith("time/") or k == "time/total_timesteps"]
    return [[r[k] for k in keys] for r in rows], keys


def test_shipped_training_config_loads_and_bad_values_name_the_field(tmp_path):
    tc = load_train_config(ROOT / "configs" / "ppo_small.yaml")
    assert tc.load_env_config().n_agents == 8
    assert tc.eval.first_world_seed + tc.eval.worlds <= 2**31
    with pytest.raises(ConfigError, match="ppo.lr: unknown key"):
        load_train_config({"env_config": SMALL, "ppo": {"lr": 1e-3}})
    with pytest.raises(ConfigError, match="ppo.gamma"):
        load_train_config({"env_config": SMALL, "ppo": {"gamma": 1.5}})
    with pytest.raises(ConfigError, match="batch_size"):
        load_train_config({"env_config": SMALL, "n_copies": 1, "ppo": {"n_steps": 2, "batch_size": 64}})
    with pytest.raises(ConfigError, match="below 2\\*\\*31"):
        load_train_config({"env_config": SMALL, "eval": {"first_world_seed": 2**31 - 1, "worlds": 2}})
    with pytest.raises(ConfigError, match="obs_window must be odd"):
        load_train_config({"env_config": SMALL, "env_overrides": {"env.obs_window": 4}})


def test_train_save_load_predict_resume_batched(tmp_path):
    from stable_baselines3 import PPO

    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.ppo import Args, train
    from csc_train.sb3.policy import SB3Policy

    cfg_path = _tiny(tmp_path)
    model = train(Args(config=cfg_path, name="r", runs_dir=str(tmp_path), progress=False))
    run = tmp_path / "r"
    assert model.num_timesteps == 640 and model.csc_run_dir == run
    for f in ("config.yaml", "state.json", "progress.csv", "evaluations.csv", "best.zip",
              "final.zip", "checkpoints/last.zip", "checkpoints/step_320.zip"):
        assert (run / f).is_file(), f
    assert list((run / "tb").glob("events.out.tfevents.*"))
    state = json.loads((run / "state.json").read_text())
    assert state["timesteps"] == 640 and [e["timesteps"] for e in state["evaluations"]] == [320, 640]
    curve, keys = _curve(run)
    for k in ("rollout/f2", "rollout/detections", "rollout/ep_rew_mean", "train/value_loss",
              "train/policy_gradient_loss"):
        assert k in keys, k
    assert len(curve) == 2  # one row per rollout
    # load + predict: the Policy's turn rates are SB3's deterministic actions times psi_dot_max
    cfg = load_config(SMALL, overrides={"mission.duration_s": 20.0})
    pol = make_policy(f"ppo:{run / 'best.zip'}", cfg)
    assert isinstance(pol, SB3Policy) and pol.uses_observations
    res = run_missions(cfg, pol, world_seeds=[500, 501], record_paths=False)
    best_f2 = max(e["f2_mean"] for e in state["evaluations"])
    assert np.mean([m.f2 for m in res.metrics]) == pytest.approx(state["best_f2"]) == \
        pytest.approx(best_f2)
    sb3 = PPO.load(run / "final.zip", device="cpu")
    obs = np.random.default_rng(0).uniform(0, 1, (3, 8, sb3.observation_space.shape[0])).astype(np.float32)

    class _Sim:  # act() needs batch, agent count and psi_dot_max only
        batch, n_agents = 3, 8
        cfg = load_config(SMALL)

    u = SB3Policy(sb3).act(_Sim, obs)
    ref, _ = sb3.predict(obs.reshape(24, -1), deterministic=True)
    np.testing.assert_allclose(u, np.clip(ref, -1, 1).reshape(3, 8) * 0.3, rtol=1e-6)
    # resume: timesteps continue in the same folder, from the last checkpoint
    model2 = train(Args(resume=str(run), total_steps=960, progress=False))
    assert model2.num_timesteps == 960
    state2 = json.loads((run / "state.json").read_text())
    assert state2["timesteps"] == 960 and state2["evaluations"][-1]["timesteps"] == 960
    assert (run / "progress_from_640.csv").is_file() and (run / "progress.csv").is_file()
    with pytest.raises(ConfigError, match="already holds a run"):
        train(Args(config=cfg_path, name="r", runs_dir=str(tmp_path), progress=False))
    with pytest.raises(ConfigError, match="cannot change"):
        train(Args(resume=str(run), seed=9, progress=False))
    with pytest.raises(ConfigError, match="no run"):
        train(Args(resume=str(tmp_path / "nope"), progress=False))


def test_checkpoint_carries_its_observation_settings(tmp_path):
    """A run trained with env.obs_window 11 records it in every checkpoint; the policy then flies
    a config with another window (the default 21, on the small and the paper grid) on its own
    11 x 11 observations, identical to flying a config that has obs_window 11 itself."""
    from stable_baselines3 import PPO

    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.ppo import Args, train

    over = {"mission.duration_s": 20.0, "env.obs_window": 11}
    train(Args(config=_tiny(tmp_path, env_overrides=over), name="k11", runs_dir=str(tmp_path),
               progress=False))
    run = tmp_path / "k11"
    for f in ("best.zip", "final.zip", "checkpoints/last.zip"):
        assert PPO.load(run / f, device="cpu").csc_observation == {"obs_window": 11, "obs_coarse": 8}
    default = load_config(SMALL, overrides={"mission.duration_s": 20.0})
    assert default.env.obs_window == 21
    pol = make_policy(f"ppo:{run / 'best.zip'}", default)
    assert pol.obs_size == 4 * 11 * 11 + 8 * 8 + 6
    got = run_missions(default, pol, world_seeds=[3, 4], record_paths=False)
    k11 = default.replace(**{"env.obs_window": 11})
    want = run_missions(k11, make_policy(f"ppo:{run / 'best.zip'}", k11), world_seeds=[3, 4],
                        record_paths=False)
    assert [m.f2 for m in got.metrics] == [m.f2 for m in want.metrics]
    paper = load_config(ROOT / "configs" / "paper.yaml", overrides={"mission.duration_s": 5.0})
    assert np.isfinite(run_missions(paper, make_policy(f"ppo:{run / 'best.zip'}", paper),
                                    record_paths=False).metrics[0].f2)


def test_same_seed_same_training_curve_and_weights(tmp_path):
    from stable_baselines3 import PPO

    from csc_train.sb3.ppo import Args, train

    cfg_path = _tiny(tmp_path, total_timesteps=320)
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        train(Args(config=cfg_path, name=name, seed=seed, runs_dir=str(tmp_path), progress=False))
    ca, _ = _curve(tmp_path / "a")
    cb, _ = _curve(tmp_path / "b")
    cc, _ = _curve(tmp_path / "c")
    assert ca == cb and ca != cc
    pa = PPO.load(tmp_path / "a" / "final.zip").policy.state_dict()
    pb = PPO.load(tmp_path / "b" / "final.zip").policy.state_dict()
    pc = PPO.load(tmp_path / "c" / "final.zip").policy.state_dict()
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert not all(torch.equal(pa[k], pc[k]) for k in pa)


def test_supersuit_path_trains_saves_loads_predicts(tmp_path):
    from stable_baselines3 import PPO

    from csc_train.sb3.ppo import Args, train

    model = train(Args(config=_tiny(tmp_path), name="ss", runs_dir=str(tmp_path),
                       adapter="supersuit", progress=False))
    assert model.num_timesteps == 640
    loaded = PPO.load(tmp_path / "ss" / "final.zip", device="cpu")
    obs = np.zeros((5, loaded.observation_space.shape[0]), dtype=np.float32)
    a, _ = loaded.predict(obs, deterministic=True)
    assert a.shape == (5, 1) and np.all(np.abs(a) <= 1)
    for k, v in model.policy.state_dict().items():
        assert torch.equal(v, loaded.policy.state_dict()[k])
    assert json.loads((tmp_path / "ss" / "state.json").read_text())["evaluations"]


def test_csc_train_command_subprocess(tmp_path):
    out = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "train", "--config", _tiny(tmp_path),
                          "--total-steps", "320", "--name", "cli", "--runs-dir", str(tmp_path),
                          "--no-progress"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "320 agent-steps" in out.stdout and (tmp_path / "cli" / "best.zip").is_file()
    bad = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "train", "--config",
                          str(tmp_path / "missing.yaml")], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "not found" in bad.stderr


@pytest.mark.slow
def test_ppo_learns_beyond_random_on_held_out_worlds(tmp_path):
    """About 300k agent-steps (a minute on one core) lift f2 above the random policy's."""
    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.ppo import Args, train

    cfg_path = _tiny(tmp_path, env_overrides={}, n_copies=16, total_timesteps=307_200,
                     ppo={"n_steps": 60, "batch_size": 1920, "n_epochs": 5, "net_arch": [64, 64]},
                     eval={"every_steps": 153_600, "worlds": 4, "first_world_seed": 20_000},
                     checkpoint_every_steps=10**7)
    cfg_path_tree = yaml.safe_load(open(cfg_path))
    cfg_path_tree["ppo"]["reward_scale"] = 10.0
    open(cfg_path, "w").write(yaml.safe_dump(cfg_path_tree))
    train(Args(config=cfg_path, name="learn", runs_dir=str(tmp_path), progress=False))
    cfg = load_config(SMALL)
    seeds = list(range(40, 48))
    learned = run_missions(cfg, make_policy(f"ppo:{tmp_path / 'learn' / 'best.zip'}", cfg),
                           world_seeds=seeds, record_paths=False).mean("f2")
    rand = run_missions(cfg, make_policy("random", cfg), world_seeds=seeds, policy_seed=0,
                        record_paths=False).mean("f2")
    assert learned > rand + 0.05
