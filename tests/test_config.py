"""Loading configs: every shipped YAML, defaults, overrides, ``base:`` inheritance, replace."""

from __future__ import annotations

import glob
import importlib
from pathlib import Path

import pydantic
import pytest
import yaml

from csc_env.config import ConfigError, CSCConfig, config_to_dict, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted(glob.glob(str(ROOT / "configs" / "*.yaml")))
SMALL = str(ROOT / "configs" / "small.yaml")
PAPER = str(ROOT / "configs" / "paper.yaml")


def _is_train_config(path: str) -> bool:
    # configs/ppo_*.yaml are RL training runs (train/), not CSCConfig files
    return Path(path).name.startswith("ppo_")


def test_there_are_configs():
    names = {Path(p).name for p in CONFIGS}
    assert {"paper.yaml", "small.yaml"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=[Path(p).name for p in CONFIGS])
def test_every_shipped_config_loads(path):
    # configs/benchmarl_*.yaml and rllib_*.yaml are MARL training runs (train/benchmarl_run.py,
    # train/rllib_run.py), bc_*.yaml behaviour-cloning runs (train/imitation.py), es_*.yaml
    # evolution-strategies runs (train/es)
    for prefix, module, name in (("benchmarl_", "csc_train.marl.benchmarl_run", "load_benchmarl_config"),
                                 ("rllib_", "csc_train.rllib.rllib_run", "load_rllib_config"),
                                 ("bc_", "csc_train.bc.config", "load_bc_config"),
                                 ("es_", "csc_train.es.config", "load_es_config")):
        if Path(path).name.startswith(prefix):
            getattr(importlib.import_module(module), name)(path)
            return
    if _is_train_config(path):
        try:
            train_config = importlib.import_module("csc_train.config")
        except ImportError:
            pytest.skip("csc_train.config (the RL run loader) is not available")
        loader = getattr(train_config, "load_train_config", None)
        if loader is None:
            pytest.skip("csc_train.config has no load_train_config")
        loader(path)
        return
    cfg = load_config(path)
    assert isinstance(cfg, CSCConfig)
    # a loaded config survives a round trip through its plain dict
    assert load_config(config_to_dict(cfg)) == cfg


def test_paper_yaml_equals_the_defaults():
    assert load_config(PAPER) == load_config(None) == CSCConfig()
    cfg = load_config(None)
    # the paper's numbers (docs/model.md §1-8)
    assert (cfg.region.nx, cfg.region.ny) == (200, 200)
    assert cfg.n_agents == 54 and cfg.mission.n_steps == 120
    assert cfg.mission.design.team_sizes == (16, 14, 15, 9)
    assert (cfg.sensor.p_detect, cfg.sensor.p_false_alarm) == (0.9, 0.1)


def test_small_yaml_is_the_small_world():
    cfg = load_config(SMALL)
    assert (cfg.region.nx, cfg.region.ny) == (40, 40)
    assert cfg.n_agents == 8 and cfg.mission.n_steps == 60
    # inherited from paper.yaml through `base:`
    assert cfg.sensor == load_config(None).sensor
    assert cfg.uncertainty == load_config(None).uncertainty


def test_overrides_change_only_what_they_name():
    base = load_config(SMALL)
    cfg = load_config(SMALL, overrides={"fusion.mode": "sum",
                                                       "mission.design.speed_m_s": 20.0})
    assert cfg.fusion.mode == "sum" and cfg.mission.design.speed_m_s == 20.0
    assert cfg.fusion.comm_range_m == base.fusion.comm_range_m
    assert cfg.mission.design.team_sizes == base.mission.design.team_sizes
    assert cfg.region == base.region
    # an override can create a section left out of a mapping
    assert load_config({}, overrides={"sensor.p_detect": 0.95}).sensor.p_detect == 0.95


def test_a_section_override_merges_into_the_section():
    """``{"mission": {"design": {"speed_m_s": 20}}}`` (what ``--set env_overrides.mission.design.
    speed_m_s=20`` gives a training config) changes that one field, as the dotted key does: the
    small config's other mission fields stay (they were reset to the paper's defaults before)."""
    dotted = load_config(SMALL, overrides={"mission.design.speed_m_s": 20.0})
    nested = load_config(SMALL, overrides={"mission": {"design": {"speed_m_s": 20.0}}})
    assert nested == dotted
    assert nested.mission.duration_s == 60.0 and nested.mission.design.n_cx == 24
    assert tuple(nested.mission.design.team_sizes) == (2, 2, 2, 2)
    # a value that is not a mapping still replaces
    assert load_config(SMALL, overrides={"mission": {"duration_s": 10.0}}).mission.n_steps == 10


def test_a_training_configs_nested_env_override_keeps_the_env_files_fields():
    from csc_train.config import load_train_config
    tc = load_train_config("configs/ppo_small.yaml",
                           overrides={"env_overrides": {"mission": {"duration_s": 10.0}}})
    env = tc.load_env_config()
    # the file's own override (env.obs_window: 11) is kept beside the new one
    assert tc.env_overrides == {"env.obs_window": 11, "mission": {"duration_s": 10.0}}
    assert env == load_config(SMALL, overrides={"mission.duration_s": 10.0, "env.obs_window": 11})


