"""csc train: total steps rounded to whole rollouts (said, and trained exactly); SuperSuit
resume says it replays its world stream."""

from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")


def _tiny(tmp_path, **extra):
    # one rollout = n_steps 20 x 2 copies x 8 UAVs = 320 agent-steps
    tree = {"env_config": SMALL, "env_overrides": {"mission.duration_s": 20.0}, "n_copies": 2,
            "total_timesteps": 640, "seed": 3, "checkpoint_every_steps": 320,
            "ppo": {"n_steps": 20, "batch_size": 160, "n_epochs": 1, "net_arch": [8]},
            "eval": {"every_steps": 320, "worlds": 1, "first_world_seed": 500}, **extra}
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(tree))
    return str(p)


def test_total_steps_round_up_to_whole_rollouts_with_a_note(tmp_path):
    from csc_train.sb3.ppo import Args, train

    notes = []
    model = train(Args(config=_tiny(tmp_path), total_steps=500, out=str(tmp_path / "r"),
                       progress=False, log=notes.append))
    assert model.num_timesteps == 640  # 500 -> two rollouts of 320
    assert any("500 agent-steps rounded up to 640" in n for n in notes), notes
    saved = yaml.safe_load((tmp_path / "r" / "config.yaml").read_text())
    assert saved["train"]["total_timesteps"] == 640


def test_supersuit_resume_says_it_replays_the_stream(tmp_path):
    pytest.importorskip("supersuit")
    from csc_train.sb3.ppo import Args, train

    notes = []
    cfg = _tiny(tmp_path, adapter="supersuit", total_timesteps=320)
    train(Args(config=cfg, out=str(tmp_path / "ss"), progress=False, log=notes.append))
    assert any("cannot resume its world stream" in n for n in notes)
    notes.clear()
    model = train(Args(resume=str(tmp_path / "ss"), total_steps=640, progress=False,
                       log=notes.append))
    assert model.num_timesteps == 640
    assert any("replays the worlds" in n for n in notes), notes
