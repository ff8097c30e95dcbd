"""One seed convention: a mission depends only on (config, design, policy, world, sensor and
policy seeds), never on the batch, the worker count or the command that flew it."""

import csv
from pathlib import Path

import numpy as np
import pytest

from csc_env.cli.main import main
from csc_env.config import load_config
from csc_env.experiment.runner import Setting, run_experiment
from csc_env.experiment.missions import run_missions
from csc_env.policy import make_policy, policy_names

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
CHECKPOINT = ROOT / "train" / "checkpoints" / "ppo_small.zip"


def _names():
    return [n.partition(":")[0] for n in policy_names()]


def _spec(name, checkpoints):
    """``name``, or ``name:PATH`` with a checkpoint of that kind (tests/conftest.py)."""
    takes_arg = any(n.startswith(f"{name}:") for n in policy_names())
    if not takes_arg:
        return name
    if name not in checkpoints:
        pytest.skip(f"no {name} checkpoint: its extra is not installed")
    return f"{name}:{checkpoints[name]}"


@pytest.fixture(scope="module")
def all_specs(policy_checkpoints):
    out = []
    for name in _names():
        takes_arg = any(n.startswith(f"{name}:") for n in policy_names())
        if takes_arg and name not in policy_checkpoints:
            continue
        out.append(_spec(name, policy_checkpoints))
    return out


@pytest.fixture(scope="module")
def cfg():
    return load_config(SMALL, overrides={"mission.duration_s": 12.0})


@pytest.mark.parametrize("name", _names())
def test_world_alone_equals_world_in_a_batch_and_in_two_workers(cfg, name, policy_checkpoints):
    spec = _spec(name, policy_checkpoints)
    alone = run_missions(cfg, make_policy(spec, cfg), world_seeds=[2], record_paths=False)
    batch = run_missions(cfg, make_policy(spec, cfg), world_seeds=[0, 1, 2], record_paths=False)
    assert batch.sensor_seeds[2] == alone.sensor_seeds[0] == cfg.sensor_seed + 2
    assert batch.metrics[2].f2 == alone.metrics[0].f2
    assert batch.metrics[2].detected_sighting == alone.metrics[0].detected_sighting
    rows = run_experiment(cfg, [Setting(spec)], [0, 1, 2], workers=2, batch=1, progress=False)
    assert [r["world_seed"] for r in rows] == [0, 1, 2]
    assert rows[2]["f2"] == alone.metrics[0].f2
    assert [r["f2"] for r in rows] == [m.f2 for m in batch.metrics]


def test_cli_commands_fly_the_same_missions(cfg, tmp_path, all_specs):
    specs = all_specs
    sets = ["--set", "mission.duration_s=12.0"]
    assert main(["evaluate", "--config", SMALL, "--policies", ",".join(specs), "--worlds", "3",
                 "--workers", "2", "--out", str(tmp_path / "e"), "--quiet"] + sets) == 0
    with open(tmp_path / "e" / "per_world.csv") as fh:
        ev = list(csv.DictReader(fh))
    for spec in specs:
        alone = run_missions(cfg, make_policy(spec, cfg), world_seeds=[2], record_paths=False)
        got = [float(r["f2"]) for r in ev if r["policy"] == spec and r["world_seed"] == "2"]
        assert got == [alone.metrics[0].f2], spec
    # the same random mission through simulate (one world) and compare (a batch of three)
    assert main(["simulate", "--config", SMALL, "--policy", "random", "--world-seed", "2",
                 "--no-figures", "--out", str(tmp_path / "s"), "--quiet"] + sets) == 0
    import json

    sim_f2 = json.loads((tmp_path / "s" / "metrics.json").read_text())["metrics"]["f2"]
    assert main(["compare", "--config", SMALL, "--policies", "random", "--fusion", "consensus",
                 "--worlds", "3", "--no-figures", "--out", str(tmp_path / "c"), "--quiet"] + sets) == 0
    with open(tmp_path / "c" / "per_world.csv") as fh:
        cmp_rows = [r for r in csv.DictReader(fh) if r["segregated"] == "True" and r["world_seed"] == "2"]
    assert float(cmp_rows[0]["f2"]) == pytest.approx(sim_f2, abs=1e-15)
    rand = [float(r["f2"]) for r in ev if r["policy"] == "random" and r["world_seed"] == "2"]
    assert rand == [pytest.approx(sim_f2, abs=1e-15)]


def test_policy_seed_is_not_the_first_world(cfg):
    # before: run_missions seeded the policy with the first world seed
    a = run_missions(cfg, make_policy("random", cfg), world_seeds=[2], record_paths=False)
    b = run_missions(cfg, make_policy("random", cfg), world_seeds=[2], policy_seed=0,
                     record_paths=False)
    c = run_missions(cfg, make_policy("random", cfg), world_seeds=[2], policy_seed=2,
                     record_paths=False)
    assert a.metrics[0].f2 == b.metrics[0].f2 != c.metrics[0].f2
