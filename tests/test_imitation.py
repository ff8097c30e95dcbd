"""Behaviour cloning of the greedy planner (train/imitation.py), on tiny budgets."""

import json

import numpy as np
import pytest
import torch

from csc_baselines import make_policy
from csc_env.config import ConfigError, load_config
from csc_env.core import STREAM_SEED_FLOOR, Simulation, episode_seeds
from csc_env.envs.observation import observation_builder_for
from csc_train.bc.imitation import (BCArgs, LabelStore, _actor_out, action_targets, collect, fit_actor,
                                    new_model, train_bc)
from csc_train.config import load_train_config
from csc_train.sb3.policy import SB3Policy


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bc") / "bc.zip"
    args = BCArgs(config="configs/ppo_small.yaml", episodes=4, copies=2, dagger_rounds=1,
                  dagger_episodes=2, epochs=3, out=str(out), progress=False)
    model = train_bc(args)
    return args, model, out


def test_recorded_observations_are_the_policys_own(tiny_run):
    # the observation recorded for the student is exactly what SB3Policy builds when it flies
    # the same state, and the label is the teacher's turn rate over psi_dot_max
    _, model, _ = tiny_run
    cfg = load_config("configs/small.yaml")
    student = SB3Policy(model)
    seeds = [episode_seeds(1, e) for e in range(2)]
    X, y, _ = collect(cfg, model.csc_observation, make_policy("greedy", cfg),
                      [w for w, _ in seeds], [z for _, z in seeds])
    sim = Simulation(cfg, batch=2, record=False)
    sim.reset(world_seeds=[w for w, _ in seeds], sensor_seeds=[z for _, z in seeds])
    obs0 = observation_builder_for(sim, student.observation_settings(cfg)).build()
    u0 = make_policy("greedy", cfg).act(sim)
    n0 = sim.batch * sim.n_agents
    assert X.shape == (sim.n_steps * n0, student.obs_size)
    np.testing.assert_array_equal(X[:n0], obs0.reshape(n0, -1).astype(np.float32))
    np.testing.assert_array_equal(y[:n0], (u0 / 0.3).reshape(-1).astype(np.float32))
    assert set(np.unique(y)) <= {-1.0, -0.5, 0.0, 0.5, 1.0}  # 5 turn rates (or a fallback)


def test_extras_are_appended_to_each_recorded_observation(tiny_run):
    # collect(extras=...): the columns extras(sim, teacher actions) gives at each step follow the
    # observation of the same agent-step, the observations and labels otherwise as without it
    _, model, _ = tiny_run
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 5.0})
    seeds = [episode_seeds(2, e) for e in range(2)]
    w, z = [w for w, _ in seeds], [z for _, z in seeds]
    steps = []

    def extras(sim, u):
        steps.append(sim.k)
        return np.stack([3.0 * u, np.full(u.shape, float(sim.k))], axis=-1)

    X, y, _ = collect(cfg, model.csc_observation, make_policy("greedy", cfg), w, z,
                      keep=0.5, rng=np.random.default_rng(4), extras=extras)
    X0, y0, _ = collect(cfg, model.csc_observation, make_policy("greedy", cfg), w, z,
                        keep=0.5, rng=np.random.default_rng(4))
    assert steps == list(range(5))
    np.testing.assert_array_equal(X[:, :-2], X0)
    np.testing.assert_array_equal(y, y0)
    np.testing.assert_allclose(X[:, -2], 3.0 * 0.3 * y, rtol=1e-6)  # the teacher's rate, x 3
    assert set(np.unique(X[:, -1])) == {0.0, 1.0, 2.0, 3.0, 4.0}


def test_training_worlds_are_held_out():
    for e in range(50):
        w, _ = episode_seeds(1, e)
        assert w >= STREAM_SEED_FLOOR  # never 0..29 nor 1000..1029


def _untrained_and_inputs(tc):
    """An untrained model of ``tc`` (torch seed 0) and 4000 uniform inputs in [-1, 1]."""
    torch.manual_seed(0)
    model, venv = new_model(tc, seed=0)
    venv.close()
    D = model.policy.observation_space.shape[0]
    return model, np.random.default_rng(0).uniform(-1, 1, (4000, D)).astype(np.float32)


