"""The shape of the tree (docs/architecture.md): no import cycle among the project's modules
(imports inside functions included), no underscore name imported across modules, imports inside
functions only for heavy optional dependencies, docs naming only paths that exist, and import
names that a user's own ``train.py`` / ``baselines`` cannot shadow.

The module graph is read with ``ast`` from the sources, under the import names the folders
install as (``[tool.setuptools.package-dir]`` of ``pyproject.toml``), so it needs nothing outside
the repository.
"""

from __future__ import annotations

import ast
import glob
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"csc_env": "csc_env", "csc_baselines": "baselines", "csc_train": "train"}

#: third-party modules heavy or optional enough to import where they are used
HEAVY = {"torch", "stable_baselines3", "supersuit", "torchrl", "tensordict", "benchmarl", "ray",
         "matplotlib", "tensorboard"}
#: project imports inside functions kept on purpose, with the reason
LAZY_ON_PURPOSE = {
    # `import csc_env` stays light (configs, the core): the env module (pettingzoo, gymnasium,
    # observation kernels) loads on first use of csc_env.parallel_env / env / raw_env
    ("csc_env", "csc_env.envs.csc_v0"): "the env module loads on first use",
    ("csc_env", "pettingzoo"): "registration with PettingZoo's registry",
}


def test_package_dir_mapping_matches_the_folders():
    tomllib = pytest.importorskip("tomllib")
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert tool["package-dir"] == {"csc_baselines": "baselines", "csc_train": "train"}
    listed = set(tool["packages"])
    found = set()
    for name, folder in PACKAGES.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *rel)))
    assert listed == found  # every package folder is installed, under its import name


def _modules() -> dict:
    """``{dotted import name: path}`` of every module of the project."""
    out = {}
    for name, folder in PACKAGES.items():
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT / folder).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            out[".".join((name, *rel))] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """``(node, module imported, inside a function)`` of every import of ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    parent = {c: n for n in ast.walk(tree) for c in ast.iter_child_nodes(n)}

    def in_function(node) -> bool:
        while node in parent:
            node = parent[node]
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                return True
        return False

    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                mod = ".".join(base[:len(base) - node.level + 1] + ([mod] if mod else []))
            mods = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in MODULES else mod for a in node.names]
        else:
            continue
        inner = in_function(node)
        for m in mods:
            yield node, m, inner


def _graph() -> dict:
    graph = {}
    for name, path in MODULES.items():
        deps = {m for _, m, _ in _imports(name, path) if m in MODULES and m != name}
        if path.name == "__init__.py":  # a package re-exporting its own submodules is no cycle
            deps = {d for d in deps if not d.startswith(name + ".")}
        graph[name] = deps
    return graph


def _cycles(graph: dict) -> list:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_counting_imports_inside_functions():
    assert len(MODULES) > 60
    assert _cycles(_graph()) == []


def test_no_underscore_name_imported_from_another_module():
    """A private name stays in its module; a private module (``_greedy_kernels``) is imported
    only from its own package."""
    bad = set()
    for name, path in MODULES.items():
        here = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node, mod, _ in _imports(name, path):
            if not isinstance(node, ast.ImportFrom):
                continue
            src = mod if mod not in MODULES or path.name == "__init__.py" else mod
            for a in node.names:
                full = f"{node.module}.{a.name}" if node.module else a.name
                where = f"{path.relative_to(ROOT)}:{node.lineno}"
                if full in MODULES:  # `from pkg import _module`
                    if a.name.startswith("_") and full.rsplit(".", 1)[0] != here:
                        bad.add(f"{where}: private module {full}")
                elif (node.module or "").split(".")[0] in PACKAGES:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        bad.add(f"{where}: {a.name} from {node.module}")
                    leaf = (node.module or "").rsplit(".", 1)
                    if leaf[-1].startswith("_") and leaf[0] != here:
                        bad.add(f"{where}: private module {node.module}")
            del src
    assert sorted(bad) == []


def _heavy_modules() -> set:
    """Project modules whose import loads a heavy dependency (directly or through another
    project module imported at their top)."""
    top = {name: {m for _, m, inner in _imports(name, path) if not inner}
           for name, path in MODULES.items()}
    heavy = {n for n, deps in top.items() if any(d.split(".")[0] in HEAVY for d in deps)}
    while True:
        more = {n for n, deps in top.items() if n not in heavy and deps & heavy}
        if not more:
            return heavy
        heavy |= more


def test_imports_inside_functions_only_for_heavy_optional_dependencies():
    heavy = _heavy_modules()
    assert "csc_train.sb3.ppo" in heavy and "csc_env.experiment.runner" not in heavy
    bad = []
    for name, path in MODULES.items():
        for node, mod, inner in _imports(name, path):
            if not inner or mod.split(".")[0] in HEAVY or mod in heavy:
                continue
            if (name, mod) in LAZY_ON_PURPOSE or (name, mod.split(".")[0]) in LAZY_ON_PURPOSE:
                continue
            if name.endswith(".registry") and mod.split(".")[0] == name.split(".")[0]:
                continue  # a registry imports an entry's module when the entry is built
            if name in ("csc_env.cli.optimize", "csc_train.cli") and mod.split(".")[0] in PACKAGES:
                continue  # a command's implementation when the command runs: csc's parser stays light
            bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {mod}")
    assert bad == []


def test_building_the_csc_parser_loads_no_command_implementation():
    code = ("import sys, csc_env.cli.main as m\n"
            "m.build_parser()\n"
            "print(sorted(x for x in ('pymoo', 'torch', 'csc_env.optimize.run', 'csc_train.bc.config',\n"
            "                         'csc_train.marl.benchmarl_run', 'csc_train.rllib.rllib_run') if x in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_scripted_use_never_loads_torch_ray_or_matplotlib():
    code = ("import sys, csc_env\n"
            "from csc_env.config import load_config\n"
            "from csc_env.policy import make_policy\n"
            "from csc_env.experiment.runner import fly\n"
            "import csc_env.optimize.run, csc_env.cli.main\n"
            "cfg = load_config('small', overrides={'mission.duration_s': 4.0})\n"
            "fly(cfg, make_policy('gradient', cfg), [0])\n"
            "print(sorted(m for m in ('torch', 'ray', 'matplotlib', 'stable_baselines3') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --- docs name only paths that exist --------------------------------------------------------

_EXT = r"(py|md|yaml|yml|zip|png|csv|json|txt|toml|gif|npy)"
_PATH = re.compile(r"`([A-Za-z0-9_.\-/]+(?:\." + _EXT + r"|/))`")


def test_every_backticked_repository_path_in_the_docs_exists():
    roots = set(os.listdir(ROOT))
    missing = []
    for f in ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")):
        for n, line in enumerate((ROOT / f).read_text().splitlines(), 1):
            for m in _PATH.finditer(line):
                p = m.group(1)
                if p.split("/")[0] not in roots or "/" not in p.rstrip("/"):
                    continue  # run outputs (runs/, results/) and bare file names
                if not (ROOT / p).exists() and not glob.glob(str(ROOT / p)):
                    missing.append(f"{f}:{n}: {p}")
    assert missing == []


def test_the_docs_path_check_catches_a_missing_path(tmp_path):
    line = "see `csc_env/no_such_module.py` and `csc_env/core/`"
    found = [m.group(1) for m in _PATH.finditer(line)]
    assert found == ["csc_env/no_such_module.py", "csc_env/core/"]
    assert not (ROOT / found[0]).exists() and (ROOT / found[1]).is_dir()


# --- import names a user's own files cannot shadow -------------------------------------------

USER_CHECK = r"""
import subprocess, sys
import csc_env, pettingzoo
from csc_env.config import ConfigError, load_config
from csc_env.policy import make_policy, policy_names

