"""The batched SB3 adapter against the PettingZoo env, and the SuperSuit path's seeding."""

import numpy as np
import pytest

import csc_env
from csc_env.config import load_config
from csc_env.core import episode_seeds
from csc_env.core.simulation import STREAM_SEED_FLOOR
from csc_train.sb3.vec_env import CSCVecEnv, action_to_unit

CFG = "configs/small.yaml"


def _actions(rng, n):
    return rng.uniform(-1.2, 1.2, size=(n, 1)).astype(np.float32)  # beyond [-1, 1]: clipped


def test_copy0_equals_env_with_same_seed_obs_rewards_and_next_episode():
    """Copy 0 of an adapter seeded s flies what the env reset with seed=s flies, two episodes."""
    venv = CSCVecEnv(CFG, n_copies=3, seed=7)
    env = csc_env.parallel_env(CFG)
    N = venv.n_agents
    obs = venv.reset()
    eobs, _ = env.reset(seed=7)
    rng = np.random.default_rng(0)
    T = venv.sim.n_steps
    for episode in range(2):
        np.testing.assert_array_equal(obs[:N], np.stack([eobs[a] for a in env.possible_agents]))
        assert env.world_seed == venv.sim.world_seeds[0] == episode_seeds(7, episode)[0]
        for k in range(T):
            act = _actions(rng, venv.num_envs)
            obs, rew, done, infos = venv.step(act)
            eobs, erew, _, etrunc, einfos = env.step(
                {a: act[i] for i, a in enumerate(env.possible_agents)})
            np.testing.assert_allclose(rew[:N], [erew[a] for a in env.possible_agents], rtol=1e-6,
                                       atol=1e-12)
            assert done.all() == (k == T - 1) == all(etrunc.values())
        # the terminal observation is the env's last observation; obs is the next episode's
        term = np.stack([infos[i]["terminal_observation"] for i in range(N)])
        np.testing.assert_array_equal(term, np.stack([eobs[a] for a in env.possible_agents]))
        m = env.metrics
        ep = infos[0]["episode"]
        assert ep["f2"] == pytest.approx(m["f2"], rel=1e-9)
        assert ep["detections"] == m["detected_sighting"]
        eobs, _ = env.reset()  # next episode of the stream


def test_truncation_flags_autoreset_and_episode_stats():
    venv = CSCVecEnv(CFG, n_copies=2, seed=1)
    venv.reset()
    T, n = venv.sim.n_steps, venv.num_envs
    zero = np.zeros((n, 1), dtype=np.float32)
    returns = np.zeros(n)
    for k in range(T - 1):
        obs, rew, done, infos = venv.step(zero)
        returns += rew
        assert not done.any() and all(i == {} for i in infos)
    f2 = [venv.sim.metrics(b).f2 for b in range(2)]  # before the last step: not yet final
    obs, rew, done, infos = venv.step(zero)
    returns += rew
    assert done.all() and done.dtype == bool
    for e, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == venv.observation_space.shape
        assert info["episode"]["l"] == T
        assert info["episode"]["r"] == pytest.approx(returns[e], rel=1e-5)
    # auto-reset: a new episode, time back to t = 0, new worlds
    assert venv.sim.k == 0 and venv.episode == 1
    assert venv.sim.world_seeds == [episode_seeds(1, 1, copy=c)[0] for c in range(2)]
    np.testing.assert_allclose(obs.reshape(2, venv.n_agents, -1)[..., -1], 1.0)  # remaining time
    # with team credit, an agent's return is its team's q_Si and one agent per team sums to f2
    lay = venv.sim.layout
    first = [int(np.flatnonzero(lay.team_of_agent == t)[0]) for t in range(lay.n_teams)]
    for b in range(2):
        f2_b = infos[b * venv.n_agents]["episode"]["f2"]
        assert sum(infos[b * venv.n_agents + i]["episode"]["r"] for i in first) == \
            pytest.approx(f2_b, rel=1e-5)
        assert f2_b > f2[b] > 0