def test_label_store_holds_the_rounds_in_order_once():
    # the rows of every round, in the order added, as one concatenation would give them, but
    # as views of one pair of arrays: a round's fit copies none of the earlier labels; more rows
    # than the capacity grow it (by a quarter, at least to the rows held) and keep every row
    store = LabelStore(7)
    X1, y1 = np.arange(6, dtype=np.float32).reshape(3, 2), np.array([.1, .2, .3], np.float32)
    X2, y2 = np.array([[6, 7], [8, 9]], np.float32), np.array([.4, .5], np.float32)
    store.add(X1, y1)
    X, y = store.arrays()
    assert X.tolist() == [[0, 1], [2, 3], [4, 5]] and len(y) == 3
    store.add(X2, y2)
    X, y = store.arrays()
    assert X.tolist() == [[0, 1], [2, 3], [4, 5], [6, 7], [8, 9]]
    assert y.tolist() == pytest.approx([.1, .2, .3, .4, .5])
    assert X.dtype == np.float32 and np.shares_memory(X, store.X) and X.flags.c_contiguous
    # past the capacity: it grows to the rows held
    store.add(np.full((3, 2), 10, np.float32), np.full(3, .6, np.float32))
    X, y = store.arrays()
    assert store.capacity == 8
    assert X.tolist() == [[0, 1], [2, 3], [4, 5], [6, 7], [8, 9]] + [[10, 10]] * 3
    assert y.tolist() == pytest.approx([.1, .2, .3, .4, .5, .6, .6, .6])
    store.add(np.zeros((1, 2), np.float32), np.zeros(1, np.float32))  # by a quarter: 8 -> 10
    assert store.capacity == 10 and store.arrays()[0].tolist()[:2] == [[0, 1], [2, 3]]
    with pytest.raises(ValueError, match="2 observations and 1 targets"):
        store.add(np.zeros((2, 2), np.float32), np.zeros(1, np.float32))
    chunks = LabelStore(4)  # targets of several planned steps: (n, chunk)
    chunks.add(np.zeros((2, 3), np.float32), np.full((2, 2), np.nan, np.float32))
    assert chunks.arrays()[1].shape == (2, 2)
    with pytest.raises(ValueError, match="no rows"):
        LabelStore(3).arrays()


def test_fit_lowers_the_loss_and_learns_a_rule():
    # a rule the actor can represent: target = sign of the first observation entry; after
    # fitting, the MSE is far below the targets' variance (a constant predictor's MSE)
    tc = load_train_config("configs/ppo_small.yaml")
    model, X = _untrained_and_inputs(tc)
    y = np.sign(X[:, 0]).astype(np.float32) * 0.5
    losses = fit_actor(model.policy, X, y, epochs=15, batch_size=256, learning_rate=3e-3, seed=0)
    assert losses[-1] < 0.2 * y.var()
    assert losses[-1] < losses[0]


def test_checkpoint_flies_as_ppo_policy_and_records_observation(tiny_run):
    args, _, out = tiny_run
    cfg = load_config("configs/small.yaml")
    pol = make_policy(f"ppo:{out}", cfg)
    assert pol.observation == {"obs_window": 11, "obs_coarse": 8}  # from ppo_small.yaml
    from csc_env.experiment.missions import run_missions

    res = run_missions(cfg, pol, world_seeds=[0], record_paths=False)
    assert 0.0 < res.metrics[0].f2 < 1.0
    rec = json.loads(out.with_suffix(".json").read_text())
    assert [r["flown_by"] for r in rec["rounds"]] == ["teacher", "student"]
    assert rec["rounds"][0]["samples"] == 4 * 60 * 8
    assert rec["rounds"][1]["samples"] == 6 * 60 * 8  # aggregated (DAgger)
    # the paper region too (observation size does not depend on the grid)
    paper = load_config("configs/paper.yaml", overrides={"mission.duration_s": 3.0})
    assert 0.0 <= run_missions(paper, make_policy(f"ppo:{out}", paper),
                               world_seeds=[0], record_paths=False).metrics[0].f2 < 1.0


def test_ppo_fine_tunes_the_checkpoint(tiny_run):
    from stable_baselines3 import PPO

    from csc_train.sb3.ppo import make_vec_env

    _, _, out = tiny_run
    tc = load_train_config("configs/ppo_small.yaml", overrides={"n_copies": 2,
                                                               "ppo.batch_size": 480})
    venv, _ = make_vec_env(tc, seed=3)
    model = PPO.load(str(out), env=venv, device="cpu", batch_size=480)
    before = [p.detach().clone() for p in model.policy.action_net.parameters()]
    # two rollouts of 2 copies x 8 UAVs x 60 steps (the linear lr schedule is 0 after the last)
    model.learn(total_timesteps=2 * 2 * 8 * 60)
    after = list(model.policy.action_net.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before))
    assert model.csc_observation == {"obs_window": 11, "obs_coarse": 8}
    venv.close()


