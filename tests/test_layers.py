"""Package layering, the policy registry, the read-only SimView, the shared CLI vocabulary."""

import ast
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from csc_env.cli.main import build_parser, main, subcommand_parsers
from csc_env.config import ConfigError, load_config
from csc_env.core import Simulation
from csc_env.policy import SimView, make_policy, policy_names

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")


# ------------------------------------------------------------------ layers
def _imported_top_packages(pkg: str) -> dict:
    """{file: set of top-level packages imported anywhere in it} for every module of pkg."""
    out = {}
    for path in (ROOT / pkg).rglob("*.py"):
        tops = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                tops |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                tops.add(node.module.split(".")[0])
        out[path.relative_to(ROOT)] = tops
    return out


@pytest.mark.parametrize("pkg, forbidden", [
    ("csc_env", {"baselines", "train"}),
    ("baselines", {"train", "torch", "stable_baselines3"}),
])
def test_packages_import_downward_only(pkg, forbidden):
    bad = {str(f): sorted(t & forbidden) for f, t in _imported_top_packages(pkg).items()
           if t & forbidden}
    assert not bad, f"{pkg} imports a higher layer: {bad}"


def test_importing_the_lower_layers_loads_no_higher_one():
    code = ("import sys, csc_env, csc_env.experiment.missions, csc_env.experiment.runner, csc_env.policy, "
            "csc_env.cli.experiments, csc_env.cli.main, csc_env.optimize.run, csc_env.optimize.report\n"
            "a = sorted(m for m in ('baselines', 'train', 'torch', 'stable_baselines3') if m in sys.modules)\n"
            "import baselines, csc_baselines.gradient, csc_baselines.lawnmower, csc_baselines.random_policy\n"
            "b = sorted(m for m in ('train', 'torch', 'stable_baselines3') if m in sys.modules)\n"
            "import csc_train.registry, csc_train.cli\n"
            "c = sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules)\n"
            "print(a, b, c)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] [] []"


# ------------------------------------------------------------------ registry
def test_registry_lists_every_spec_and_rejects_unknown_ones():
    names = policy_names()
    for n in ("gradient", "gradient-exact", "gradient-iter", "lawnmower", "random", "ppo:PATH"):
        assert n in names
    with pytest.raises(ConfigError) as err:
        make_policy("zigzag", load_config(SMALL))
    assert "unknown policy 'zigzag'" in str(err.value)
    assert all(n in str(err.value) for n in names)  # the error lists the registered names
    with pytest.raises(ConfigError, match="ppo:PATH"):
        make_policy("ppo", load_config(SMALL))
    with pytest.raises(ConfigError, match="takes no argument"):
        make_policy("random:3", load_config(SMALL))


def test_learned_policy_without_torch_names_the_extra(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "torch" else real(name, *a))
    with pytest.raises(ConfigError) as err:
        make_policy(f"ppo:{ROOT / 'train' / 'checkpoints' / 'ppo_small.zip'}", load_config(SMALL))
    msg = str(err.value)
    assert "\n" not in msg and 'pip install "csc-env[rl]"' in msg


def test_a_provider_that_cannot_load_fails_loudly(monkeypatch, capsys):
    import importlib.metadata as md

    import csc_env.cli.main as cli

    class Broken:
        name, value = "broken", "no_such_module:register"

        def load(self):
            raise ModuleNotFoundError("No module named 'no_such_module'")

    real = md.entry_points
    monkeypatch.setattr(md, "entry_points", lambda group=None: (
        list(real(group=group)) + [Broken()] if group == cli.COMMAND_ENTRY_POINT_GROUP
        else real(group=group)))
    assert main(["simulate", "--help"]) == 2
    err = capsys.readouterr().err
    assert "broken" in err and "no_such_module" in err and "Traceback" not in err


# ------------------------------------------------------------------ SimView
def _walk(obj, depth=0, seen=None):
    """Every object reachable from obj through public and private attributes (depth 3)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 3:
        return
    seen.add(id(obj))
    yield obj
    if isinstance(obj, (np.ndarray, str, bytes, int, float, bool, tuple, type(None))):
        if isinstance(obj, tuple):
            for v in obj:
                yield from _walk(v, depth + 1, seen)
        return
    for name in dir(obj):
        if name.startswith("__") and name not in ("__dict__",):
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                v = getattr(obj, name)
        except Exception:
            continue
        if callable(v) and not isinstance(v, np.ndarray):
            continue
        yield from _walk(v, depth + 1, seen)


def test_policy_cannot_reach_the_targets():
    sim = Simulation(load_config(SMALL), batch=2)
    sim.reset(world_seeds=[0, 1])
    view = SimView(sim)
    with pytest.raises(TypeError):
        vars(view)  # no __dict__: the simulation is not stored on the view
    assert not hasattr(view, "targets") and not hasattr(view, "target_id")
    assert not hasattr(view, "first_sight") and not hasattr(view, "worlds")
    for obj in _walk(view):
        assert not isinstance(obj, Simulation)
        if isinstance(obj, np.ndarray):
            assert not np.shares_memory(obj, sim.targets) and not np.shares_memory(obj, sim.target_id)
    for bound in (view.team_uncertainty, view.voronoi_moments, view.inside_own_area):
        assert not isinstance(getattr(bound, "__self__", None), Simulation)
    with pytest.raises(AttributeError):
        view.pos = np.zeros(3)
    for arr in (view.pos, view.heading, view.phi, view.log_odds, view.team_uncertainty(),
                view.voronoi_moments()[1]):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[...] = 0
    np.testing.assert_array_equal(view.pos, sim.pos)
    np.testing.assert_array_equal(view.phi, sim.phi)


@pytest.mark.parametrize("mode, expected", [("consensus", [1 / 3, 1.0, 0.5, 0.5]),
                                            ("sum", [1.0] * 4), ("none", [1.0] * 4)])
def test_the_look_scale_by_hand_through_the_view(mode, expected):
    """A look's factor on its team's map: 1/N_team under consensus (teams of 3, 1, 2, 2), 1 with
    sum or none; the view's is a read-only copy, the greedy kernels' a writable one."""
    from csc_baselines.greedy import look_scale

    cfg = load_config(SMALL, overrides={"fusion.mode": mode,
                                        "mission.design.team_sizes": [3, 1, 2, 2]})
    sim = Simulation(cfg, batch=1)
    view = SimView(sim)
    np.testing.assert_allclose(view.look_scale, expected, rtol=1e-15)
    assert not view.look_scale.flags.writeable
    assert not np.shares_memory(view.look_scale, sim.look_scale)
    scale = look_scale(view)
    np.testing.assert_allclose(scale, expected, rtol=1e-15)
    assert scale.flags.writeable and scale.dtype == np.float64


def test_run_missions_hands_policies_the_view():
    from csc_env.experiment.missions import run_missions
    from csc_env.policy import Policy

    seen = []

    class Spy(Policy):
        def reset(self, sim, seed=None):
            seen.append((type(sim), seed))

        def act(self, sim, obs=None):
            seen.append(type(sim))
            return np.zeros((sim.batch, sim.n_agents))

    cfg = load_config(SMALL, overrides={"mission.duration_s": 4.0})
    run_missions(cfg, Spy(), world_seeds=[5, 6], record_paths=False)
    assert seen[0] == (SimView, 0)  # policy seed 0 whatever the first world
    assert set(seen[1:]) == {SimView}


# ------------------------------------------------------------------ CLI vocabulary
RESULT_COMMANDS = ("simulate", "compare", "evaluate", "optimize", "report", "train")


def _options(parser):
    return {s: a for a in parser._actions for s in a.option_strings}


def test_every_subcommand_has_the_shared_flags():
    subs = subcommand_parsers(build_parser())
    assert set(RESULT_COMMANDS) <= set(subs)
    for name in RESULT_COMMANDS:
        opts = _options(subs[name])
        for flag in ("--config", "--set", "--out", "--quiet"):
            assert flag in opts, (name, flag)
        assert opts["--set"].default is None and isinstance(opts["--set"], type(opts["--set"]))
        assert opts["--quiet"].dest == "quiet"
        fmt = subs[name]._get_formatter()
        for a in subs[name]._actions:  # help never shows a default twice, nor "(default: None)"
            text = fmt._expand_help(a) if a.help and a.help != "==SUPPRESS==" else ""
            assert text.count("(default") <= 1 and "(default: None)" not in text, (name, text)
    workers = {n: _options(subs[n])["--workers"].default for n in ("compare", "evaluate", "optimize")}
    assert len(set(workers.values())) == 1, workers
    for n in ("compare", "evaluate"):
        o = _options(subs[n])
        assert (o["--worlds"].default, o["--first-world"].default) == (30, 0)
    assert _options(subs["optimize"])["--executor"].help


@pytest.mark.parametrize("cmd", ["simulate", "compare", "evaluate"])
def test_out_and_set_are_checked_before_flying(tmp_path, capsys, cmd):
    f = tmp_path / "file"
    f.write_text("x")
    assert main([cmd, "--config", SMALL, "--out", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"csc {cmd}: --out") and err.count("\n") == 1 and "Traceback" not in err
    assert main([cmd, "--config", SMALL, "--set", "uav.altitude_m=[1, 2", "--out",
                 str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"csc {cmd}: --set uav.altitude_m") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_out_under_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["optimize", "--config", SMALL, "--out", str(f / "sub"), "--quiet"]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_compare_table_title_keeps_min_max(tmp_path, capsys):
    assert main(["compare", "--config", SMALL, "--worlds", "2", "--policies", "lawnmower",
                 "--fusion", "consensus", "--no-figures", "--out", str(tmp_path / "c"),
                 "--set", "mission.duration_s=6"]) == 0
    out = capsys.readouterr().out
    assert "(mean ± sd [min, max])" in out


def test_report_default_folder_is_named_after_the_budget():
    from csc_env.optimize.report import default_out

    assert default_out("runs/x", 40) == Path("runs/x/report_40agents")
    assert default_out("runs/x") == Path("runs/x/report_best")
