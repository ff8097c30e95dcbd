"""A PPO curriculum (``curriculum:`` of a training config): stages of the run's env with other
overrides, flown in order, then the run's own env; resumable mid-stage; bad stages name the field."""

import json
from pathlib import Path

import pytest
import yaml

from csc_env.config import ConfigError
from csc_train.config import load_train_config

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
ROLLOUT = 20 * 2 * 8  # n_steps x n_copies x UAVs of the run's own env


def _config(tmp_path, total=4 * ROLLOUT, stages=None, **extra):
    """2 copies x 8 UAVs x 20-step missions, one mission a rollout; by default the first half of
    the run flies 4 copies of the same world with one UAV per sub-area (4 x 4 = 16 SB3 envs)."""
    tree = {"env_config": SMALL, "env_overrides": {"mission.duration_s": 20.0}, "n_copies": 2,
            "total_timesteps": total, "seed": 3, "checkpoint_every_steps": ROLLOUT,
            "ppo": {"n_steps": 20, "batch_size": 160, "n_epochs": 1, "net_arch": [16, 16]},
            "eval": {"every_steps": 2 * ROLLOUT, "worlds": 1, "first_world_seed": 500},
            "curriculum": [{"until": 0.5, "env_overrides": {"mission.design.team_sizes": [1, 1, 1, 1]},
                            "n_copies": 4}] if stages is None else stages}
    tree.update(extra)
    p = tmp_path / "cur.yaml"
    p.write_text(yaml.safe_dump(tree))
    return str(p)


@pytest.fixture
def flown(monkeypatch):
    """Every CSCVecEnv built, with the steps it was stepped: [(n_copies, UAVs, stream seed, steps)];
    ``.first`` gives the episode index each flew first."""
    from csc_train.sb3 import vec_env

    envs = []
    init, step = vec_env.CSCVecEnv.__init__, vec_env.CSCVecEnv.step_wait

    def _init(self, *a, **kw):
        init(self, *a, **kw)
        envs.append(self)
        self.steps_flown = 0

    def _step(self):
        if not self.steps_flown:
            self.first_episode = self.episode
        self.steps_flown += 1
        return step(self)

    monkeypatch.setattr(vec_env.CSCVecEnv, "__init__", _init)
    monkeypatch.setattr(vec_env.CSCVecEnv, "step_wait", _step)
    def records():
        return [(e.n_copies, e.n_agents, e.stream_seed, e.steps_flown) for e in envs]

    records.first = lambda: [e.first_episode for e in envs]
    return records


def test_stages_fly_in_order_then_the_runs_env(tmp_path, flown):
    from csc_train.sb3.ppo import Args, stage_seed, train

    notes = []
    tc = load_train_config(_config(tmp_path))
    assert tc.stage_ends() == [2 * ROLLOUT, 4 * ROLLOUT] and tc.stage_at(ROLLOUT) == 0
    assert tc.stage_at(2 * ROLLOUT) == 1
    model = train(Args(config=_config(tmp_path), out=str(tmp_path / "run"), progress=False,
                       log=notes.append))
    assert model.num_timesteps == 4 * ROLLOUT
    # two 20-step rollouts of the stage's 4 x 4 UAVs, then two of the run's 2 x 8, same 16 envs
    assert flown() == [(4, 4, stage_seed(tc, 0), 40), (2, 8, 3, 40)]
    assert stage_seed(tc, 0) != 3 and stage_seed(tc, 1) == 3
    assert notes == [f"curriculum: stage 1 of 1 from agent-step {2 * ROLLOUT}"]
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["stage"] == 1 and state["stream_seed"] == 3
    # the held-out curve is always the run's own env: its first point is at the end of stage 0
    assert [e["timesteps"] for e in state["evaluations"]] == [2 * ROLLOUT, 4 * ROLLOUT]


def test_without_a_curriculum_the_run_flies_its_own_env_only(tmp_path, flown):
    from csc_train.sb3.ppo import Args, train

    train(Args(config=_config(tmp_path, stages=[]), out=str(tmp_path / "run"), progress=False,
               log=lambda *_: None))
    assert flown() == [(2, 8, 3, 80)]