@pytest.mark.parametrize("kwargs, field", [({"episodes": 0}, "episodes"),
                                           ({"dagger_rounds": -1}, "dagger_rounds"),
                                           ({"learning_rate": 0.0}, "learning_rate"),
                                           ({"keep_fraction": (0.0,)}, "keep_fraction")])
def test_bad_arguments(kwargs, field, tmp_path):
    with pytest.raises(ConfigError, match=field):
        train_bc(BCArgs(out=str(tmp_path / "x.zip"), progress=False, **kwargs))


def test_discrete_targets_by_hand():
    from gymnasium import spaces

    y = np.array([-1.0, -0.5, 0.0, 0.5, 1.0, 0.3, -0.8], dtype=np.float32)
    # 5 rates -1, -0.5, 0, 0.5, 1: nearest index; 0.3 -> 0.5 (index 3), -0.8 -> -1 (index 0)
    np.testing.assert_array_equal(action_targets(y, spaces.Discrete(5)), [0, 1, 2, 3, 4, 3, 0])
    np.testing.assert_array_equal(action_targets(y, spaces.Box(-1, 1, (1,))), y)


def test_soft_targets_fit_a_distribution_and_one_hot_ones_are_the_labels():
    # fit_actor(probs=...): one-hot targets give the hard labels' fit to the last digit; soft
    # targets (0.7, 0.2, 0.1, 0, 0) where the first input is positive, reversed elsewhere, are
    # learned as distributions (softmax of the logits near them), not as their argmax
    tc = load_train_config("configs/ppo_small.yaml",
                           overrides={"env_overrides": {"env.obs_window": 11,
                                                        "env.action_mode": "discrete"}})
    (a, X), (b, _), (model, _) = (_untrained_and_inputs(tc) for _ in range(3))  # equal models
    y = np.where(X[:, 0] > 0, 1.0, -1.0).astype(np.float32)
    la = fit_actor(a.policy, X, y, 2, 256, 3e-3, seed=0)
    lb = fit_actor(b.policy, X, None, 2, 256, 3e-3, seed=0,
                   probs=np.eye(5)[action_targets(y, a.policy.action_space)])
    np.testing.assert_allclose(la, lb, rtol=1e-6)
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters()):
        torch.testing.assert_close(pa, pb, rtol=1e-5, atol=1e-6)
    want = np.where(X[:, :1] > 0, [0.7, 0.2, 0.1, 0.0, 0.0], [0.0, 0.0, 0.1, 0.2, 0.7])
    fit_actor(model.policy, X, None, 30, 256, 3e-3, seed=0, probs=want)
    with torch.no_grad():
        got = torch.softmax(_actor_out(model.policy, torch.as_tensor(X[:500])), -1).numpy()
    assert np.abs(got - want[:500]).mean() < 0.05
    with pytest.raises(ValueError, match=r"probs must be \(10, n_actions\)"):
        fit_actor(model.policy, X[:10], None, 1, 256, 3e-3, seed=0, probs=np.ones((10, 3)) / 3)


def test_discrete_head_learns_a_rule_and_flies(tmp_path):
    # cross-entropy on a categorical head: target index 4 (u = +1) where the first input is
    # positive, 0 (u = -1) elsewhere; the argmax then reproduces the rule on most samples
    tc = load_train_config("configs/ppo_small.yaml",
                           overrides={"env_overrides": {"env.obs_window": 11,
                                                        "env.action_mode": "discrete"}})
    model, X = _untrained_and_inputs(tc)
    y = np.where(X[:, 0] > 0, 1.0, -1.0).astype(np.float32)
    losses = fit_actor(model.policy, X, y, epochs=15, batch_size=256, learning_rate=3e-3, seed=0)
    assert losses[-1] < 0.3 * losses[0]
    pred = model.policy.predict(X[:500], deterministic=True)[0]
    assert np.mean(pred == np.where(X[:500, 0] > 0, 4, 0)) > 0.9
    # end to end with the discrete override: the checkpoint flies through ppo:PATH
    out = tmp_path / "bc_d.zip"
    train_bc(BCArgs(episodes=2, copies=2, dagger_rounds=0, epochs=1, out=str(out),
                    progress=False, env_overrides={"env.action_mode": "discrete"}))
    cfg = load_config("configs/small.yaml")
    pol = make_policy(f"ppo:{out}", cfg)
    from csc_env.experiment.missions import run_missions

    assert 0.0 < run_missions(cfg, pol, world_seeds=[0], record_paths=False).metrics[0].f2 < 1.0


