"""csc evaluate: same held-out worlds for every policy, table numbers, files; the shipped checkpoint."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from csc_baselines import make_policy
from csc_env.config import load_config
from csc_env.experiment.missions import run_missions
from functools import partial

from csc_env.experiment.runner import EVALUATE_TABLE, evaluate_policies
from csc_env.experiment.runner import markdown_table as _markdown_table
from csc_env.experiment.runner import write_evaluation as write_results

markdown_table = partial(_markdown_table, **EVALUATE_TABLE)

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
CHECKPOINT = ROOT / "train" / "checkpoints" / "ppo_small.zip"


@pytest.fixture(scope="module")
def untrained_ppo(tmp_path_factory):
    """An untrained (randomly initialised) PPO checkpoint of the right observation size."""
    from stable_baselines3 import PPO

    from csc_train.sb3.vec_env import CSCVecEnv

    path = tmp_path_factory.mktemp("ppo") / "untrained.zip"
    PPO("MlpPolicy", CSCVecEnv(SMALL, n_copies=1, seed=0), n_steps=8, batch_size=8, seed=0,
        device="cpu", policy_kwargs={"net_arch": [8]}).save(path)
    return path


def test_table_numbers_are_the_missions_numbers(tmp_path, untrained_ppo):
    cfg = load_config(SMALL, overrides={"mission.duration_s": 15.0})
    specs = ["gradient", "random", f"ppo:{untrained_ppo}"]
    res = evaluate_policies(cfg, specs, range(7, 10), progress=False)
    assert res["world_seeds"] == [7, 8, 9]
    for spec in specs:
        ref = run_missions(cfg, make_policy(spec, cfg), world_seeds=[7, 8, 9], policy_seed=0,
                           record_paths=False)
        f2 = np.array([m.f2 for m in ref.metrics])
        det = np.array([m.detected_sighting for m in ref.metrics])
        s = next(x for x in res["summary"] if x["policy"] == spec)
        assert s["f2_mean"] == pytest.approx(f2.mean()) and s["f2_sd"] == pytest.approx(f2.std(ddof=1))
        assert s["detected_sighting_mean"] == pytest.approx(det.mean())
        g2 = [m.g2 for m in ref.metrics]
        assert s["g2_mean"] == pytest.approx(np.mean(g2))
        rows = [r for r in res["rows"] if r["policy"] == spec]
        assert [r["world_seed"] for r in rows] == [7, 8, 9]
        assert [r["f2"] for r in rows] == pytest.approx(f2.tolist())
    out = write_results(res, tmp_path / "ev", title="t")
    for f in ("per_world.csv", "summary.csv", "summary.md", "summary.json", "evaluate.png"):
        assert (out / f).is_file(), f
    assert len(list(csv.DictReader(open(out / "per_world.csv")))) == 9
    md = (out / "summary.md").read_text()
    assert "`gradient`" in md and "World seeds 7..9" in md
    assert json.loads((out / "summary.json").read_text())["world_seeds"] == [7, 8, 9]
    s0 = res["summary"][0]
    assert f"{s0['f2_mean']:.3f} ± {s0['f2_sd']:.3f}" in markdown_table(res["summary"])


def test_bad_evaluate_input():
    cfg = load_config(SMALL)
    with pytest.raises(ValueError, match="2\\*\\*31"):
        evaluate_policies(cfg, ["gradient"], range(2**31 - 1, 2**31 + 1), progress=False)
    with pytest.raises(ValueError, match="at least one policy"):
        evaluate_policies(cfg, [" "], range(2), progress=False)
    with pytest.raises(ValueError, match="unknown policy"):
        evaluate_policies(cfg, ["gradient", "nope"], range(2), progress=False)


def test_ppo_checkpoint_with_wrong_observation_size_is_refused(untrained_ppo):
    from csc_env.config import ConfigError

    with pytest.raises(ConfigError, match="obs_window"):
        make_policy(f"ppo:{untrained_ppo}", load_config(SMALL, overrides={"env.obs_window": 11}))
    with pytest.raises(ConfigError, match="not found"):
        make_policy("ppo:/no/such.zip", load_config(SMALL))


def test_csc_evaluate_command(tmp_path, untrained_ppo):
    out = subprocess.run(
        [sys.executable, "-m", "csc_env.cli.main", "evaluate", "--config", SMALL, "--policies",
         f"ppo:{untrained_ppo},gradient", "--worlds", "2", "--out", str(tmp_path / "e"),
         "--no-progress"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "| `gradient` |" in out.stdout and (tmp_path / "e" / "evaluate.png").is_file()


def test_committed_checkpoint_flies_small_and_paper_scale():
    """The shipped policy loads and flies both grids (observations are grid-size independent)."""
    assert CHECKPOINT.is_file() and CHECKPOINT.stat().st_size < 5 * 2**20
    for cfg in (load_config(SMALL), load_config(ROOT / "configs" / "paper.yaml",
                                                overrides={"mission.duration_s": 10.0})):
        pol = make_policy(f"ppo:{CHECKPOINT}", cfg)
        res = run_missions(cfg, pol, world_seeds=[0], record_paths=False)
        assert 0.0 < res.metrics[0].f2 < 1.0
        assert res.sim.n_agents == cfg.n_agents


def test_learned_policy_as_nsga2_inner_controller(untrained_ppo):
    """A PPO policy flies any design vector (other team sizes, speed) in the NSGA-II problem."""
    from csc_env.optimize.problem import evaluate_design

    cfg = load_config(SMALL, overrides={"mission.duration_s": 10.0})
    pol = make_policy(f"ppo:{untrained_ppo}", cfg)
    x = (16, 12, 3, 1, 2, 4, 45.0, 20.0)  # 10 UAVs instead of the config's 8
    out = evaluate_design(cfg, pol, x, world_seeds=[1, 2])
    ref = run_missions(cfg, pol, design=cfg.mission.design.model_copy(update={
        "n_cx": 16, "n_cy": 12, "team_sizes": (3, 1, 2, 4), "psi0_deg": 45.0, "speed_m_s": 20.0}),
        world_seeds=[1, 2], record_paths=False)
    assert out["f1"] == 10 and ref.sim.n_agents == 10
    assert out["f2"] == pytest.approx(np.mean([m.f2 for m in ref.metrics]))
