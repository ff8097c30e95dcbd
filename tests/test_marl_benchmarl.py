"""BenchMARL on csc-env: MAPPO and IPPO runs through `csc train` that save, load and evaluate."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("benchmarl", reason="needs the [marl] extra")

import torch  # noqa: E402

import csc_env  # noqa: E402
from csc_baselines import make_policy  # noqa: E402
from csc_env.cli.main import main  # noqa: E402
from csc_env.config import ConfigError, load_config  # noqa: E402
from csc_env.experiment.missions import run_missions  # noqa: E402
from tiny_marl import tiny_benchmarl_config  # noqa: E402
from csc_train.marl.benchmarl_run import BenchMARLArgs, load_benchmarl_config  # noqa: E402
from csc_train.marl.policy import BenchMARLPolicy, latest_checkpoint  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "configs" / "small.yaml"


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _tiny_config(tmp_path: Path, **experiment) -> Path:
    """configs/benchmarl_small.yaml at a CI budget: 2 copies, 2 iterations of 2 missions each."""
    return tiny_benchmarl_config(tmp_path, **experiment)


def _fly_env_with_actor(policy: BenchMARLPolicy, env_cfg, world: int, sensor: int) -> float:
    """An independent path: the PettingZoo env, its own observations, the raw actor module."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    env = csc_env.parallel_env(env_cfg)
    obs, _ = env.reset(options={"world_seed": world, "sensor_seed": sensor})
    while env.agents:
        x = torch.as_tensor(np.stack([obs[a] for a in env.possible_agents]))[None]
        td = TensorDict({"uav": TensorDict({"observation": x}, batch_size=(1, x.shape[1]))},
                        batch_size=(1,))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            a = policy.policy(td)["uav", "action"][0].numpy()
        obs, *_ = env.step({ag: a[i] for i, ag in enumerate(env.possible_agents)})
    return env.metrics["f2"]


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_benchmarl_run_saves_loads_and_evaluates(algo, tmp_path, capsys):
    cfg_path = _tiny_config(tmp_path)
    rc = main(["train", "--algo", algo, "--config", str(cfg_path), "--runs-dir",
               str(tmp_path / "runs"), "--name", "run", "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "480 frames" in out and "benchmarl:" in out  # 2 iterations x 240 frames
    run = tmp_path / "runs" / "run"
    (exp_dir,) = [p for p in run.iterdir() if p.is_dir()]
    assert exp_dir.name.startswith(f"{algo}_small_mlp")
    ckpts = sorted(p.name for p in (exp_dir / "checkpoints").glob("*.pt"))
    assert ckpts == ["checkpoint_240.pt", "checkpoint_480.pt"]
    assert latest_checkpoint(run).name == "checkpoint_480.pt"
    # BenchMARL's own csv logs, with the task's csc/f2 and the eval return
    scalars = next(exp_dir.rglob("scalars"))
    assert (scalars / "csc_f2.csv").is_file() and (scalars / "eval_uav_reward_episode_reward_mean.csv").is_file()
    f2_log = np.loadtxt(scalars / "csc_f2.csv", delimiter=",", ndmin=2)
    assert f2_log.shape == (2, 2) and ((f2_log[:, 1] > 0) & (f2_log[:, 1] < 1)).all()

    # the checkpoint is a policy spec; the mission runner flies it
    env_cfg = load_config(SMALL, overrides={"env.obs_window": 11})
    pol = make_policy(f"benchmarl:{run}", load_config(SMALL))
    assert isinstance(pol, BenchMARLPolicy) and pol.uses_observations
    assert pol.observation == {"obs_window": 11, "obs_coarse": 8} and pol.discrete is None
    cfg = load_config(SMALL)  # obs_window 21: the policy builds its own 11 x 11 observations
    res = run_missions(cfg, pol, world_seeds=[3, 4], sensor_seeds=[7, 8])
    for m, w, z in zip(res.metrics, [3, 4], [7, 8]):
        assert m.f2 == pytest.approx(_fly_env_with_actor(pol, env_cfg, w, z), rel=1e-6)

    # another number of UAVs (csc optimize varies team sizes): each UAV's action is the actor's
    # on its own observation, here computed one UAV at a time in a group of 8 copies of it
    import types

    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    fake = types.SimpleNamespace(batch=2, n_agents=11, cfg=cfg)
    x = np.random.default_rng(0).uniform(0, 1, size=(2, 11, pol.obs_size)).astype(np.float32)
    u = pol.act(fake, x)
    for b in range(2):
        for i in range(11):
            one = torch.as_tensor(x[b, i]).expand(1, 8, -1)
            td = TensorDict({"uav": TensorDict({"observation": one}, batch_size=(1, 8))},
                            batch_size=(1,))
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                ref = float(pol.policy(td)["uav", "action"][0, 0, 0])
            # float32 matmuls of different batch sizes round differently (~1e-7 of a unit action)
            assert u[b, i] == pytest.approx(np.clip(ref, -1, 1) * cfg.uav.turn_rate_max_rad_s,
                                            rel=1e-5, abs=1e-6)

    # and csc evaluate takes it next to a scripted baseline
    rc = main(["evaluate", "--config", str(SMALL), "--policies", f"benchmarl:{run},random",
               "--worlds", "2", "--out", str(tmp_path / "eval"), "--no-progress"])
    assert rc == 0 and (tmp_path / "eval" / "summary.csv").is_file()
    text = (tmp_path / "eval" / "summary.csv").read_text()
    assert f"benchmarl:{run}" in text


def test_benchmarl_config_errors_name_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    d = yaml.safe_load((ROOT / "configs" / "benchmarl_small.yaml").read_text())
    d["env_config"] = str(SMALL)
    d["experiment"]["no_such_field"] = 1
    bad.write_text(yaml.safe_dump(d))
    from csc_train.marl.benchmarl_run import build_experiment

    with pytest.raises(ConfigError, match="experiment.no_such_field: unknown field"):
        build_experiment(BenchMARLArgs(config=str(bad), runs_dir=str(tmp_path)))
    d["experiment"].pop("no_such_field")
    d["algorithm"] = "dqn"
    bad.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match="algorithm must be one of mappo"):
        load_benchmarl_config(bad)
    with pytest.raises(ConfigError, match="no BenchMARL checkpoint"):
        make_policy(f"benchmarl:{tmp_path}")
    assert main(["train", "--algo", "mappo", "--config", str(tmp_path / "missing.yaml")]) == 2


def test_shipped_benchmarl_configs_validate():
    for name in ("benchmarl_small.yaml", "benchmarl_paper.yaml"):
        rc, env_path = load_benchmarl_config(ROOT / "configs" / name)
        assert env_path.is_file() and rc.algorithm == "mappo"
    assert load_benchmarl_config(ROOT / "configs" / "benchmarl_paper.yaml")[0].task == "paper"


_SLOW = pytest.mark.slow


@pytest.mark.parametrize("algo,discrete", [
    ("masac", None), ("qmix", 5),
    pytest.param("maddpg", None, marks=_SLOW), pytest.param("iddpg", None, marks=_SLOW),
    pytest.param("isac", None, marks=_SLOW), pytest.param("vdn", 5, marks=_SLOW),
    pytest.param("iql", 5, marks=_SLOW),
])
def test_the_other_benchmarl_algorithms_run_unchanged(algo, discrete, tmp_path):
    # off-policy (replay buffer) and discrete-action (QMIX, VDN, IQL: 5 turn rates) algorithms
    cfg_path = _tiny_config(tmp_path, off_policy_collected_frames_per_batch=120,
                            off_policy_n_optimizer_steps=2, off_policy_train_batch_size=32,
                            off_policy_memory_size=1000, evaluation_interval=120,
                            checkpoint_interval=120)
    rc = main(["train", "--algo", algo, "--config", str(cfg_path), "--runs-dir",
               str(tmp_path / "runs"), "--name", "run", "--no-progress"])
    assert rc == 0
    pol = make_policy(f"benchmarl:{tmp_path / 'runs' / 'run'}", load_config(SMALL))
    assert pol.discrete == discrete
    cfg = load_config(SMALL, overrides={"uav.boundary": "none"})  # no wall mirrors the heading
    res = run_missions(cfg, pol, world_seeds=[3], record_paths=True)
    assert 0 < res.metrics[0].f2 < 1
    if discrete:  # every turn rate flown is one of the 5 evenly spaced ones
        psi = np.diff(res.headings[0], axis=0)
        rates = np.linspace(-1, 1, 5) * cfg.uav.turn_rate_max_rad_s * cfg.mission.dt_s
        wrapped = (psi + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(wrapped[..., None] - rates).min(axis=-1).max() < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_benchmarl_paper_task_trains_and_flies(algo, tmp_path):
    # the paper's setting: 54 UAVs on 200 x 200 cells, one iteration of 4 missions
    d = yaml.safe_load((ROOT / "configs" / "benchmarl_paper.yaml").read_text())
    d["env_config"] = str(ROOT / "configs" / "paper.yaml")
    d["experiment"].update(max_n_iters=1, evaluation_interval=480, checkpoint_interval=480,
                           loggers=["csv"])
    path = tmp_path / "paper.yaml"
    path.write_text(yaml.safe_dump(d))
    assert main(["train", "--algo", algo, "--config", str(path), "--runs-dir",
                 str(tmp_path / "runs"), "--name", "run", "--no-progress"]) == 0
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    pol = make_policy(f"benchmarl:{tmp_path / 'runs' / 'run'}", cfg)
    assert pol.n_agents == 54
    res = run_missions(cfg, pol, world_seeds=[0], record_paths=False)
    assert 0 < res.metrics[0].f2 < 1


def test_benchmarl_held_out_learning_curve(tmp_path, capsys):
    # the tiny config: 2 copies x 2 missions of 60 steps = 240 frames per iteration, an
    # evaluation after every iteration (evaluation_interval 240), 3 iterations, 8 UAVs
    cfg_path = tiny_benchmarl_config(tmp_path, iters=3)
    d = yaml.safe_load(cfg_path.read_text())
    assert d["eval"] == {"worlds": 8, "first_world_seed": 10000}  # the shipped defaults
    d["eval"] = {"worlds": 3, "first_world_seed": 10002}
    cfg_path.write_text(yaml.safe_dump(d))
    assert main(["train", "--algo", "mappo", "--config", str(cfg_path), "--runs-dir",
                 str(tmp_path / "runs"), "--name", "run", "--no-progress"]) == 0
    run = tmp_path / "runs" / "run"
    (exp_dir,) = [p for p in run.iterdir() if p.is_dir()]
    import csv

    rows = list(csv.DictReader((exp_dir / "evaluations.csv").open()))
    assert len(rows) == 3  # one per evaluation: after iterations 1, 2, 3
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    frames = [int(r["frames"]) for r in rows]
    assert frames == [240, 480, 720]
    assert [int(r["agent_steps"]) for r in rows] == [240 * 8, 480 * 8, 720 * 8]
    wall = [float(r["wall_time_s"]) for r in rows]
    assert all(b > a > 0 for a, b in zip(wall, wall[1:])) and all(int(r["eval_worlds"]) == 3 for r in rows)
    f2 = float(rows[-1]["eval_f2_mean"])
    assert 0 < f2 < 1

    # the last row is the final checkpoint's f2 on the same worlds, flown by csc evaluate
    # (another process path: the checkpoint reloaded, the shipped small config)
    assert latest_checkpoint(run).name == "checkpoint_720.pt"
    capsys.readouterr()
    assert main(["evaluate", "--config", str(SMALL), "--policies", f"benchmarl:{run}",
                 "--first-world", "10002", "--worlds", "3", "--out", str(tmp_path / "eval"),
                 "--no-progress"]) == 0
    import json

    doc = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert doc["world_seeds"] == [10002, 10003, 10004]
    (s,) = doc["summary"]
    assert s["f2_mean"] == pytest.approx(f2, abs=1e-9)
    assert s["f2_sd"] == pytest.approx(float(rows[-1]["eval_f2_sd"]), abs=1e-9)

    # eval.worlds: held out (below 2**31), and needs BenchMARL's evaluations
    d["eval"] = {"worlds": 8, "first_world_seed": 2**31 - 4}
    cfg_path.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match="below 2\\*\\*31"):
        load_benchmarl_config(cfg_path)
    d["eval"] = {"worlds": 2}
    d["experiment"]["evaluation"] = False
    cfg_path.write_text(yaml.safe_dump(d))
    from csc_train.marl.benchmarl_run import build_experiment

    with pytest.raises(ConfigError, match="eval.worlds > 0 needs experiment.evaluation"):
        build_experiment(BenchMARLArgs(config=str(cfg_path), runs_dir=str(tmp_path / "r2")))