def test_planner_teacher_labels_are_its_own_actions():
    # the planner keeps plans between steps; flown by collect it labels every step with the turn
    # rate it flies when it flies the mission itself (mission runner, SimView)
    from csc_env.experiment.missions import run_missions

    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 8.0})
    seeds = [episode_seeds(1, e) for e in range(2)]
    obs = {"obs_window": 11, "obs_coarse": 8}
    _, y, f2 = collect(cfg, obs, make_policy("planner", cfg), [w for w, _ in seeds],
                       [z for _, z in seeds])
    flown = []

    class Recorder:
        def __init__(self):
            self.inner = make_policy("planner", cfg)
            self.uses_observations = False

        def reset(self, sim, seed=None):
            self.inner.reset(sim, seed)

        def act(self, sim, obs=None):
            u = self.inner.act(sim)
            flown.append(u.copy())
            return u

    res = run_missions(cfg, Recorder(), world_seeds=[w for w, _ in seeds],
                       sensor_seeds=[z for _, z in seeds], record_paths=False)
    np.testing.assert_array_equal(y, (np.stack(flown) / 0.3).reshape(-1).astype(np.float32))
    assert f2 == [m.f2 for m in res.metrics]


def _round_0_flown_by(init, args):
    """Check that round 0 of ``args`` (seed 1, 10 s missions) was the checkpoint ``init`` flying
    the first two training worlds of the stream; returns the config of those missions."""
    from csc_env.experiment.missions import run_missions

    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 10.0})
    seeds = [episode_seeds(1, e) for e in range(2)]
    res = run_missions(cfg, make_policy(f"ppo:{init}", cfg), world_seeds=[w for w, _ in seeds],
                       sensor_seeds=[z for _, z in seeds], record_paths=False)
    assert args.log[0]["f2_flown_mean"] == pytest.approx(np.mean([m.f2 for m in res.metrics]),
                                                         rel=1e-12)
    return cfg


def test_expert_iteration_starts_from_init_and_the_student_flies_every_round(tmp_path):
    """init + teacher planner-seeded:student: the student (the init checkpoint at first) flies
    round 0 too, its labels come from the planner seeded by it, and the result keeps the init's
    network and observation."""
    from csc_env.experiment.missions import run_missions
    from csc_train.shipped import shipped_checkpoint

    init = shipped_checkpoint("learned_small")
    overrides = {"env.action_mode": "discrete", "env.n_discrete_actions": 5,
                 "env.obs_window": 21, "mission.duration_s": 10.0}
    out = tmp_path / "exit.zip"
    args = BCArgs(config="configs/ppo_small.yaml", env_overrides=overrides,
                  teacher="planner-seeded:student", init=str(init), episodes=2, copies=2,
                  dagger_rounds=1, dagger_episodes=2, epochs=1, learning_rate=3e-4,
                  out=str(out), progress=False)
    model = train_bc(args)
    assert [r["flown_by"] for r in args.log] == ["student", "student"]
    # round 0 is the init checkpoint flying the first two training worlds of the stream
    cfg = _round_0_flown_by(init, args)
    # the refit moves the student from its start, and keeps its network and observation
    start = make_policy(f"ppo:{init}", cfg)
    assert model.csc_observation == {"obs_window": 21, "obs_coarse": 8}
    assert any(not torch.equal(a, b) for a, b in zip(model.policy.parameters(),
                                                     start.policy.parameters()))
    assert 0.0 < run_missions(cfg, make_policy(f"ppo:{out}", cfg), world_seeds=[0],
                              record_paths=False).metrics[0].f2 < 1.0


def test_shipped_stronger_teacher_recipe_is_the_small_world_with_the_teachers_search():
    """configs/bc_exit_small_targets.yaml (the shipped learned_small's recipe): from
    exit_small_r16, its teacher's world is configs/small.yaml with only the planner's belief,
    passes, search interval and reseed changed."""
    from csc_train.bc.config import load_bc_config

    bc = load_bc_config("configs/bc_exit_small_targets.yaml")
    assert bc.teacher == "planner-seeded:student" and bc.init_path().name == "exit_small_r16.zip"
    assert bc.keep_fraction == [1.0] and bc.dagger_rounds == 7 and bc.dagger_episodes == 128
    teacher = load_config(bc.path(bc.data_configs[0]))
    small = load_config("configs/small.yaml")
    changed = {"planner_belief": "targets", "planner_sweeps": 3, "planner_sweep_every": 1,
               "planner_reseed": 2}
    assert {k: getattr(teacher.controller, k) for k in changed} == changed
    assert teacher.controller.model_copy(update={k: getattr(small.controller, k) for k in changed}) \
        == small.controller
    assert teacher.model_copy(update={"controller": small.controller}) == small


