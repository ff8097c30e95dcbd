"""CI-budget run configs for the MARL backends, shared by their tests and the session fixture
in conftest.py (which trains one checkpoint of each for the seed-convention test)."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "configs" / "small.yaml"


def tiny_benchmarl_config(folder: Path, iters: int = 2, evaluation_episodes: int = 2,
                          **experiment) -> Path:
    """configs/benchmarl_small.yaml at a CI budget: 2 copies, ``iters`` iterations of 2 missions."""
    d = yaml.safe_load((ROOT / "configs" / "benchmarl_small.yaml").read_text())
    d["env_config"] = str(SMALL)
    d["n_envs"] = 2
    d["model"]["num_cells"] = [16]
    d["experiment"].update(
        max_n_iters=iters, on_policy_collected_frames_per_batch=240, on_policy_minibatch_size=120,
        on_policy_n_minibatch_iters=1, evaluation_interval=240,
        evaluation_episodes=evaluation_episodes, checkpoint_interval=240,
        keep_checkpoints_num=None, loggers=["csv"])
    d["experiment"].update(experiment)
    path = Path(folder) / "benchmarl_tiny.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def tiny_rllib_config(folder: Path, iters: int = 2) -> Path:
    """configs/rllib_small.yaml at a CI budget: ``iters`` iterations of 480 env steps."""
    d = yaml.safe_load((ROOT / "configs" / "rllib_small.yaml").read_text())
    d["env_config"] = str(SMALL)
    d["max_iters"] = iters
    d["checkpoint_every_iters"] = 1
    d["ppo"].update(train_batch_size=480, minibatch_size=240, num_epochs=1, fcnet_hiddens=[16])
    path = Path(folder) / "rllib_tiny.yaml"
    path.write_text(yaml.safe_dump(d))
    return path