def test_a_run_stopped_in_a_stage_resumes_there_and_moves_on(tmp_path, flown, monkeypatch):
    from csc_train.sb3 import ppo

    real = ppo._write_state

    def stop_after_first_checkpoint(*a):
        real(*a)
        raise KeyboardInterrupt  # Ctrl-C right after the first rollout's checkpoint

    monkeypatch.setattr(ppo, "_write_state", stop_after_first_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        ppo.train(ppo.Args(config=_config(tmp_path), out=str(tmp_path / "run"), progress=False,
                           log=lambda *_: None))
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["timesteps"] == ROLLOUT and state["stage"] == 0
    # the auto-reset at the rollout's end started episode 1, which a resume skips (as in any run)
    assert state["next_episode"] == 2
    monkeypatch.setattr(ppo, "_write_state", real)
    tc = load_train_config(_config(tmp_path))
    model = ppo.train(ppo.Args(resume=str(tmp_path / "run"), progress=False, log=lambda *_: None))
    assert model.num_timesteps == 4 * ROLLOUT
    # first leg: one rollout of stage 0; resumed: the rest of stage 0 (one rollout), then the run's
    assert flown() == [(4, 4, ppo.stage_seed(tc, 0), 20), (4, 4, ppo.stage_seed(tc, 0), 20),
                       (2, 8, 3, 40)]
    assert flown.first() == [0, 2, 0]  # the resumed stage continues its world stream


def test_the_stage_ends_are_fixed_when_the_run_starts(tmp_path, flown):
    """A finished run extended by --resume --total-steps stays in its own env: the ends are not
    recomputed from the new total (0.75 x 8 rollouts would put it back in stage 0)."""
    from csc_train.sb3 import ppo

    stages = [{"until": 0.75, "env_overrides": {"mission.design.team_sizes": [1, 1, 1, 1]}, "n_copies": 4}]
    ppo.train(ppo.Args(config=_config(tmp_path, stages=stages), out=str(tmp_path / "run"),
                       progress=False, log=lambda *_: None))
    model = ppo.train(ppo.Args(resume=str(tmp_path / "run"), total_steps=8 * ROLLOUT, progress=False,
                               log=lambda *_: None))
    assert model.num_timesteps == 8 * ROLLOUT
    # 3 rollouts of stage 0, 1 of the run's env; the resumed leg: 4 more of the run's env
    assert [(r[0], r[1], r[3]) for r in flown()] == [(4, 4, 60), (2, 8, 20), (2, 8, 80)]
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["stage_ends"] == [3 * ROLLOUT] and state["stage"] == 1


@pytest.mark.parametrize("stages,words", [
    ([{"until": 0.5, "env_overrides": {"mission.design.team_sizes": [1, 1, 1, 1]}, "n_copies": 3}],
     ["curriculum[0]", "n_copies 3 x 4 UAVs = 12", "n_copies 2 x 8 UAVs = 16"]),
    ([{"until": 0.6, "n_copies": 2}, {"until": 0.4, "n_copies": 2}], ["until must increase", "[0.6, 0.4]"]),
    ([{"until": 1.0, "n_copies": 2}], ["curriculum.0.until"]),
    ([{"until": 0.5, "env_overrides": {"mission.design.team_sizes": [0, 1, 1, 1]}, "n_copies": 2}],
     ["curriculum[0]", "team_sizes[0]"]),
    ([{"until": 0.5, "n_copies": 2, "steps": 3}], ["curriculum.0.steps", "unknown key"]),
])
def test_bad_stages_name_the_field(tmp_path, stages, words):
    with pytest.raises(ConfigError) as err:
        load_train_config(_config(tmp_path, stages=stages))
    for w in words:
        assert w in str(err.value), str(err.value)


@pytest.mark.parametrize("override", [{"env.obs_window": 5}, {"env.action_mode": "discrete"}])
def test_a_stage_with_another_observation_or_action_is_refused_at_load(tmp_path, override):
    with pytest.raises(ConfigError, match=r"curriculum\[0\]: its observation or action space"):
        load_train_config(_config(tmp_path, stages=[{"until": 0.5, "env_overrides": override,
                                                      "n_copies": 2}]))


def test_the_supersuit_adapter_has_no_curriculum(tmp_path):
    with pytest.raises(ConfigError, match="curriculum needs adapter: batched"):
        load_train_config(_config(tmp_path, adapter="supersuit"))


def test_the_shipped_curriculum_config_keeps_216_envs_in_every_stage():
    tc = load_train_config(ROOT / "configs" / "ppo_curriculum_paper.yaml")
    sizes = [(tc.stage_copies(k), tc.load_stage_config(k).n_agents) for k in range(3)]
    assert sizes == [(12, 18), (8, 27), (4, 54)]
    # the stages end on whole rollouts (120 steps x 216 envs)
    assert all(e % (120 * 216) == 0 for e in tc.stage_ends())
    scratch = load_train_config(ROOT / "configs" / "ppo_scratch_paper.yaml")
    assert tc.model_dump(exclude={"curriculum", "source_dir"}) == \
        scratch.model_dump(exclude={"curriculum", "source_dir"})