def test_expert_iteration_config_errors(tmp_path):
    from csc_train.bc.config import load_bc_config

    with pytest.raises(ConfigError, match="planner-seeded:student needs bc.init"):
        train_bc(BCArgs(teacher="planner-seeded:student", out=str(tmp_path / "x.zip"),
                        progress=False))
    with pytest.raises(ConfigError, match="init: no checkpoint 'nowhere.zip'"):
        load_bc_config("configs/bc_exit_small.yaml", overrides={"init": "nowhere.zip"})
    with pytest.raises(ConfigError, match="which needs init"):
        load_bc_config("configs/bc_small.yaml", overrides={"teacher": "planner-seeded:student"})
    with pytest.raises(ConfigError, match="bc.chunk is 2"):
        train_bc(BCArgs(teacher="planner", init="train/checkpoints/learned_small.zip", chunk=2,
                        env_overrides={"env.action_mode": "discrete"},
                        out=str(tmp_path / "y.zip"), progress=False))
    bc = load_bc_config("configs/bc_exit_small.yaml")
    assert bc.teacher == "planner-seeded:student" and bc.init_path().name == "es_small.zip"


def test_widened_head_keeps_every_action_and_its_rows_by_hand(tmp_path):
    """widen_actions 5 -> 9: old rate j is new rate 2 j with its own row; the rate between
    j and j + 1 has the mean of their rows less the margin in its bias, so the largest logit
    (the action flown) stays the old one on every observation and the missions are identical."""
    from stable_baselines3 import PPO

    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.widen import widen_actions
    from csc_train.shipped import shipped_checkpoint

    path = shipped_checkpoint("learned_small")
    model = PPO.load(str(path), device="cpu")
    w0, b0 = model.policy.action_net.weight.detach().clone(), model.policy.action_net.bias.detach().clone()
    assert widen_actions(model, 9, margin=0.5)
    w, b = model.policy.action_net.weight.detach(), model.policy.action_net.bias.detach()
    assert w.shape == (9, w0.shape[1]) and model.action_space.n == 9
    assert torch.equal(w[4], w0[2]) and torch.equal(b[8], b0[4])
    torch.testing.assert_close(w[3], 0.5 * (w0[1] + w0[2]))
    torch.testing.assert_close(b[3], 0.5 * (b0[1] + b0[2]) - 0.5)
    model.save(tmp_path / "w9.zip")
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 20.0})
    old, new = make_policy(f"ppo:{path}", cfg), make_policy(f"ppo:{tmp_path / 'w9.zip'}", cfg)
    assert new.policy.action_space.n == 9
    a = run_missions(cfg, old, world_seeds=[3, 4], record_paths=False)
    c = run_missions(cfg, new, world_seeds=[3, 4], record_paths=False)
    assert [m.f2 for m in a.metrics] == [m.f2 for m in c.metrics]
    # the finer rates are real actions: -0.75 (new index 1) is the target of a label -0.75
    assert action_targets(np.array([-0.75, 0.25, 1.0]), new.policy.action_space).tolist() == [1, 5, 8]
    assert not widen_actions(model, 9)  # already 9: nothing to do


def test_widen_actions_errors(tmp_path):
    from stable_baselines3 import PPO

    from csc_train.bc.config import load_bc_config
    from csc_train.sb3.widen import widen_actions
    from csc_train.shipped import shipped_checkpoint

    model = PPO.load(str(shipped_checkpoint("learned_small")), device="cpu")
    for n in (7, 4, 10):  # 5 rates are not among 7 or 10, and 4 would remove rates
        with pytest.raises(ConfigError, match=f"{n} evenly spaced turn rates do not contain"):
            widen_actions(model, n)
    with pytest.raises(ConfigError, match="margin must be > 0"):
        widen_actions(model, 9, margin=0.0)
    with pytest.raises(ConfigError, match="widen_actions widens the checkpoint .* needs init"):
        load_bc_config("configs/bc_small.yaml", overrides={"widen_actions": 9})
    with pytest.raises(ConfigError, match="widen_actions"):
        load_bc_config("configs/bc_exit_small.yaml", overrides={"widen_actions": 2})
    with pytest.raises(ConfigError, match="needs bc.init"):
        train_bc(BCArgs(widen_actions=9, out=str(tmp_path / "x.zip"), progress=False))


