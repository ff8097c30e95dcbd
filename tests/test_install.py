"""Install like a user: dependencies by use, presets and checkpoints by name, the missing-extra
message, and (packaging) a wheel and an sdist that work outside the checkout."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import tarfile
import tempfile
import venv
import zipfile
from pathlib import Path

import pytest

from csc_env.config import presets
from csc_env.cli.main import main
from csc_env.config import ConfigError, config_to_dict, load_config
from csc_env.extras import MissingExtraError, require

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
CPU_INDEX = "https://download.pytorch.org/whl/cpu"


# --- dependencies by use -------------------------------------------------------------------

def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(reqs) -> set:
    import re

    return {re.split(r"[\s<>=!\[;~]", r, maxsplit=1)[0].lower() for r in reqs}


def test_base_install_has_no_torch_sb3_supersuit_tensorboard_or_ray():
    proj = _pyproject()["project"]
    base = _names(proj["dependencies"])
    assert not base & {"torch", "stable-baselines3", "supersuit", "tensorboard", "ray"}
    extras = proj["optional-dependencies"]
    assert _names(extras["rl"]) >= {"torch", "stable-baselines3", "supersuit", "tensorboard"}
    assert _names(extras["ray"]) == {"ray"}
    assert "csc-env[rl,ray,marl,rllib]" in extras["dev"]  # CI tests every extra
    assert _names(extras["dev"]) >= {"pytest", "pytest-timeout", "pytest-xdist", "hypothesis", "build"}


def test_require_passes_for_installed_modules():
    require("rl", "numpy", "yaml")  # raises nothing


def test_require_names_the_extra_and_the_pip_command_on_one_line():
    with pytest.raises(MissingExtraError) as err:
        require("rl", "numpy", "csc_no_such_module")
    msg = str(err.value)
    assert isinstance(err.value, ConfigError)
    assert "\n" not in msg
    assert 'pip install "csc-env[rl]"' in msg and CPU_INDEX in msg
    assert msg.endswith("not installed: csc_no_such_module")
    with pytest.raises(MissingExtraError, match=r'pip install "csc-env\[ray\]"; not installed: ray_x'):
        require("ray", "ray_x")


@pytest.mark.parametrize("argv", [["train"], ["evaluate"],
                                  ["simulate", "--config", "small", "--policy", "ppo:ppo_small"]])
def test_rl_commands_without_torch_print_the_extra_and_exit_2(argv, monkeypatch, capsys, tmp_path):
    """With torch and SB3 absent (``sys.modules[name] = None`` hides an installed module)."""
    for mod in ("torch", "stable_baselines3"):
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith(f"csc {argv[0]}: ")
    assert 'the [rl] extra' in err and 'pip install "csc-env[rl]"' in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_ray_executor_without_ray_names_the_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    monkeypatch.chdir(tmp_path)
    assert main(["optimize", "--config", "tiny_nsga2", "--executor", "ray", "--out", "o"]) == 2
    assert 'pip install "csc-env[ray]"' in capsys.readouterr().err


def test_ray_sessions_go_to_a_short_folder_of_the_test_session():
    """tests/conftest.py points Ray (``RAY_TMPDIR``) at a folder of this test session's own in
    the system's temp dir, not ``/tmp/ray``, short enough that the socket path of a Ray
    session in it (``ray/session_<date>_<time>_<us>_<pid>/sockets/plasma_store``, a 7-digit
    pid at most) fits in the 107 bytes of an ``AF_UNIX`` address, with pytest-xdist too."""
    ray_tmp = Path(os.environ["RAY_TMPDIR"])
    assert ray_tmp.is_dir() and ray_tmp.parent.resolve() == Path(tempfile.gettempdir()).resolve()
    assert ray_tmp.name.startswith("csc-ray-") and ray_tmp != Path("/tmp/ray")
    socket = ray_tmp / "ray" / "session_2026-12-25_04-56-49_052501_4194304" / "sockets" / "plasma_store"
    assert len(str(socket)) <= 107, socket


# --- configs and checkpoints by name ---------------------------------------------------------

def test_one_source_of_truth_for_the_presets():
    """``csc_env/config/shipped`` is the repository's ``configs/`` itself (a symlink), not a copy."""
    link = ROOT / "csc_env" / "config" / "shipped"
    if (ROOT / ".git").exists():  # a checkout: the link itself
        assert link.is_symlink() and os.readlink(link) == "../../configs"
        assert presets.presets_dir().resolve() == CONFIGS.resolve()
    else:  # an unpacked sdist: the build's copies, identical to configs/
        for p in CONFIGS.glob("*.yaml"):
            assert (link / p.name).read_bytes() == p.read_bytes()
    assert presets.preset_names() == sorted(p.stem for p in CONFIGS.glob("*.yaml"))
    assert {"paper", "small", "paper_nsga2", "tiny_nsga2", "ppo_small"} <= set(presets.preset_names())