env = pettingzoo.make("parallel", "csc/csc-v0", config="small")
obs, _ = env.reset(seed=0)
assert len(obs) == 8
cfg = load_config("small")
built = []
for name in policy_names(with_args=False):
    spec = {"ppo": "ppo:ppo_small", "benchmarl": "benchmarl:no_such_run", "rllib": "rllib:no_such_run",
            "planner-seeded": "planner-seeded:gradient"}.get(name, name)
    try:
        built.append(type(make_policy(spec, cfg)).__module__)
    except ConfigError as exc:  # a checkpoint that is not there: the loader was reached
        assert "no_such_run" in str(exc), (spec, exc)
        built.append("missing-checkpoint")
print(" ".join(built))
"""


def _run_side_by_side(jobs: dict, timeout: float = 300) -> dict:
    """``{key: (argv, cwd)}`` -> ``{key: CompletedProcess}``, every command started at once (they
    are independent) and none left running whatever happens."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    procs = {k: subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for k, (argv, cwd) in jobs.items()}
    try:
        out = {}
        for k, p in procs.items():  # a process blocked on a full pipe goes on when read
            stdout, stderr = p.communicate(timeout=timeout)
            out[k] = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
        return out
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()


def test_a_users_own_train_and_baselines_do_not_shadow_the_project(tmp_path):
    pytest.importorskip("torch")
    # a user's folder with train.py and baselines.py, and one with a train/ package (the other
    # common layout) beside baselines.py
    mod, pkg = tmp_path / "modules", tmp_path / "package"
    for d in (mod, pkg):
        d.mkdir()
        (d / "baselines.py").write_text("raise SystemExit('the user baselines.py was imported')\n")
        (d / "check.py").write_text(USER_CHECK)
    (mod / "train.py").write_text("raise SystemExit('the user train.py was imported')\n")
    (pkg / "train").mkdir()
    (pkg / "train" / "__init__.py").write_text("raise SystemExit('the user train/ package was imported')\n")
    # every csc subcommand, from the same folder
    csc = Path(sys.executable).with_name("csc")
    cmd = [str(csc)] if csc.exists() else [sys.executable, "-m", "csc_env.cli.main"]
    subs = ("simulate", "compare", "evaluate", "optimize", "report", "train")
    jobs = {"modules": ([sys.executable, "check.py"], mod), "package": ([sys.executable, "check.py"], pkg),
            "simulate": ([*cmd, "simulate", "--config", "small", "--set", "mission.duration_s=4",
                          "--no-figures", "--quiet", "--out", str(mod / "sim")], mod)}
    jobs.update({f"{sub} --help": ([*cmd, sub, "--help"], mod) for sub in subs})
    runs = _run_side_by_side(jobs)
    for key in ("modules", "package"):
        assert runs[key].returncode == 0, (key, runs[key].stderr[-3000:])
        mods = runs[key].stdout.split()
        assert "csc_baselines.gradient" in mods and "csc_train.sb3.policy" in mods, key
    for sub in subs:
        r = runs[f"{sub} --help"]
        assert r.returncode == 0 and "usage: csc " + sub in r.stdout, (sub, r.stderr[-2000:])
    assert runs["simulate"].returncode == 0, runs["simulate"].stderr[-2000:]
    assert (mod / "sim" / "metrics.json").is_file()