def test_merge_overrides_applies_layers_in_order():
    from csc_env.config import merge_overrides
    # disjoint layers: a union, later keys last
    assert merge_overrides({"env.obs_window": 11}, {"mission": {"duration_s": 20.0}}) == \
        {"env.obs_window": 11, "mission": {"duration_s": 20.0}}
    # two sections of one name: both kept (a plain {**a, **b} dropped duration_s)
    a, b = {"mission": {"duration_s": 10.0}}, {"mission": {"segregated": False}}
    assert {**a, **b} == {"mission": {"segregated": False}}
    merged = merge_overrides(a, b)
    assert merged == {"mission": {"duration_s": 10.0}, "mission.segregated": False}
    # a later layer wins over an earlier dotted key, and over an earlier nested one
    assert merge_overrides({"mission.duration_s": 15.0}, {"mission": {"duration_s": 20.0}}) == \
        {"mission.duration_s": 20.0}
    assert merge_overrides({"mission": {"duration_s": 10.0}, "mission.duration_s": 15.0},
                           {"mission": {"segregated": False}}) == \
        {"mission": {"duration_s": 10.0}, "mission.duration_s": 15.0, "mission.segregated": False}
    # what load_config makes of it equals applying the layers one after the other
    layers = [{"mission": {"duration_s": 10.0, "design": {"speed_m_s": 20.0}}},
              {"mission.design.speed_m_s": 22.0, "sensor.p_detect": 0.8},
              {"mission": {"segregated": False, "design": {"n_cx": 20}}}]
    one_by_one = load_config(SMALL)
    for layer in layers:
        one_by_one = load_config(config_to_dict(one_by_one), overrides=layer)
    got = load_config(SMALL, overrides=merge_overrides(*layers))
    assert got == one_by_one
    assert (got.mission.duration_s, got.mission.design.speed_m_s, got.mission.design.n_cx,
            got.mission.segregated, got.sensor.p_detect) == (10.0, 22.0, 20, False, 0.8)


def test_stacked_run_config_overrides_keep_each_others_sections(tmp_path):
    """A bc config's ``env_overrides`` on top of its training config's, and a curriculum stage's on
    top of its run's: a section given by both keeps the fields of each."""
    from csc_train.config import load_train_config
    (tmp_path / "ppo.yaml").write_text(yaml.safe_dump(
        {**yaml.safe_load(open("configs/ppo_small.yaml")),
         "env_config": str(Path("configs/small.yaml").resolve()),
         "env_overrides": {"mission": {"duration_s": 10.0}},
         "curriculum": [{"until": 0.5, "n_copies": 64,
                         "env_overrides": {"mission": {"design": {"team_sizes": [1, 1, 1, 1]}}}}]}))
    tc = load_train_config(tmp_path / "ppo.yaml")
    stage = tc.load_stage_config(0)
    assert stage.mission.duration_s == 10.0 and tuple(stage.mission.design.team_sizes) == (1, 1, 1, 1)
    assert tc.load_stage_config(1).mission.duration_s == 10.0
    # a bc config's env_overrides go on top of its training config's (BCConfig / train_bc)
    env = tc.with_env_overrides({"mission": {"segregated": False}}).load_env_config()
    assert env.mission.duration_s == 10.0 and env.mission.segregated is False
    assert tc.with_env_overrides({}) is tc


def test_base_inheritance_relative_and_chained(tmp_path):
    (tmp_path / "a.yaml").write_text(yaml.safe_dump({"base": SMALL,
                                                     "fusion": {"mode": "none"}}))
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.yaml").write_text("base: ../a.yaml\nsensor:\n  p_detect: 0.8\n")
    a = load_config(tmp_path / "a.yaml")
    b = load_config(tmp_path / "sub" / "b.yaml")
    small = load_config(SMALL)
    assert a == small.replace(**{"fusion.mode": "none"})
    assert b == small.replace(**{"fusion.mode": "none", "sensor.p_detect": 0.8})
    # a child's section merges with the base's, key by key
    assert b.sensor.p_false_alarm == small.sensor.p_false_alarm


def test_base_missing_file_is_named(tmp_path):
    (tmp_path / "c.yaml").write_text("base: nowhere.yaml\n")
    with pytest.raises(ConfigError, match="nowhere.yaml"):
        load_config(tmp_path / "c.yaml")


def test_replace_returns_a_validated_copy():
    cfg = load_config(SMALL)
    new = cfg.replace(**{"uav.altitude_m": 400.0})
    assert new.uav.altitude_m == 400.0 and cfg.uav.altitude_m == 300.0
    assert new.uav.footprint_radius_m == pytest.approx(400.0 * 0.4227932187381618)  # tan(0.4)
    with pytest.raises(ConfigError, match="uav.altitude_m"):
        cfg.replace(**{"uav.altitude_m": -1.0})
    with pytest.raises(pydantic.ValidationError):
        cfg.uav.altitude_m = 10.0  # frozen