def test_seeding_copies_differ_same_seed_same_and_held_out():
    a = CSCVecEnv(CFG, n_copies=4, seed=3)
    b = CSCVecEnv(CFG, n_copies=4, seed=3)
    c = CSCVecEnv(CFG, n_copies=4, seed=4)
    oa, ob, oc = a.reset(), b.reset(), c.reset()
    np.testing.assert_array_equal(oa, ob)
    assert len(set(a.sim.world_seeds)) == 4 and len(set(a.sim.sensor_seeds)) == 4
    assert not set(a.sim.world_seeds) & set(c.sim.world_seeds)
    assert min(a.sim.world_seeds) >= STREAM_SEED_FLOOR  # never an evaluation world
    N = a.n_agents
    assert not np.array_equal(oa[:N], oa[N:2 * N])  # different priors per copy
    # seed() restarts the stream at episode 0 on the next reset (SB3's PPO(seed=) path)
    a.step(np.zeros((a.num_envs, 1)))
    a.reset()
    assert a.episode == 1
    assert a.seed(3) == [3] * a.num_envs
    np.testing.assert_array_equal(a.reset(), ob)


def test_vecenv_interface_and_bad_input():
    venv = CSCVecEnv(CFG, n_copies=2, seed=0)
    n, N = venv.num_envs, venv.n_agents
    assert n == 2 * N
    assert venv.env_is_wrapped(object) == [False] * n
    assert venv.get_attr("team", [0, N - 1, N]) == [0, int(venv.team_of_agent[-1]), 0]
    assert venv.get_attr("copy", [0, N]) == [0, 1]
    assert venv.get_attr("n_copies") == [2] * n
    assert venv.env_method("episode_seeds", 0, indices=[0]) == [venv.episode_seeds(0)]
    venv.set_attr("foo", 5)
    assert venv.foo == 5
    with pytest.raises(ValueError, match="all of them"):
        venv.set_attr("foo", 1, indices=[0])
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((n, 1)))
    venv.reset()
    with pytest.raises(ValueError, match="rows"):
        venv.step(np.zeros((n - 1, 1)))
    bad = np.zeros((n, 1))
    bad[5] = np.nan
    with pytest.raises(ValueError, match="env 5"):
        venv.step(bad)
    with pytest.raises(ValueError, match="n_copies"):
        CSCVecEnv(CFG, n_copies=0)
    venv.close()


def test_action_scaling_continuous_and_discrete():
    from gymnasium import spaces

    np.testing.assert_allclose(action_to_unit(np.array([[-3.0], [0.25], [2.0]]),
                                              spaces.Box(-1, 1, (1,))), [-1.0, 0.25, 1.0])
    np.testing.assert_allclose(action_to_unit(np.array([0, 2, 4]), spaces.Discrete(5)),
                               [-1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="outside"):
        action_to_unit(np.array([5]), spaces.Discrete(5))
    # the discrete adapter turns like the discrete env
    venv = CSCVecEnv(CFG, n_copies=1, seed=2, overrides={"env.action_mode": "discrete"})
    env = csc_env.parallel_env(CFG, overrides={"env.action_mode": "discrete"})
    venv.reset()
    env.reset(seed=2)
    act = np.arange(venv.num_envs) % 5
    venv.step(act)
    env.step({a: int(act[i]) for i, a in enumerate(env.possible_agents)})
    np.testing.assert_array_equal(venv.sim.heading[0], env.sim.heading[0])


def test_supersuit_path_seeding_copies_differ_and_reproducible():
    from csc_train.sb3.supersuit_env import make_supersuit_vec_env

    a = make_supersuit_vec_env(CFG, n_copies=3, seed=5)
    b = make_supersuit_vec_env(CFG, n_copies=3, seed=5)
    oa, ob = a.reset(), b.reset()
    np.testing.assert_array_equal(oa, ob)
    worlds = [e.par_env.world_seed for e in a.venv.venv.vec_envs]
    assert len(set(worlds)) == 3  # the clones no longer replay one world (SuperSuit issue 89)
    assert worlds == [episode_seeds(s, 0)[0] for s in a.clone_streams()]
    # after an episode every clone moves on to a new world, still all different
    zero = np.zeros((a.num_envs, 1), dtype=np.float32)
    for _ in range(load_config(CFG).mission.n_steps):
        _, _, done, infos = a.step(zero)
    assert done.all() and infos[0]["TimeLimit.truncated"] is True
    assert "terminal_observation" in infos[0] and np.isfinite(infos[0]["episode"]["f2"])
    worlds2 = [e.par_env.world_seed for e in a.venv.venv.vec_envs]
    assert len(set(worlds2)) == 3 and not set(worlds2) & set(worlds)