def test_expert_iteration_with_a_widened_head_fits_the_finer_rates(tmp_path):
    """widen_actions: 9 with a 9-rate teacher: round 0 is flown by the unchanged init (the same
    missions as the 5-rate checkpoint), and the refit student has a 9-rate head."""
    from csc_train.shipped import shipped_checkpoint

    init = shipped_checkpoint("learned_small")
    overrides = {"env.action_mode": "discrete", "env.n_discrete_actions": 9, "env.obs_window": 21,
                 "mission.duration_s": 10.0, "controller.planner_turns": 9}
    args = BCArgs(config="configs/ppo_small.yaml", env_overrides=overrides,
                  teacher="planner-seeded:student", init=str(init), widen_actions=9, episodes=2,
                  copies=2, dagger_rounds=0, epochs=2, learning_rate=3e-4,
                  out=str(tmp_path / "w.zip"), progress=False)
    model = train_bc(args)
    cfg = _round_0_flown_by(init, args)
    assert model.action_space.n == 9 and args.log[0]["loss_last"] < args.log[0]["loss_first"]
    flown = make_policy(f"ppo:{tmp_path / 'w.zip'}", cfg)
    assert flown.policy.action_space.n == 9


def test_widened_layers_compute_the_same_and_the_new_units_learn(tmp_path):
    """widen_hidden [128, 128] -> [192, 160]: the old weights keep their place, the layers above
    read the new units with weight 0 (actor and critic outputs equal on any input, missions
    identical), the saved zip rebuilds the wider network, and a fit moves the new units'
    outgoing weights off zero."""
    from stable_baselines3 import PPO

    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.widen import widen_hidden
    from csc_train.shipped import shipped_checkpoint

    path = shipped_checkpoint("es_small")  # [128, 128]
    model, ref = (PPO.load(str(path), device="cpu") for _ in range(2))
    assert widen_hidden(model, [192, 160], seed=3)
    p, q = model.policy, ref.policy
    first, first0 = p.features_extractor.net[0], q.features_extractor.net[0]
    assert first.weight.shape == (192, 1834) and torch.equal(first.weight[:128], first0.weight)
    assert p.mlp_extractor.policy_net[0].weight.shape == (160, 192)
    assert torch.count_nonzero(p.mlp_extractor.policy_net[0].weight[:, 128:]) == 0
    assert torch.count_nonzero(p.action_net.weight[:, 128:]) == 0
    assert torch.count_nonzero(first.weight[128:]) > 0  # the new units do compute something
    x = torch.randn(64, 1834)
    with torch.no_grad():
        torch.testing.assert_close(p.predict_values(x), q.predict_values(x), rtol=0, atol=1e-6)
        torch.testing.assert_close(p.get_distribution(x).distribution.logits,
                                   q.get_distribution(x).distribution.logits, rtol=0, atol=1e-6)
    model.save(tmp_path / "wide.zip")
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 20.0})
    new = make_policy(f"ppo:{tmp_path / 'wide.zip'}", cfg)
    assert new.policy.mlp_extractor.policy_net[0].weight.shape == (160, 192)
    a = run_missions(cfg, make_policy(f"ppo:{path}", cfg), world_seeds=[5, 6], record_paths=False)
    b = run_missions(cfg, new, world_seeds=[5, 6], record_paths=False)
    assert [m.f2 for m in a.metrics] == [m.f2 for m in b.metrics]
    X = np.random.default_rng(0).normal(size=(256, 1834)).astype(np.float32)
    fit_actor(model.policy, X, np.zeros(256), 2, 64, 1e-3, 0)
    assert torch.count_nonzero(model.policy.action_net.weight[:, 128:]) > 0
    assert not widen_hidden(model, [192, 160])
    for bad, word in [([256], "1 widths"), ([64, 128], "would narrow")]:
        with pytest.raises(ConfigError, match=word):
            widen_hidden(model, bad)
    with pytest.raises(ConfigError, match="widen_layers widens the checkpoint .* needs init"):
        from csc_train.bc.config import load_bc_config
        load_bc_config("configs/bc_small.yaml", overrides={"widen_layers": [256, 256]})