@pytest.mark.parametrize("spelling", ["{}", "{}.yaml", "configs/{}.yaml"])
@pytest.mark.parametrize("name", ["paper", "small", "paper_nsga2", "tiny_nsga2"])
def test_presets_by_name_from_any_folder(name, spelling, tmp_path, monkeypatch):
    want = config_to_dict(load_config(CONFIGS / f"{name}.yaml"))
    monkeypatch.chdir(tmp_path)  # no configs/ here
    assert presets.resolve_config(spelling.format(name)).samefile(CONFIGS / f"{name}.yaml")
    assert config_to_dict(load_config(spelling.format(name))) == want


def test_small_inherits_from_paper_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = load_config("small")
    assert cfg.region.width_m == 2000.0        # small.yaml
    assert cfg.uav.fov_half_angle_rad == 0.4   # from paper.yaml through base:


def test_a_file_wins_over_a_preset_of_the_same_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper.yaml").write_text("mission:\n  duration_s: 30.0\n")
    assert load_config("paper.yaml").mission.duration_s == 30.0   # the local file
    assert load_config("paper").mission.duration_s == 120.0       # no file "paper": the preset
    (tmp_path / "small.yaml").write_text("base: paper.yaml\nuav:\n  altitude_m: 500.0\n")
    (tmp_path / "mine.yaml").write_text("base: small.yaml\n")
    cfg = load_config(tmp_path / "mine.yaml")   # base: small.yaml is the file beside it
    assert (cfg.uav.altitude_m, cfg.mission.duration_s, cfg.region.width_m) == (500.0, 30.0, 10000.0)


def test_unknown_config_lists_the_presets(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for bad in ("papr", "configs/papr.yaml", "elsewhere/paper.yaml"):
        with pytest.raises(ConfigError, match=r"config file not found: .*presets: .*paper, paper_nsga2"):
            load_config(bad)


def test_training_config_by_name(tmp_path, monkeypatch):
    from csc_train.config import load_train_config

    monkeypatch.chdir(tmp_path)
    tc = load_train_config("ppo_small")
    assert tc.env_overrides == {"env.obs_window": 11}
    assert tc.load_env_config().region.width_m == 2000.0  # env_config: small.yaml beside it


def test_shipped_checkpoint_by_name(tmp_path, monkeypatch):
    from csc_train import shipped

    ckpt = ROOT / "train" / "checkpoints" / "ppo_small.zip"
    assert shipped.shipped_checkpoint("ppo_small").samefile(ckpt)
    assert shipped.shipped_checkpoint("ppo_small.zip").samefile(ckpt)
    assert "ppo_small" in shipped.checkpoint_names()
    with pytest.raises(ConfigError, match="no shipped checkpoint 'nope'; shipped: .*ppo_small"):
        shipped.shipped_checkpoint("nope")
    monkeypatch.chdir(tmp_path)
    for spelling in ("ppo_small", "ppo_small.zip", "train/checkpoints/ppo_small.zip"):
        assert shipped.resolve_checkpoint(spelling).samefile(ckpt)
    assert shipped.resolve_checkpoint("runs/x/best.zip") == Path("runs/x/best.zip")  # left to the loader


# --- packaging: wheel and sdist, installed outside the checkout --------------------------------

def _main_command() -> str:
    """The README's main command (the part after ``&&`` of its first set-up line)."""
    lines = (ROOT / "README.md").read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("# install and run the main job"))
    install, cmd = lines[i + 1].split(" && ", 1)
    assert install.startswith("pip install ")
    return cmd


