"""Action chunking of the planner clone (``bc.chunk``): the teacher's planned turn rates as
targets, one categorical head per planned step, and the temporal ensemble the clone flies."""

import json

import numpy as np
import pytest
import torch
from gymnasium import spaces

from csc_baselines import make_policy
from csc_env.config import ConfigError, load_config
from csc_env.core import episode_seeds
from csc_env.experiment.missions import run_missions
from csc_train.bc.config import load_bc_config
from csc_train.bc.imitation import IGNORED, BCArgs, action_targets, collect, fit_actor, new_model, train_bc
from csc_train.config import load_train_config
from csc_train.sb3.policy import SB3Policy

DISCRETE = {"env.obs_window": 11, "env.action_mode": "discrete", "env.n_discrete_actions": 5}


def _tc():
    return load_train_config("configs/ppo_small.yaml", overrides={"env_overrides": DISCRETE})


def test_chunk_targets_by_hand():
    # 5 rates -1, -0.5, 0, 0.5, 1; a step past t_f (NaN) is ignored by the loss
    y = np.array([[-1.0, 0.3, np.nan], [0.5, -0.8, np.nan]], dtype=np.float32)
    got = action_targets(y, spaces.MultiDiscrete([5, 5, 5]))
    np.testing.assert_array_equal(got, [[0, 3, IGNORED], [3, 0, IGNORED]])


def test_planned_turn_rates_start_with_the_action_and_end_at_t_f():
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 5.0})
    from csc_env.core import Simulation

    sim = Simulation(cfg, batch=2, record=False)
    sim.reset(world_seeds=[3, 4], sensor_seeds=[3, 4])
    planner = make_policy("planner", cfg)
    planner.reset(sim, seed=0)
    n = sim.n_steps
    while not sim.done:
        u = planner.act(sim)
        plan = planner.planned_turn_rates(sim, 3)
        assert plan.shape == (2, cfg.n_agents, 3)
        np.testing.assert_array_equal(plan[:, :, 0], u)
        left = n - sim.k  # steps of the mission from this one on
        assert np.isnan(plan[:, :, left:]).all() and not np.isnan(plan[:, :, :left]).any()
        sim.step(u)


def test_collected_chunks_are_the_planners_plans():
    # chunk 1 and chunk 3 fly the same missions; the first column of the chunk labels is the
    # action label, the last steps have NaN past t_f
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 8.0})
    seeds = [episode_seeds(1, e) for e in range(2)]
    obs = {"obs_window": 11, "obs_coarse": 8}
    w, z = [s for s, _ in seeds], [s for _, s in seeds]
    X1, y1, f1 = collect(cfg, obs, make_policy("planner", cfg), w, z)
    X3, y3, f3 = collect(cfg, obs, make_policy("planner", cfg), w, z, chunk=3)
    np.testing.assert_array_equal(X1, X3)
    assert f1 == f3 and y3.shape == (len(y1), 3)
    np.testing.assert_array_equal(y3[:, 0], y1)
    per_step = y3.reshape(-1, 2 * cfg.n_agents, 3)  # (steps, copies x UAVs, 3)
    assert np.isnan(per_step[-1, :, 1:]).all() and np.isnan(per_step[-2, :, 2]).all()
    assert not np.isnan(per_step[:-2]).any()


def test_fit_learns_one_rule_per_head_and_ignores_steps_past_t_f():
    # head j's target: rate +1 (index 4) where input j is positive, else -1 (index 0); a third of
    # head 2's targets are NaN (past t_f) and must not count
    torch.manual_seed(0)
    model, venv = new_model(_tc(), seed=0, chunk=3)
    venv.close()
    assert model.policy.action_space == spaces.MultiDiscrete([5, 5, 5])
    D = model.policy.observation_space.shape[0]
    X = np.random.default_rng(0).uniform(-1, 1, (4000, D)).astype(np.float32)
    y = np.where(X[:, :3] > 0, 1.0, -1.0).astype(np.float32)
    y[::3, 2] = np.nan
    losses = fit_actor(model.policy, X, y, epochs=15, batch_size=256, learning_rate=3e-3, seed=0)
    assert losses[-1] < 0.3 * losses[0]
    pred = model.policy.predict(X[:600], deterministic=True)[0]  # (600, 3) indices
    for j in range(3):
        assert np.mean(pred[:, j] == np.where(X[:600, j] > 0, 4, 0)) > 0.9, j


class _Recorder:
    def __init__(self, inner):
        self.inner, self.flown = inner, []
        self.uses_observations = True
        self.observation_settings = inner.observation_settings

    def reset(self, sim, seed=None):
        self.inner.reset(sim, seed)

    def act(self, sim, obs=None):
        u = self.inner.act(sim, obs)
        self.flown.append(u.copy())
        return u


