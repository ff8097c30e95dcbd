"""PPO fine-tuning of a behaviour clone (train/finetune.py), end to end on tiny budgets.

The clone is the shipped ``bc_small`` (discrete 5 turn rates, 21 x 21 window); the runs fly
``configs/small.yaml`` cut to 10-step missions, one copy, one mission a rollout (80 agent-steps).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from csc_env.config import ConfigError, load_config
from csc_train.shipped import shipped_checkpoint
from csc_train.config import load_train_config

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
CLONE = str(shipped_checkpoint("bc_small"))
ROLLOUT = 80  # 1 copy x 8 UAVs x 10 steps


def _config(tmp_path, warmup=2, rollouts=3, credit="difference", env=None, **finetune):
    tree = {"env_config": SMALL,
            "env_overrides": {"mission.duration_s": 10.0, "env.action_mode": "discrete",
                              "env.n_discrete_actions": 5, "env.obs_window": 21,
                              "env.reward.credit": credit, **(env or {})},
            "n_copies": 1, "total_timesteps": rollouts * ROLLOUT, "seed": 2,
            "checkpoint_every_steps": 10 * ROLLOUT,
            "ppo": {"n_steps": 10, "batch_size": 40, "n_epochs": 2, "learning_rate": 1e-3,
                    "net_arch": [128, 128], "shared_trunk": 1, "reward_scale": 100.0},
            "finetune": {"checkpoint": CLONE, "critic_warmup_updates": warmup, "kl_coef": 0.5,
                         "kl_anneal_fraction": 1.0, **finetune},
            "eval": {"every_steps": 100 * ROLLOUT, "worlds": 2, "first_world_seed": 700}}
    p = tmp_path / "ft.yaml"
    p.write_text(yaml.safe_dump(tree))
    return str(p)


def _train(config, out, **kw):
    from csc_train.sb3.ppo import Args, train

    return train(Args(config=config, out=str(out), progress=False, log=lambda *_: None, **kw))


def _state(path):
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu").policy.state_dict()


def _split(state):
    """(actor, critic) parameter names: the critic's own layers and head are ``mlp_extractor.
    value_net.*`` and ``value_net.*``; everything else (trunk, pi layers, action head) is the
    actor's."""
    critic = [k for k in state if k.startswith(("mlp_extractor.value_net.", "value_net."))]
    return [k for k in state if k not in critic], critic


def test_warmup_leaves_the_actor_as_cloned_and_moves_the_critic(tmp_path):
    """Also: the run keeps the clone's speed normalisation (30 m/s, small.yaml's bound when it
    was trained) though this env's bound is 40 m/s, so its first evaluation is the clone's."""
    from stable_baselines3 import PPO

    from csc_train.sb3.ppo import evaluate_model

    cfg_path = _config(tmp_path, warmup=2, rollouts=2, env={"bounds.speed_m_s": [15.0, 40.0]})
    model = _train(cfg_path, tmp_path / "run")
    tuned_model = PPO.load(model.csc_run_dir / "final.zip", device="cpu")
    assert tuned_model.csc_normalisation == {"speed_max": 30.0}
    clone_model = PPO.load(CLONE, device="cpu")
    assert clone_model.csc_normalisation == {"speed_max": 30.0}
    env_cfg = load_train_config(cfg_path).load_env_config()
    clone_f2 = evaluate_model(clone_model, env_cfg, [700, 701])["f2_mean"]
    clone, tuned = _state(CLONE), _state(model.csc_run_dir / "final.zip")
    actor, critic = _split(clone)
    assert actor and critic
    for k in actor:
        torch.testing.assert_close(tuned[k], clone[k], rtol=0, atol=0)
    assert any(not torch.equal(tuned[k], clone[k]) for k in critic)
    rows = list(csv.DictReader(open(model.csc_run_dir / "evaluations.csv")))
    # the first point is the clone itself, and the actor did not move: the same f2
    assert [int(r["timesteps"]) for r in rows] == [0, 2 * ROLLOUT]
    assert rows[0]["f2_mean"] == rows[1]["f2_mean"]
    assert float(rows[0]["f2_mean"]) == pytest.approx(clone_f2, rel=1e-12)


def test_kl_to_the_clone_is_zero_at_the_start_and_its_weight_anneals(tmp_path):
    from csc_train.sb3.finetune import GuidedPPO, kl_to_clone, start_from_clone
    from csc_train.sb3.networks import policy_kwargs
    from csc_train.sb3.ppo import make_vec_env
    from csc_train.sb3.policy import observation_record

    tc = load_train_config(_config(tmp_path, warmup=0, rollouts=4))
    venv, _ = make_vec_env(tc, seed=0)
    p = tc.ppo
    model = GuidedPPO("MlpPolicy", venv, n_steps=p.n_steps, batch_size=p.batch_size, seed=0,
                      device="cpu", kl_coef=0.5, kl_anneal_timesteps=4 * ROLLOUT,
                      policy_kwargs=policy_kwargs(p.net_arch, p.activation, p.log_std_init,
                                                  p.shared_trunk))
    from stable_baselines3 import PPO

    model.csc_normalisation = PPO.load(CLONE, device="cpu").csc_normalisation
    start_from_clone(model, tc.finetune_checkpoint_path(),
                     observation_record(tc.load_env_config())[0])
    obs = torch.as_tensor(venv.reset())
    with torch.no_grad():
        kl = kl_to_clone(model.guide_policy.get_distribution(obs), model.policy.get_distribution(obs))
    assert kl.shape == (venv.num_envs,)
    torch.testing.assert_close(kl, torch.zeros_like(kl), rtol=0, atol=0)
    # a moved policy is a positive distance away
    with torch.no_grad():
        model.policy.action_net.bias += torch.tensor([1.0, 0.0, 0.0, 0.0, -1.0])
        kl = kl_to_clone(model.guide_policy.get_distribution(obs), model.policy.get_distribution(obs))
    assert (kl > 0).all()
    assert [model.kl_weight(t) for t in (0, ROLLOUT, 2 * ROLLOUT, 4 * ROLLOUT, 5 * ROLLOUT)] == \
        [0.5, 0.375, 0.25, 0.0, 0.0]
    venv.close()


