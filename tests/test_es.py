"""Evolution strategies on f2 (``csc train --algo es``, train/es): the estimator by hand, the
search on a function whose optimum is known, the population's batched actor against SB3's own
forward pass and the mission runner, the run folder end to end, resume, config errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from csc_env.config import ConfigError, load_config
from csc_env.experiment.missions import run_missions
from csc_train.es.config import load_es_config
from csc_train.es.search import (
    Adam,
    PopulationActor,
    centred_ranks,
    es_gradient,
    fly_population,
    train_es_run,
)
from csc_train.sb3.policy import SB3Policy
from csc_train.sb3.widen import widen_observation, widened_space
from csc_train.shipped import shipped_checkpoint

SHORT = {"mission.duration_s": 10.0}  # 10 steps: missions of milliseconds


def _tiny(tmp_path=None, **kw):
    tree = {"algo": "es", "init": "bc_small", "env_config": "small", "env_overrides": SHORT,
            "iterations": 4, "pairs": 2, "worlds": 2, "sigma": 0.01, "learning_rate": 0.001,
            "eval": {"worlds": 2, "every": 2}}
    tree.update(kw)
    return load_es_config(tree)


def test_centred_ranks_by_hand():
    np.testing.assert_allclose(centred_ranks([0.3, 0.1, 0.2, 0.4]), [1 / 6, -1 / 2, -1 / 6, 1 / 2])


def test_es_gradient_by_hand():
    # fitnesses 0.4, 0.1 (theta + sigma eps_1, eps_2) and 0.2, 0.3 (theta - ...), ranked together:
    # u = 1/2, -1/2, -1/6, 1/6; w = u+ - u- = 2/3, -2/3; g = sum w_i eps_i / (2 * 2 * 0.5)
    eps = torch.tensor([[1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    g = es_gradient(np.array([0.4, 0.1]), np.array([0.2, 0.3]), eps, sigma=0.5)
    np.testing.assert_allclose(g.numpy(), [1 / 3, -1 / 3])


def test_adam_first_step_is_lr_times_the_gradient_sign():
    # bias-corrected first step: m_hat = g, v_hat = g^2, so the step is lr * g / |g|
    opt = Adam(3, lr=0.1)
    step = opt.step(torch.tensor([2.0, -0.5, 1e-3], dtype=torch.float64))
    np.testing.assert_allclose(step.numpy(), [0.1, -0.1, 0.1], rtol=1e-4)


def test_es_with_adam_finds_the_maximum_of_a_known_function():
    # f(theta) = -|theta - c|^2 in 6 dimensions from 0: the search ends near c
    c = torch.tensor([0.5, -0.3, 0.8, 0.0, -0.6, 0.2], dtype=torch.float64)
    theta = torch.zeros(6, dtype=torch.float64)
    opt = Adam(6, lr=0.02)
    gen = torch.Generator().manual_seed(0)
    for _ in range(400):
        eps = torch.randn(8, 6, generator=gen, dtype=torch.float64)
        f = lambda t: -((t - c) ** 2).sum(-1).numpy()  # noqa: E731
        theta = theta + opt.step(es_gradient(f(theta + 0.05 * eps), f(theta - 0.05 * eps), eps, 0.05))
    assert float((theta - c).abs().max()) < 0.05


def test_a_linear_schedule_ends_at_one_step_of_its_decay():
    es = _tiny(iterations=4, learning_rate=0.002, lr_schedule="linear")
    assert [es.lr_at(i) for i in (1, 2, 3, 4)] == pytest.approx([0.002, 0.0015, 0.001, 0.0005])
    assert _tiny(iterations=4, learning_rate=0.002).lr_at(4) == 0.002


def _clone():
    return PPO.load(str(shipped_checkpoint("bc_small")), device="cpu")


@pytest.mark.parametrize("layers", ["all", "head", "added"])
def test_population_actor_is_the_policys_own_forward_pass(layers):
    model = _clone()
    n_in = 1834
    if layers == "added":  # the clone given 7 inputs (last turn, one teammate) with zero weights
        add = {"obs_last_turn": True, "obs_teammates": 1}
        widen_observation(model, add, widened_space(load_config("small"), model, add))
        n_in = 1841
    first = next(m for m in model.policy.modules() if isinstance(m, torch.nn.Linear))
    kept = first.weight[:, :1834].detach().clone()
    actor = PopulationActor(model.policy, layers, added=n_in - 1834)
    sizes = {"all": 1834 * 128 + 128 + 128 * 128 + 128 + 128 * 5 + 5,
             "head": 128 * 128 + 128 + 128 * 5 + 5, "added": 128 * 7}
    assert actor.size == sizes[layers]
    theta = actor.theta()
    if layers == "added":
        assert torch.count_nonzero(theta) == 0  # the widened columns start at zero
    gen = torch.Generator().manual_seed(1)
    other = theta + 0.05 * torch.randn(actor.size, generator=gen, dtype=torch.float64)
    x = torch.randn(2, 7, n_in, generator=gen)
    got = actor.forward(torch.stack([theta, other]), x)
    assert not torch.equal(got[0], got[1])
    for p, flat in enumerate((theta, other)):
        actor.write(flat)
        with torch.no_grad():
            feats = model.policy.extract_features(x[p], model.policy.pi_features_extractor)
            want = model.policy.action_net(model.policy.mlp_extractor.forward_actor(feats))
        torch.testing.assert_close(got[p], want, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(actor.theta(), other)
    if layers != "all":  # the first layer's own columns are not searched
        assert torch.equal(first.weight[:, :1834], kept)


def test_searching_the_added_inputs_needs_some():
    with pytest.raises(ConfigError, match="adds 0"):
        PopulationActor(_clone().policy, "added", added=0)
    with pytest.raises(ConfigError, match="adds none"):
        load_es_config({"algo": "es", "init": "learned_small", "layers": "added"})


def test_a_population_flies_as_the_mission_runner_flies_each_member():
    # member 0 is the clone, member 1 a perturbed clone: each one's f2 on each world equals
    # run_missions with SB3Policy on the model holding those weights
    cfg = load_config("small", overrides=SHORT)
    model = _clone()
    pol = SB3Policy(model)
    actor = PopulationActor(model.policy)
    theta = actor.theta()
    other = theta + 0.02 * torch.randn(actor.size, generator=torch.Generator().manual_seed(2),
                                       dtype=torch.float64)
    worlds, sensors = [5, 6, 7], [105, 106, 107]
    f2 = fly_population(cfg, pol.observation_settings(cfg), actor, torch.stack([theta, other]),
                        worlds, sensors)
    assert f2.shape == (2, 3)
    for p, flat in enumerate((theta, other)):
        actor.write(flat)
        res = run_missions(cfg, SB3Policy(model), world_seeds=worlds, sensor_seeds=sensors,
                           record_paths=False)
        np.testing.assert_allclose(f2[p], [m.f2 for m in res.metrics], rtol=0, atol=1e-12)
    assert not np.allclose(f2[0], f2[1])  # the perturbation changed the missions


def test_a_continuous_actor_flies_its_clipped_mean(tmp_path):
    from csc_train.bc.imitation import new_model
    from csc_train.config import load_train_config

    tc = load_train_config("configs/ppo_small.yaml", overrides={"env_overrides": SHORT})
    model, _ = new_model(tc, seed=0)
    actor = PopulationActor(model.policy)
    x = 3 * torch.randn(1, 9, model.observation_space.shape[0], generator=torch.Generator().manual_seed(3))
    u = actor.turn_rates(actor.theta()[None], x, umax=0.3)
    with torch.no_grad():
        want = model.policy._predict(x[0], deterministic=True).numpy().reshape(-1)
    np.testing.assert_allclose(u[0], np.clip(want, -1, 1) * 0.3, rtol=1e-5, atol=1e-6)


def test_an_es_run_end_to_end_through_the_cli(tmp_path):
    out = tmp_path / "es"
    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "train", "--config",
                        "configs/es_small.yaml", "--set", "iterations=4", "--set", "pairs=2",
                        "--set", "worlds=2", "--set", "eval.worlds=2", "--set", "eval.every=2",
                        "--set", "env_overrides.mission.duration_s=10.0",
                        "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"ppo:{out / 'final.zip'}" in r.stdout
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,missions,agent_steps")
    assert [int(line.split(",")[0]) for line in rows[1:]] == [0, 2, 4]
    assert [int(line.split(",")[1]) for line in rows[1:]] == [0, 16, 32]  # 2 x 2 pairs x 2 worlds
    rec = json.loads((out / "final.json").read_text())
    assert rec["iterations"] == 4 and rec["missions"] == 32
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "finished"
    # the curve's f2 is the policy's own: best.zip flies its evaluation worlds to it
    cfg = load_config("small", overrides=SHORT)
    best = SB3Policy.load(out / "best.zip", cfg)
    res = run_missions(cfg, best, world_seeds=[10000, 10001], record_paths=False)
    evals = [float(line.split(",")[5]) for line in rows[1:]]
    assert np.mean([m.f2 for m in res.metrics]) == pytest.approx(max(evals), abs=1e-12)
    final = SB3Policy.load(out / "final.zip", cfg)  # flies as ppo:PATH
    assert final.act is not None


def test_a_resumed_run_is_the_uninterrupted_run(tmp_path, monkeypatch):
    import csc_train.es.search as search

    es = _tiny(iterations=6, eval={"worlds": 1, "every": 2})
    whole = train_es_run(es, tmp_path / "whole", log=lambda s: None)
    calls = {"n": 0}
    real = search.fly_population

    def dies_at_the_fourth_iteration(*a, **k):
        if a[3].shape[0] > 1:  # a population (not the centre's evaluation)
            calls["n"] += 1
            if calls["n"] == 4:
                raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(search, "fly_population", dies_at_the_fourth_iteration)
    with pytest.raises(KeyboardInterrupt):
        train_es_run(es, tmp_path / "cut", log=lambda s: None)
    assert json.loads((tmp_path / "cut" / "status.json").read_text())["state"] == "interrupted"
    monkeypatch.setattr(search, "fly_population", real)
    resumed = train_es_run(es, tmp_path / "cut", resume=True, log=lambda s: None)
    torch.testing.assert_close(PopulationActor(whole.policy).theta(),
                               PopulationActor(resumed.policy).theta(), rtol=0, atol=0)
    assert (tmp_path / "whole" / "evaluations.csv").read_text() \
        .split("\n")[0] == (tmp_path / "cut" / "evaluations.csv").read_text().split("\n")[0]
    w = [r.split(",")[:2] + r.split(",")[4:6] for r in
         (tmp_path / "whole" / "evaluations.csv").read_text().splitlines()]
    c = [r.split(",")[:2] + r.split(",")[4:6] for r in
         (tmp_path / "cut" / "evaluations.csv").read_text().splitlines()]
    assert w == c  # the same curve (wall times aside)


def test_a_resume_may_run_longer_and_nothing_else(tmp_path):
    run = tmp_path / "es"
    base = [sys.executable, "-m", "csc_env.cli.main", "train"]
    r = subprocess.run(base + ["--config", "configs/es_small.yaml", "--set", "iterations=2",
                               "--set", "pairs=1", "--set", "worlds=1", "--set", "eval.worlds=0",
                               "--set", "env_overrides.mission.duration_s=5.0", "--out", str(run),
                               "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    r = subprocess.run(base + ["--resume", str(run), "--set", "sigma=0.5", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode != 0 and "sigma cannot change it" in r.stderr
    r = subprocess.run(base + ["--resume", str(run), "--set", "iterations=3", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "final.json").read_text())["iterations"] == 3


@pytest.mark.parametrize("override, field", [
    ({"sigmaa": 0.1}, "sigmaa"),
    ({"pairs": 0}, "pairs"),
    ({"layers": "body"}, "layers"),
    ({"lr_schedule": "cosine"}, "lr_schedule"),
    ({"pairs": 4096, "worlds": 4}, "16384"),
    ({"init": "no_such_checkpoint"}, "init"),
    ({"env_overrides": {"uav.speed": -1}}, "env_config"),
    ({"eval": {"worlds": 5, "first_world_seed": 2 ** 31 - 2}}, "eval"),
])
def test_config_errors_name_the_field(override, field):
    with pytest.raises(ConfigError) as err:
        _tiny(**override)
    assert field in str(err.value) and "\n" not in str(err.value)


def test_an_action_chunking_checkpoint_is_refused(tmp_path):
    from csc_train.bc.imitation import new_model
    from csc_train.config import load_train_config
    from csc_train.sb3.ppo import save_model

    tc = load_train_config("configs/ppo_small.yaml", overrides={"env_overrides": {
        "env.action_mode": "discrete", "env.n_discrete_actions": 5}})
    model, _ = new_model(tc, seed=0, chunk=3)
    save_model(model, tmp_path / "chunk.zip")
    es = _tiny(init=str(tmp_path / "chunk.zip"))
    with pytest.raises(ConfigError, match="action-chunking"):
        train_es_run(es, tmp_path / "run", log=lambda s: None)


def test_the_shipped_es_configs_start_from_the_shipped_policies():
    small = load_es_config("configs/es_small.yaml")
    assert small.init_path() == shipped_checkpoint("bc_small")
    assert small.load_env_config().n_agents == 8 and 2 * small.pairs * small.worlds == 256
    paper = load_es_config("configs/es_paper.yaml")
    # from the PPO fine-tune, not from learned_paper (which is what this config made of it)
    assert paper.init_path() == shipped_checkpoint("ft_paper")
    assert paper.load_env_config().n_agents == 54 and 2 * paper.pairs * paper.worlds == 64
    # learned_paper is ft_paper's network with other weights: the same layers, other values
    a = PPO.load(shipped_checkpoint("ft_paper"), device="cpu").policy.state_dict()
    b = PPO.load(shipped_checkpoint("learned_paper"), device="cpu").policy.state_dict()
    assert a.keys() == b.keys() and all(a[k].shape == b[k].shape for k in a)
    assert any(not torch.equal(a[k], b[k]) for k in a)