def test_temporal_ensemble_by_hand():
    # a network that predicts the same chunk everywhere: head 0 logits (3, 0, 0, 0, 0), heads 1
    # and 2 (0, 0, 0, 0, 2.5). Softmax: head 0 gives index 0 0.834 and 0.0415 to the others;
    # heads 1, 2 give index 4 0.7528 and 0.0618 to the others. Step 0 sees head 0 alone -> 0;
    # step 1 heads 0 + 1: index 0 0.834 + 0.0618 = 0.896 > index 4 0.0415 + 0.7528 = 0.794 -> 0;
    # from step 2 on heads 0 + 1 + 2: index 0 0.958 < index 4 1.547 -> 4 (turn rate +u_max)
    model, venv = new_model(_tc(), seed=0, chunk=3)
    venv.close()
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(torch.tensor([3.0, 0, 0, 0, 0] + [0, 0, 0, 0, 2.5] * 2))
    logits = np.array([[3.0, 0, 0, 0, 0], [0, 0, 0, 0, 2.5], [0, 0, 0, 0, 2.5]])
    p = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    expected = [int(np.argmax(p[:min(k, 2) + 1].sum(0))) for k in range(6)]
    assert expected == [0, 0, 4, 4, 4, 4]  # the hand-worked sequence above
    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 6.0})
    pol = SB3Policy(model, name="chunked")
    assert pol.chunk == 3
    rec = _Recorder(pol)
    for _ in range(2):  # a second mission starts its ensemble afresh
        rec.flown.clear()
        run_missions(cfg, rec, world_seeds=[5, 6], record_paths=False)
        u_max = cfg.uav.turn_rate_max_rad_s
        want = np.array([-u_max if e == 0 else u_max for e in expected])[:len(rec.flown)]
        got = np.stack(rec.flown)  # (steps, copies, UAVs)
        assert len(got) == cfg.mission.n_steps
        np.testing.assert_allclose(got, np.broadcast_to(want[:, None, None], got.shape))


@pytest.fixture(scope="module")
def chunked_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bc_chunk") / "bc.zip"
    args = BCArgs(config="configs/ppo_small.yaml", env_overrides=DISCRETE, teacher="planner",
                  episodes=4, copies=2, dagger_rounds=1, dagger_episodes=2, epochs=2, chunk=2,
                  out=str(out), progress=False)
    train_bc(args)
    return out


def test_chunked_clone_flies_as_a_ppo_policy_alone_as_in_a_batch(chunked_run):
    cfg = load_config("configs/small.yaml")
    pol = make_policy(f"ppo:{chunked_run}", cfg)
    assert pol.chunk == 2 and pol.observation == {"obs_window": 11, "obs_coarse": 8}
    assert json.loads(chunked_run.with_suffix(".json").read_text())["chunk"] == 2
    both = [m.f2 for m in run_missions(cfg, pol, world_seeds=[7, 8], record_paths=False).metrics]
    alone = run_missions(cfg, pol, world_seeds=[8], record_paths=False).metrics[0].f2
    assert 0.0 < both[0] < 1.0 and alone == both[1]


def test_chunk_errors(tmp_path):
    with pytest.raises(ConfigError, match="chunk"):
        train_bc(BCArgs(out=str(tmp_path / "x.zip"), progress=False, chunk=0))
    with pytest.raises(ConfigError, match="chunk: 2 needs a teacher that keeps a plan"):
        train_bc(BCArgs(out=str(tmp_path / "x.zip"), progress=False, chunk=2, episodes=1,
                        copies=1, env_overrides=DISCRETE, teacher="greedy"))
    with pytest.raises(ConfigError, match="chunk: 2 needs env.action_mode: discrete"):
        load_bc_config("configs/bc_small.yaml", overrides={"chunk": 2, "env_overrides": {"env.action_mode": "continuous"}})
    with pytest.raises(ConfigError, match="chunk: 3 needs a teacher that keeps a plan"):
        load_bc_config("configs/bc_small.yaml", overrides={"chunk": 3, "teacher": "greedy"})
    with pytest.raises(ConfigError, match="chunk"):
        load_bc_config("configs/bc_small.yaml", overrides={"chunk": 0})


def test_a_replanning_planner_has_no_memory():
    # replan=True: the action at step k is a function of the state at k alone, so a planner
    # that flew the mission and one first asked at step k agree there; the planner that keeps
    # its plan does not (asked first at step k it has no plan and no greedy start)
    from csc_baselines.planner import PlannerPolicy
    from csc_env.core import Simulation

    cfg = load_config("configs/small.yaml", overrides={"mission.duration_s": 12.0})
    base = PlannerPolicy.from_config(cfg)
    args = (base.n_turns, tuple(int(b) for b in base.blocks), base.sweeps, base.first_sweeps,
            base.init_look, base.horizon, base.sweep_every)
    sim = Simulation(cfg, batch=2, record=False)
    sim.reset(world_seeds=[3, 4], sensor_seeds=[3, 4])
    flown, keeping = PlannerPolicy(*args, replan=True), PlannerPolicy(*args)
    flown.reset(sim, seed=0)
    keeping.reset(sim, seed=0)
    differs = False
    while not sim.done:
        u, kept = flown.act(sim), keeping.act(sim)
        if sim.k in (4, 9):
            late = PlannerPolicy(*args, replan=True)
            late.reset(sim, seed=0)
            np.testing.assert_array_equal(late.act(sim), u)
            late_keeping = PlannerPolicy(*args)
            late_keeping.reset(sim, seed=0)
            differs |= not np.array_equal(late_keeping.act(sim), kept)
        sim.step(u)
    assert differs
