"""Bad input fails early with a message naming the culprit: one test per class of bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import csc_env
from csc_env.config import ConfigError, load_config

SMALL = str(Path(__file__).resolve().parents[1] / "configs" / "small.yaml")

# (dotted field, bad value): each out of its allowed range; the error must name the field
OUT_OF_RANGE = [
    ("region.width_m", -1.0),
    ("region.height_m", 0.0),
    ("region.cell_dx_m", 0.0),
    ("prior.n_bumps", 0),
    ("prior.sigma_min_m", -5.0),
    ("prior.p_floor", 1.5),
    ("prior.p_peak", 0.0),
    ("prior.n_targets", -1),
    ("uav.altitude_m", 0.0),
    ("uav.fov_half_angle_rad", 2.0),
    ("uav.turn_rate_max_rad_s", 0.0),
    ("sensor.p_detect", 1.0),
    ("sensor.p_false_alarm", 0.0),
    ("fusion.comm_range_m", -5.0),
    ("uncertainty.k_phi", 0.0),
    ("uncertainty.p_detect_belief", 0.4),
    ("mission.duration_s", 0.0),
    ("mission.dt_s", -1.0),
    ("mission.design.speed_m_s", 0.0),
    ("mission.design.psi0_deg", 400.0),
    ("mission.g2_detected_fraction", 2.0),
    ("controller.gradient_iterations", 0),
    ("controller.gradient_step", 0.0),
    ("env.obs_window", 1),
    ("env.obs_coarse", 0),
    ("env.n_discrete_actions", 1),
    ("env.reward.w_detection", -1.0),
    ("env.reward.team_credit", 2.0),
    ("optimizer.population", 2),
    ("optimizer.crossover_prob", 1.5),
    ("world_seed", -1),
    ("sensor_seed", -3),
]


@pytest.mark.parametrize("field,value", OUT_OF_RANGE, ids=[f for f, _ in OUT_OF_RANGE])
def test_out_of_range_field_is_named_with_its_range(field, value):
    with pytest.raises(ConfigError) as err:
        load_config(SMALL, overrides={field: value})
    msg = str(err.value)
    assert field in msg and "allowed range" in msg and repr(value) in msg


# values a cross-field validator rejects: the message names the offending field
BAD_COMBINATIONS = [
    ({"env.obs_window": 4}, "obs_window must be odd"),
    ({"env.n_discrete_actions": 6}, "n_discrete_actions must be odd"),
    ({"mission.design.n_cx": 45}, "mission.design.n_cx"),
    ({"mission.duration_s": 60.5}, "mission.duration_s / mission.dt_s"),
    ({"prior.n_targets": 2000}, "prior.n_targets"),
]


@pytest.mark.parametrize("overrides,needle", BAD_COMBINATIONS, ids=[n for _, n in BAD_COMBINATIONS])
def test_inconsistent_values_are_named(overrides, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(")):
        load_config(SMALL, overrides=overrides)


@pytest.mark.parametrize("field,value", [("uav.boundary", "wrap"), ("fusion.mode", "avg"),
                                         ("env.obs_mode", "image"), ("controller.solver", "newton")])
def test_bad_choice_is_named_with_the_choices(field, value):
    with pytest.raises(ConfigError) as err:
        load_config(SMALL, overrides={field: value})
    assert field in str(err.value) and repr(value) in str(err.value)


def test_unknown_key():
    with pytest.raises(ConfigError, match=r"sensor\.p_detcet: unknown key"):
        load_config({"sensor": {"p_detcet": 0.9}})
    with pytest.raises(ConfigError, match=r"sensors: unknown key"):
        load_config({"sensors": {}})


def test_wrong_type():
    with pytest.raises(ConfigError, match=r"region\.width_m: .*number.*'wide'"):
        load_config(SMALL, overrides={"region.width_m": "wide"})
    with pytest.raises(ConfigError, match=r"mission\.design\.team_sizes"):
        load_config(SMALL, overrides={"mission.design.team_sizes": [1, 2]})
    with pytest.raises(ConfigError, match="'fusion' is not a section"):
        load_config({"fusion": 3}, overrides={"fusion.mode": "sum"})


def test_false_alarm_not_below_detection():
    with pytest.raises(ConfigError, match=r"p_false_alarm \(0.9\) must be < p_detect \(0.9\)"):
        load_config(SMALL, overrides={"sensor.p_false_alarm": 0.9})


def test_inverted_bounds():
    with pytest.raises(ConfigError, match="speed_m_s: lower bound 75.0 is above upper bound 40.0"):
        load_config(SMALL, overrides={"bounds.speed_m_s": [75.0, 40.0]})
    with pytest.raises(ConfigError, match=r"sigma_max_m \(100.0\) must be >= sigma_min_m"):
        load_config(SMALL, overrides={"prior.sigma_max_m": 100.0})
    with pytest.raises(ConfigError, match=r"p_peak \(0.2\) must be >= p_floor"):
        load_config(SMALL, overrides={"prior.p_peak": 0.2})


def test_team_size_zero():
    with pytest.raises(ConfigError, match=r"team_sizes\[2\] \(N_S3\) must be >= 1, got 0"):
        load_config(SMALL, overrides={"mission.design.team_sizes": [2, 2, 0, 2]})


def test_non_whole_cell_count():
    with pytest.raises(ConfigError, match=r"width_m must be a whole number .* 40.2 cells"):
        load_config(SMALL, overrides={"region.width_m": 2010.0})


def test_malformed_yaml(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("region: [width_m: 1\n  height_m: : 2\n")
    with pytest.raises(ConfigError, match="malformed YAML in .*broken.yaml"):
        load_config(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(top)


def test_missing_file():
    with pytest.raises(ConfigError, match="config file not found: .*no_such.yaml"):
        load_config("configs/no_such.yaml")
    with pytest.raises(ConfigError, match="no_such.yaml"):
        csc_env.parallel_env("configs/no_such.yaml")


def test_env_constructor_bad_arguments():
    with pytest.raises(ConfigError, match="fusion.mode"):
        csc_env.parallel_env(SMALL, fusion__mode="avg")
    with pytest.raises(ConfigError, match="env.obs_windw: unknown key"):
        csc_env.parallel_env(SMALL, env__obs_windw=21)
    with pytest.raises(ConfigError, match="max_cycles must be a positive integer"):
        csc_env.parallel_env(SMALL, max_cycles=0)
    with pytest.raises(ValueError, match="render_mode"):
        csc_env.parallel_env(SMALL, render_mode="ansi")


# ----------------------------------------------------------------------- env actions
@pytest.fixture
def env():
    e = csc_env.parallel_env(SMALL)
    e.reset(seed=0)
    return e


def _ok(env):
    return {a: np.zeros(1, np.float32) for a in env.agents}


def test_action_of_wrong_shape_names_the_agent(env):
    acts = _ok(env)
    acts["uav_5"] = np.zeros(2, np.float32)
    with pytest.raises(ValueError, match=r"agent 'uav_5' has shape \(2,\); expected \(1,\)"):
        env.step(acts)
    acts = {a: np.zeros((1, 2)) for a in env.agents}  # all wrong the same way
    with pytest.raises(ValueError, match=r"agent 'uav_0' has shape \(1, 2\)"):
        env.step(acts)
    acts = _ok(env)
    acts["uav_2"] = "left"
    with pytest.raises(ValueError, match="agent 'uav_2' must be a number"):
        env.step(acts)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(env, bad):
    acts = _ok(env)
    acts["uav_6"] = np.array([bad], np.float32)
    with pytest.raises(ValueError, match="action of agent 'uav_6' is not finite"):
        env.step(acts)


def test_unknown_agent_name(env):
    acts = _ok(env)
    acts["uav_99"] = np.zeros(1)
    with pytest.raises(ValueError, match="unknown agent 'uav_99'"):
        env.step(acts)
    acts = _ok(env)
    del acts["uav_1"]
    acts["drone_1"] = np.zeros(1)
    with pytest.raises(ValueError, match="unknown agent 'drone_1'"):
        env.step(acts)
    with pytest.raises(ValueError, match="unknown agent 'uav_8'"):
        env.action_space("uav_8")


def test_missing_agent(env):
    acts = _ok(env)
    del acts["uav_4"]
    with pytest.raises(ValueError, match="missing action for agent 'uav_4'"):
        env.step(acts)
    with pytest.raises(ValueError, match="missing action for agent 'uav_0' \\(and 7 more\\)"):
        env.step({})


def test_bad_input_leaves_the_env_unchanged(env):
    pos = env.sim.pos.copy()
    acts = _ok(env)
    acts["uav_3"] = np.array([np.nan])
    with pytest.raises(ValueError):
        env.step(acts)
    np.testing.assert_array_equal(env.sim.pos, pos)
    assert env.sim.k == 0
    env.step(_ok(env))  # still usable
    assert env.sim.k == 1


def test_discrete_action_out_of_range_or_fractional():
    e = csc_env.parallel_env(SMALL, env__action_mode="discrete")
    e.reset(seed=0)
    acts = {a: 2 for a in e.agents}
    acts["uav_7"] = 5
    with pytest.raises(ValueError, match=r"agent 'uav_7' must be an integer in \[0, 4\], got 5"):
        e.step(acts)
    acts["uav_7"] = 1.5
    with pytest.raises(ValueError, match="agent 'uav_7' must be an integer"):
        e.step(acts)
    acts["uav_7"] = -1
    with pytest.raises(ValueError, match="agent 'uav_7'"):
        e.step(acts)


def test_step_before_reset_and_bad_seeds():
    e = csc_env.parallel_env(SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        e.step({})
    with pytest.raises(RuntimeError, match="reset"):
        e.state()
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        e.reset(seed=-1)
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        e.reset(seed=1.5)
    with pytest.raises(ValueError, match=r"options\['world_seed'\] must be a non-negative integer"):
        e.reset(options={"world_seed": -2})
    with pytest.warns(UserWarning, match="ignoring unknown options \\['wrold_seed'\\]"):
        e.reset(options={"wrold_seed": 2})


def test_rejected_reset_does_not_advance_the_episode():
    e = csc_env.parallel_env(SMALL)
    e.reset(seed=3)
    seeds = (e.world_seed, e.sensor_seed)
    with pytest.raises(ValueError):
        e.reset(options={"sensor_seed": "x"})
    e.reset(seed=3)
    assert (e.world_seed, e.sensor_seed) == seeds
    e.reset()
    with pytest.raises(ValueError):
        e.reset(options={"world_seed": -1})
    from csc_env.core import episode_seeds
    e.reset()
    assert (e.world_seed, e.sensor_seed) == episode_seeds(3, 2)


# ----------------------------------------------------------------------- non-finite and strict types
# every float field, including the ones without a range and the entries of tuple fields
NON_FINITE_FIELDS = ["region.width_m", "prior.sigma_min_m", "uav.altitude_m", "sensor.p_detect",
                     "fusion.comm_range_m", "uncertainty.k_phi", "mission.duration_s",
                     "mission.g1_limit", "mission.g2_detected_fraction", "mission.design.psi0_deg",
                     "mission.design.speed_m_s", "controller.gradient_step", "env.reward.w_outside",
                     "optimizer.mutation_prob"]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field", NON_FINITE_FIELDS)
def test_non_finite_float_is_rejected_naming_the_field(field, bad):
    with pytest.raises(ConfigError) as err:
        load_config(SMALL, overrides={field: bad})
    msg = str(err.value)
    assert f"{field}: " in msg and ("must be a finite number" in msg or "allowed range" in msg)


@pytest.mark.parametrize("field,value,entry", [("bounds.speed_m_s", [40, float("nan")], "bounds.speed_m_s.1"),
                                               ("bounds.psi0_deg", [float("-inf"), 90], "bounds.psi0_deg.0")])
def test_non_finite_tuple_entry_is_rejected(field, value, entry):
    with pytest.raises(ConfigError, match=rf"{entry}: must be a finite number.*got (nan|-inf)"):
        load_config(SMALL, overrides={field: value})


def test_g1_limit_nan_in_yaml_is_rejected(tmp_path):
    p = tmp_path / "nan.yaml"
    p.write_text(f"base: {SMALL}\nmission:\n  g1_limit: .nan\nbounds:\n  speed_m_s: [40, .inf]\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert "mission.g1_limit: must be a finite number" in str(err.value)
    assert "bounds.speed_m_s.1: must be a finite number" in str(err.value)


# integer and boolean fields are strict: `--set mission.design.n_cx=true` used to fly n_cx = 1
STRICT = [("mission.design.n_cx", True, "must be an integer, not a boolean"),
          ("mission.design.n_cx", 20.0, "must be an integer"),
          ("mission.design.team_sizes", [2, True, 2, 2], "mission.design.team_sizes.1: must be an integer"),
          ("prior.n_bumps", "3", "must be an integer, not a string"),
          ("optimizer.population", False, "must be an integer, not a boolean"),
          ("world_seed", 1.5, "must be an integer"),
          ("bounds.team_size", [1, 2.5], "bounds.team_size.1: must be an integer"),
          ("mission.segregated", 1, "must be true or false"),
          ("mission.segregated", "yes", "must be true or false"),
          ("sensor.p_detect", True, "must be a number, not a boolean"),
          ("mission.g1_limit", "0.5", "must be a number, not a string")]


@pytest.mark.parametrize("field,value,needle", STRICT, ids=[f"{f}={v!r}" for f, v, _ in STRICT])
def test_integer_and_boolean_fields_are_strict(field, value, needle):
    with pytest.raises(ConfigError) as err:
        load_config(SMALL, overrides={field: value})
    assert field in str(err.value) and needle in str(err.value)


def test_yaml_integer_for_a_float_field_is_fine_and_numpy_scalars_pass():
    cfg = load_config(SMALL, overrides={"mission.g1_limit": 1, "bounds.speed_m_s": [40, 70],
                                        "mission.design.n_cx": np.int64(10), "sensor.p_detect": np.float32(0.875)})
    assert cfg.mission.g1_limit == 1.0 and isinstance(cfg.mission.g1_limit, float)
    assert cfg.bounds.speed_m_s == (40.0, 70.0)
    assert cfg.mission.design.n_cx == 10 and type(cfg.mission.design.n_cx) is int
    assert cfg.sensor.p_detect == 0.875


def test_set_true_for_an_integer_through_the_cli(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "csc_env.cli.main", "simulate", "--config", SMALL, "--set",
                        "mission.design.n_cx=true", "--out", str(tmp_path / "o"), "--no-figures"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "mission.design.n_cx: must be an integer, not a boolean" in r.stderr
    assert not (tmp_path / "o" / "metrics.json").exists()


# ----------------------------------------------------------------------- user prior files
def _prior_cases():
    ok = np.full((40, 40), 0.5)  # configs/small.yaml: 40 x 40 cells
    diag = np.eye(40, dtype=bool)
    return {
        "nan": (np.where(diag, np.nan, ok), "NaN or infinite"),
        "inf": (np.where(diag, np.inf, ok), "NaN or infinite"),
        "3d": (ok[None], "got 3-D shape (1, 40, 40)"),
        "1d": (ok.ravel(), "got 1-D shape (1600,)"),
        "0d": (np.array(0.5), "got 0-D shape ()"),
        "empty": (np.zeros((0, 40)), "shape (0, 40) does not match the grid"),
        "strings": (np.full((40, 40), "a"), "expected a numeric array, got dtype <U1"),
        "complex": (ok.astype(complex), "complex values"),
        "wrong_shape": (np.full((30, 40), 0.5), "shape (30, 40) does not match the grid (ny, nx) = (40, 40)"),
        "out_of_range": (np.full((40, 40), 1.0), "strictly inside (0, 1)"),
        "bool": (ok > 0, "expected a numeric array, got dtype bool"),
    }


@pytest.mark.parametrize("case", list(_prior_cases()))
def test_bad_prior_file_fails_at_load_naming_the_file(tmp_path, case, monkeypatch):
    arr, needle = _prior_cases()[case]
    path = tmp_path / f"{case}.npy"
    np.save(path, arr)
    import csc_env.core.world as world

    drawn = []
    monkeypatch.setattr(world, "_draw_cells", lambda *a: drawn.append(a))
    with pytest.raises(ConfigError) as err:
        load_config(SMALL, overrides={"prior.prior_path": str(path)})
    msg = str(err.value)
    assert "\n" not in msg and "prior.prior_path" in msg and str(path) in msg and needle in msg
    assert not drawn  # nothing was drawn from the bad prior


def test_bad_prior_passed_to_make_world_fails_before_targets_are_drawn(tmp_path, monkeypatch):
    import csc_env.core.world as world

    path = tmp_path / "p.npy"
    np.save(path, np.full((40, 40), 0.5))
    cfg = load_config(SMALL, overrides={"prior.prior_path": str(path)})
    np.save(path, np.full((40, 40), np.nan))  # damaged after the config was loaded
    drawn = []
    monkeypatch.setattr(world, "_draw_cells", lambda *a: drawn.append(a))
    with pytest.raises(ConfigError, match="prior.prior_path .*NaN or infinite"):
        world.make_world(cfg)
    assert not drawn


def test_unreadable_prior_and_good_prior(tmp_path):
    junk = tmp_path / "junk.npy"
    junk.write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ConfigError, match=r"prior.prior_path: cannot read .*junk.npy as a numeric .npy array"):
        load_config(SMALL, overrides={"prior.prior_path": str(junk)})
    obj = tmp_path / "obj.npy"
    np.save(obj, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ConfigError, match="pickled object array, not loaded"):
        load_config(SMALL, overrides={"prior.prior_path": str(obj)})
    good = tmp_path / "good.npy"
    p = np.full((40, 40), 0.25)
    p[3, 7] = 0.75
    np.save(good, p)
    from csc_env.core.world import make_world

    w = make_world(load_config(SMALL, overrides={"prior.prior_path": str(good)}))
    np.testing.assert_array_equal(w.prior, p)


def test_bad_targets_file_fails_at_load_naming_the_file(tmp_path):
    path = tmp_path / "t.npy"
    np.save(path, np.array([[0, 0], [0, 99]]))
    with pytest.raises(ConfigError, match=r"prior.targets_path \(.*t.npy\): targets: a cell index lies outside"):
        load_config(SMALL, overrides={"prior.targets_path": str(path)})


# ----------------------------------------------------------------------- the CLI, as a fault injector
# Every subcommand, every flag given a wrong type, a negative, zero, huge, NaN or empty value;
# config paths that are folders, binary, a list, a scalar; --set with unknown keys, dotted paths
# into scalars, non-YAML; output folders that are files, inside a file or unwritable; resume
# targets that are missing, empty or of another kind. Each must end with exit 2 and one line
# "csc <command>: ..." (or argparse's usage error) naming the culprit, never a traceback.
# The cases run in one subprocess (a fresh interpreter, as a user's) to keep the budget small.
_ROOT = Path(__file__).resolve().parents[1]
_TINY = str(_ROOT / "configs" / "tiny_nsga2.yaml")
_PPO = str(_ROOT / "configs" / "ppo_small.yaml")
_BASE = {
    "simulate": ["simulate", "--config", SMALL, "--no-figures", "--quiet", "--out", "o_sim"],
    "compare": ["compare", "--config", SMALL, "--worlds", "1", "--no-figures", "--quiet", "--policies",
                "random", "--fusion", "sum", "--out", "o_cmp"],
    "evaluate": ["evaluate", "--config", SMALL, "--worlds", "1", "--quiet", "--policies", "random",
                 "--out", "o_ev"],
    "optimize": ["optimize", "--config", _TINY, "--executor", "serial", "--no-progress", "--out", "o_opt"],
    "train": ["train", "--config", _PPO, "--quiet", "--out", "o_tr"],
}
_INT_FLAGS = {"simulate": ["--world-seed", "--policy-seed", "--gif-every"],
              "compare": ["--worlds", "--first-world", "--workers", "--batch", "--policy-seed"],
              "evaluate": ["--worlds", "--first-world", "--workers", "--policy-seed"],
              "optimize": ["--workers", "--generations", "--population", "--seed"],
              "train": ["--total-steps", "--seed"]}
# flags with an upper bound (seeds, counts of worlds, steps, generations)
_BOUNDED = {"--world-seed", "--policy-seed", "--worlds", "--first-world", "--generations",
            "--population", "--total-steps"}
# (value, the words of the error line); each int flag refuses every one of them
_BAD_INTS = [("x", "invalid int value"), ("", "invalid int value"), ("nan", "invalid int value"),
             ("1.5", "invalid int value"), ("-1", ">= "), ("99999999999999999999", "<= ")]
_BAD_CONFIGS = [("adir", "adir"), ("bin.yaml", "not a text (YAML) file"),
                ("list.yaml", "top level must be a mapping"), ("scalar.yaml", "top level must be a mapping"),
                ("unknown.yaml", "nonsense: unknown key"), ("", "config file not found"),
                ("nosuch.yaml", "config file not found: nosuch.yaml")]
_BAD_SETS = [("nokey", "expected KEY=VALUE"), ("=1", "expected KEY=VALUE"),
             ("mission.duration_s.x=1", "'duration_s' is not a section"),
             ("mission.duration_s=[1", "cannot parse value"),
             ("mission.duration_s=.nan", "mission.duration_s: must be a finite number"),
             ("mission.duration_s=-1", "mission.duration_s"),
             ("mission=3", "mission"), ("nonsense.key=1", "nonsense: unknown key"),
             ("mission.design.n_cx=true", "mission.design.n_cx: must be an integer, not a boolean"),
             ("mission.segregated=1", "mission.segregated: must be true or false"),
             # sizes that cannot fit (csc_env.config.limits): refused before any allocation
             ("mission.design.team_sizes=[10000000,1,1,1]", "10000003 UAVs in one mission"),
             ("region.cell_dx_m=0.001", "cells from region.width_m / region.cell_dx_m")]
_BAD_OUTS = [("afile", "is an existing file"), ("afile/sub", "afile is not a folder"),
             ("/proc/csc_out", "/proc/csc_out: cannot create the folder"), ("", "--out"),
             ("a" * 300, "(300 characters): File name too long")]
_TRAIN_SETS = [("ppo.n_steps.x=1", "'n_steps' is a value"), ("nonsense=1", "nonsense"),
               ("n_copies=true", "n_copies: must be an integer, not a boolean"),
               ("ppo.gamma=.nan", "ppo.gamma: must be a finite number")]


def _cli_cases():
    cases = []
    for cmd, base in _BASE.items():
        for flag in _INT_FLAGS[cmd]:
            for value, words in _BAD_INTS:
                if value.startswith("999") and flag not in _BOUNDED:
                    continue  # accepted: --workers is capped, a huge --batch or --gif-every harmless
                if cmd == "optimize" and flag != "--workers" and value.lstrip("-").isdigit():
                    words = f"optimizer.{flag[2:]}"  # these flags set config fields: named so
                    cases.append((f"{cmd} {flag}={value!r}", [*base, flag, value], [words]))
                    continue
                cases.append((f"{cmd} {flag}={value!r}", [*base, flag, value], [flag, words]))
        for value, words in _BAD_CONFIGS:
            cases.append((f"{cmd} --config={value!r}", [*base, "--config", value], [words]))
        for value, words in (_BAD_SETS if cmd != "train" else _TRAIN_SETS):
            cases.append((f"{cmd} --set {value!r}", [*base, "--set", value], [words]))
        for value, words in _BAD_OUTS:
            cases.append((f"{cmd} --out={value!r}", [*base, "--out", value], [words]))
    for cmd, flag in (("simulate", "--policy"), ("compare", "--policies"), ("evaluate", "--policies"),
                      ("optimize", "--policy")):
        for value, words in [("", "give at least one value" if flag == "--policies" else "policy"),
                             ("ppo:", "needs an argument"), ("ppo:adir", "adir: is a folder"),
                             ("ppo:afile", "afile: not a readable .zip"), ("bogus", "unknown policy 'bogus'"),
                             ("gradient:3", "takes no argument")]:
            cases.append((f"{cmd} {flag}={value!r}", [*_BASE[cmd], flag, value], [words]))
    for target, words in [("nowhere", "nowhere"), ("afile", "afile"), ("adir", "adir"),
                          ("o_done", "simulate")]:
        cases.append((f"report {target}", ["report", target], [words]))
        cases.append((f"optimize --resume {target}", ["optimize", "--resume", target, "--no-progress"], [words]))
        cases.append((f"train --resume {target}", ["train", "--resume", target], [words]))
    cases += [
        ("simulate --fusion two", [*_BASE["simulate"], "--fusion", "sum,consensus"], ["give one fusion mode"]),
        ("compare --fusion empty", [*_BASE["compare"], "--fusion", ""], ["--fusion: give at least one value"]),
        ("compare --fusion avg", [*_BASE["compare"], "--fusion", "avg"], ["unknown fusion mode 'avg'"]),
        ("evaluate worlds past 2**31", [*_BASE["evaluate"], "--first-world", str(2 ** 31 - 1), "--worlds", "2"],
         ["must lie in [0, 2147483648)"]),
        ("simulate into another kind's folder", [*_BASE["simulate"], "--out", "o_optrun"],
         ["holds a csc optimize run, not simulate results"]),
        ("train --resume with --config", ["train", "--resume", "o_done", "--config", _PPO], ["--config"]),
        ("train --name escaping", ["train", "--config", _PPO, "--name", "../x"], ["--name '../x'"]),
        ("optimize ray unreachable", [*_BASE["optimize"], "--executor", "ray", "--address", "127.0.0.1:1"],
         ["127.0.0.1:1"]),
    ]
    return cases


_RUNNER = r'''
import contextlib, io, json, sys
from csc_env.cli.main import main

def run(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 2
        except BaseException as e:
            import traceback
            traceback.print_exc(file=err)
            rc = "exception"
    return rc, err.getvalue()

if __name__ == "__main__":
    print(json.dumps([run(argv) for argv in json.load(sys.stdin)]))
'''


def test_every_subcommand_refuses_bad_values_with_one_line(tmp_path):
    import json
    import os
    import subprocess
    import sys

    pytest.importorskip("stable_baselines3")
    from csc_env.runs.folders import RunFolder

    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "adir").mkdir()
    (tmp_path / "bin.yaml").write_bytes(b"\x00\xff\xfe\x81" * 10)
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    (tmp_path / "scalar.yaml").write_text("42\n")
    (tmp_path / "unknown.yaml").write_text("nonsense: 1\n")
    for name, kind in (("o_done", "simulate"), ("o_optrun", "optimize")):
        with RunFolder(tmp_path / name, kind=kind).open(fresh=True) as run:
            (tmp_path / name / "x.json").write_text("{}")
            run.finish(["x.json"])
    (tmp_path / "runner.py").write_text(_RUNNER)
    cases = _cli_cases()
    env = dict(os.environ, PYTHONPATH=str(_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, str(tmp_path / "runner.py")], input=json.dumps([c[1] for c in cases]),
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    results = json.loads(r.stdout.strip().splitlines()[-1])
    bad = []
    for (case, argv, words), (rc, err) in zip(cases, results):
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        last = lines[-1] if lines else ""
        own = [ln for ln in lines if ln.startswith("csc ")]
        ok = (rc == 2 and "Traceback" not in err and all(w in last for w in words)
              and (last.startswith("csc ") and len(own) == 1 or "error: argument" in last))
        if not ok:
            bad.append((case, rc, err.strip()[-400:]))
    assert not bad, "\n".join(map(str, bad))
    assert not (tmp_path / "x").exists()  # --name ../x wrote nothing outside --runs-dir
    for out in ("o_sim", "o_cmp", "o_ev", "o_opt", "o_tr"):  # refused runs leave no folder
        assert not (tmp_path / out).exists(), out


@pytest.mark.parametrize("out", ["/", "~"])
def test_a_filesystem_root_or_the_home_folder_is_no_results_folder(out, capsys):
    from csc_env.cli.main import main

    assert main(["simulate", "--config", "small", "--no-figures", "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "refusing to use" in err and "--out" in err
