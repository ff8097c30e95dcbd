"""``csc train`` and ``csc evaluate``: PPO training runs and the learned-vs-scripted table.

Registered by :mod:`csc_env.cli`; heavy imports (torch, SB3) happen only when a command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]


#: --algo values: SB3's PPO, BenchMARL's algorithms, RLlib's multi-agent PPO
_BENCHMARL_ALGOS = ("mappo", "ippo", "maddpg", "iddpg", "masac", "isac", "qmix", "vdn", "iql")
ALGOS = ("ppo",) + _BENCHMARL_ALGOS + ("rllib-ppo",)


def _train(args) -> int:
    algo = args.algo or "ppo"
    if args.config is None:  # each backend's own default run config
        args.config = {"ppo": "configs/ppo_small.yaml", "rllib-ppo": "configs/rllib_small.yaml"}.get(
            algo, "configs/benchmarl_small.yaml")
    if algo != "ppo" and (args.total_steps is not None or args.resume or args.adapter):
        from csc_env.config import ConfigError

        raise ConfigError("--total-steps, --resume and --adapter apply to --algo ppo (SB3) only; "
                          "use --max-iters")
    if algo in _BENCHMARL_ALGOS:
        from .benchmarl_run import BenchMARLArgs, train_benchmarl

        exp = train_benchmarl(BenchMARLArgs(
            config=args.config, algo=algo, seed=args.seed, max_iters=args.max_iters,
            name=args.name, runs_dir=args.runs_dir, progress=not args.no_progress))
        print(f"csc train: {exp.total_frames} frames ({algo}, BenchMARL); run folder "
              f"{exp.folder_name} (checkpoints/, csv and tensorboard logs); "
              f"policy spec benchmarl:{exp.folder_name}")
        return 0
    if algo == "rllib-ppo":
        from .rllib_run import RLlibArgs, train_rllib

        res = train_rllib(RLlibArgs(
            config=args.config, seed=args.seed, max_iters=args.max_iters, name=args.name,
            runs_dir=args.runs_dir, address=args.address))
        print(f"csc train: {res.env_steps} env steps (RLlib PPO, {res.n_env_runners} env runners); "
              f"run folder {res.run_dir}; policy spec rllib:{res.checkpoint}")
        return 0
    if args.address is not None or args.max_iters is not None:
        from csc_env.config import ConfigError

        raise ConfigError("--address and --max-iters apply to --algo rllib-ppo / BenchMARL "
                          "algorithms only")
    from .ppo import Args, train

    a = Args(config=args.config, total_steps=args.total_steps, seed=args.seed, name=args.name,
             resume=args.resume, runs_dir=args.runs_dir, progress=not args.no_progress,
             adapter=args.adapter)
    model = train(a)
    print(f"csc train: {model.num_timesteps} agent-steps; run folder {model.csc_run_dir} "
          f"(best.zip, final.zip, evaluations.csv, tb/)")
    return 0


def _evaluate(args) -> int:
    from csc_env.config import load_config

    from .evaluate import evaluate_policies, markdown_table, write_results

    import torch

    # one thread: matmul reduction order, hence every learned action, is then the same on every
    # machine and run (with 2 threads f2 can differ in the 6th digit)
    torch.set_num_threads(1)
    cfg = load_config(args.config)
    specs = [s for s in args.policies.split(",") if s.strip()]
    res = evaluate_policies(cfg, specs, worlds=args.worlds, first_world_seed=args.first_world,
                            progress=not args.no_progress)
    out = Path(args.out) if args.out else Path("results") / f"evaluate_{Path(args.config).stem}"
    title = (f"csc evaluate: {Path(args.config).name}, {cfg.n_agents} UAVs, "
             f"{cfg.region.nx}x{cfg.region.ny} cells, {cfg.mission.n_steps} steps")
    write_results(res, out, title)
    print(markdown_table(res["summary"]), end="")
    print(f"wrote {out}/summary.md, summary.csv, per_world.csv, summary.json, evaluate.png")
    return 0


def register(sub) -> None:
    """Add the ``train`` and ``evaluate`` sub-commands to the ``csc`` parser."""
    t = sub.add_parser("train", help="train parameter-sharing PPO (stable-baselines3)",
                       description="Train a PPO policy shared by all UAVs; writes runs/<name>/.",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    t.add_argument("--config", default=None,
                   help="training config YAML (default configs/ppo_small.yaml, "
                        "configs/benchmarl_small.yaml or configs/rllib_small.yaml by --algo)")
    t.add_argument("--total-steps", type=int, default=None,
                   help="total agent-steps (default: total_timesteps of the YAML)")
    t.add_argument("--seed", type=int, default=None, help="seed (default: the YAML's)")
    t.add_argument("--name", default=None, help="run folder name (default ppo_<config>_s<seed>)")
    t.add_argument("--resume", default=None, metavar="RUN",
                   help="continue run RUN (folder or name under --runs-dir) from its last checkpoint")
    t.add_argument("--runs-dir", default="runs", help="parent folder of runs")
    t.add_argument("--adapter", choices=("batched", "supersuit"), default=None,
                   help="rollout adapter (default: the YAML's)")
    t.add_argument("--algo", choices=ALGOS, default=None,
                   help="ppo: SB3 parameter sharing (default); mappo, ippo, ...: BenchMARL "
                        "(configs/benchmarl_*.yaml); rllib-ppo: RLlib on Ray (configs/rllib_*.yaml)")
    t.add_argument("--max-iters", type=int, default=None,
                   help="BenchMARL / RLlib training iterations (default: the YAML's)")
    t.add_argument("--address", default=None,
                   help="rllib-ppo: Ray cluster to join (ray://host:10001 or host:6379); "
                        "default: start a local Ray instance")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser("evaluate", help="every policy on the same held-out worlds; table + plot",
                       description="Fly each policy on world seeds FIRST..FIRST+WORLDS-1 and "
                                   "write mean/sd of f2, detections and constraints.",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    e.add_argument("--config", default="configs/small.yaml", help="env config YAML")
    e.add_argument("--policies", default="ppo:train/checkpoints/ppo_small.zip,gradient,lawnmower,random",
                   help="comma-separated policies: ppo:PATH, gradient, lawnmower, random, ...")
    e.add_argument("--worlds", type=int, default=30, help="number of world seeds")
    e.add_argument("--first-world", type=int, default=0, help="first world seed (< 2**31)")
    e.add_argument("--out", default=None, help="output folder (default results/evaluate_<config>)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=_evaluate)