def test_finetune_trains_end_to_end_and_flies_as_a_ppo_policy(tmp_path):
    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions

    cfg_path = _config(tmp_path, warmup=1, rollouts=3)
    model = _train(cfg_path, tmp_path / "run")
    run = model.csc_run_dir
    clone, tuned = _state(CLONE), _state(run / "final.zip")
    actor, _ = _split(clone)
    assert any(not torch.equal(tuned[k], clone[k]) for k in actor)  # the actor moved after warm-up
    progress = list(csv.DictReader(open(run / "progress.csv")))
    assert [r["train/critic_warmup"] for r in progress if r["train/critic_warmup"]] == ["1", "0"]
    kls = [float(r["train/clone_kl"]) for r in progress if r.get("train/clone_kl")]
    assert len(kls) == 1 and kls[0] >= 0  # after the warm-up: the KL term was on
    env_cfg = load_train_config(cfg_path).load_env_config()
    pol = make_policy(f"ppo:{run / 'final.zip'}", env_cfg)
    res = run_missions(env_cfg, pol, world_seeds=[0, 1], record_paths=False)
    assert all(0 < m.f2 < 1 for m in res.metrics)


def test_resume_keeps_the_schedule_and_the_clone(tmp_path):
    from stable_baselines3 import PPO

    from csc_train.sb3.ppo import Args, train

    _train(_config(tmp_path, warmup=1, rollouts=2), tmp_path / "run")

    model = train(Args(resume=str(tmp_path / "run"), total_steps=3 * ROLLOUT, progress=False,
                       log=lambda *_: None))
    assert model.num_timesteps == 3 * ROLLOUT
    # checkpoints/last.zip is written at the end of a rollout, before that rollout's update: the
    # first leg's holds 1 update (the warm-up) and the count that goes with its weights; the
    # resumed leg adds one
    assert type(model).__name__ == "GuidedPPO" and model.guided_updates == 2
    assert not model.in_warmup() and model.kl_anneal_timesteps == 2 * ROLLOUT
    assert model.guide_policy is not None
    assert PPO.load(tmp_path / "run" / "final.zip", device="cpu").num_timesteps == 3 * ROLLOUT


@pytest.mark.parametrize("finetune,words", [
    ({"checkpoint": "/nonexistent/clone.zip"}, ["finetune.checkpoint", "not found"]),
    ({"kl_anneal_fraction": 0.0}, ["finetune.kl_anneal_fraction"]),
    ({"critic_warmup_updates": -1}, ["finetune.critic_warmup_updates"]),
    ({"kl_coef": -0.1}, ["finetune.kl_coef"]),
    ({"klcoef": 1.0}, ["finetune.klcoef", "unknown key"]),
])
def test_bad_finetune_settings_name_the_field(tmp_path, finetune, words):
    with pytest.raises(ConfigError) as err:
        load_train_config(_config(tmp_path, **finetune))
    for w in words:
        assert w in str(err.value)


def test_a_clone_with_another_normalisation_is_refused(tmp_path):
    from csc_train.sb3.finetune import GuidedPPO, start_from_clone
    from csc_train.sb3.ppo import make_vec_env

    tc = load_train_config(_config(tmp_path))
    venv, _ = make_vec_env(tc, seed=0)
    model = GuidedPPO("MlpPolicy", venv, n_steps=10, batch_size=40, device="cpu")
    model.csc_normalisation = {"speed_max": 75.0}
    with pytest.raises(ConfigError, match="finetune.checkpoint: .*normalises observations"):
        start_from_clone(model, tc.finetune_checkpoint_path(), {"obs_window": 21, "obs_coarse": 8})
    venv.close()


def test_a_clone_with_another_observation_is_refused_before_training(tmp_path):
    tree = yaml.safe_load(open(_config(tmp_path)))
    tree["env_overrides"]["env.obs_window"] = 11
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(tree))
    with pytest.raises(ConfigError, match="finetune.checkpoint: .*observations of shape"):
        _train(str(p), tmp_path / "run")


def test_shipped_finetune_configs_load():
    for name, credit in (("ppo_ft_paper", "difference"), ("ppo_ft_paper_team", "team")):
        tc = load_train_config(ROOT / "configs" / f"{name}.yaml")
        # the greedy clone (configs/bc_paper.yaml), shipped under its own name: learned_paper is
        # what the fine-tuning made of it
        assert tc.finetune_checkpoint_path() == shipped_checkpoint("bc_paper")
        env = tc.load_env_config()
        assert env.env.reward.credit == credit and env.n_agents == 54
        assert env.env.action_mode == "discrete" and env.env.obs_window == 21
        assert tc.eval.first_world_seed == 10000
    tc = load_train_config(ROOT / "configs" / "ppo_ft_small.yaml")
    assert tc.finetune_checkpoint_path() == shipped_checkpoint("bc_small")
    env = tc.load_env_config()
    assert env.env.reward.credit == "difference" and env.n_agents == 8 and env.env.obs_window == 21
    assert np.isclose(load_config(ROOT / "configs" / "paper.yaml").env.reward.team_credit, 1.0)