def test_ci_runs_exactly_the_readme_test_command():
    lines = (ROOT / "README.md").read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("# install and run the tests"))
    test_cmd = lines[i + 1]
    # CI reaches the package registries only: the test command itself needs no other index, and
    # the README tells users elsewhere how to get CPU-only torch first
    assert test_cmd == 'pip install -e ".[dev]" && python -m pytest -q -m "not slow" -n 2 --dist loadfile'
    assert "pip install torch --index-url https://download.pytorch.org/whl/cpu" in (ROOT / "README.md").read_text()
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith(("#", "set ", "cd "))]
    assert ci == [test_cmd]
    assert _main_command().startswith("csc compare --config paper ")


@pytest.mark.packaging
def test_wheel_and_sdist_install_and_run_outside_the_checkout(tmp_path):
    """Build both (offline: ``--no-isolation``), check their contents, install the wheel into a
    fresh venv that cannot see the checkout, and run the README's main command from elsewhere.

    The fresh venv reuses the heavy dependencies of this interpreter through a ``.pth`` file
    listing its site-packages folders (a ``.pth`` entry adds a folder without running the
    ``.pth`` files in it, so no editable install of the checkout comes along)."""
    pytest.importorskip("build")
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                   check=True, capture_output=True, text=True)
    (whl,) = dist.glob("*.whl")
    (sdist,) = dist.glob("*.tar.gz")

    names = set(zipfile.ZipFile(whl).namelist())
    presets_in = {n for n in names if n.startswith("csc_env/config/shipped/") and n.endswith(".yaml")}
    assert presets_in == {f"csc_env/config/shipped/{p.name}" for p in CONFIGS.glob("*.yaml")}
    assert "csc_train/checkpoints/ppo_small.zip" in names
    # the folders baselines/ and train/ install under their import names only
    assert not {n for n in names if n.startswith(("baselines/", "train/"))}
    with tarfile.open(sdist) as tf:
        members = {m.name.split("/", 1)[1]: m for m in tf.getmembers() if "/" in m.name}
    for p in CONFIGS.glob("*.yaml"):
        assert members[f"configs/{p.name}"].isfile() and members[f"csc_env/config/shipped/{p.name}"].isfile()
    for rel in ("docs/model.md", "train/checkpoints/ppo_small.zip", "README.md", "pyproject.toml"):
        assert members[rel].isfile(), rel

    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site_dir = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                   check=True, capture_output=True, text=True).stdout.strip())
    # every site-packages folder of this interpreter, wherever it lives (a venv inside the
    # checkout, .venv, included); none holds the checkout's code: an editable install is a
    # finder that only its own .pth file activates, and .pth files in these folders are not run
    deps = [p for p in sys.path if p.endswith(("site-packages", "dist-packages")) and Path(p).is_dir()]
    (site_dir / "_csc_test_deps.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "--no-index", "-q", str(whl)], check=True, capture_output=True, text=True)

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    where = subprocess.run([str(py), "-c", "import csc_env, csc_baselines, csc_train, csc_env.config.presets as p, csc_train.shipped as s; "
                            "print(csc_env.__file__); print(csc_baselines.__file__); print(csc_train.__file__); "
                            "print(p.resolve_config('paper')); print(s.shipped_checkpoint('ppo_small')); "
                            "c = csc_env.load_config('small'); "  # base: paper.yaml, inside the wheel
                            "assert (c.region.width_m, c.uav.fov_half_angle_rad) == (2000.0, 0.4), c"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout.split()
    for f in where:
        assert Path(f).resolve().is_relative_to(site_dir.resolve()), f

    cmd = shlex.split(_main_command())
    assert cmd[0] == "csc"
    run = subprocess.run([str(env_dir / "bin" / "csc"), *cmd[1:]], cwd=work, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    out = work / cmd[cmd.index("--out") + 1]
    assert (out / "compare.csv").is_file() and (out / "compare.png").is_file()
