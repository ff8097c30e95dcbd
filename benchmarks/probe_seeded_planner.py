"""Probe: the team planner seeded by the learned policy, and expert iteration from it.

``planner-seeded:learned`` (``csc_baselines.planner.PlannerPolicy`` with ``seed_policy``): the
team planner whose first plan is the shipped ``learned`` policy flown forward to ``t_f`` on an
imagined copy of the mission (what a policy may know; no targets, sensor noise of its own)
instead of greedy flown forward, and with ``--reseed R`` again every ``R`` steps, each team
keeping the better of its carried plan and the new rollout after the search. ``--memoryless``
plans afresh from a rollout at every step (no carried plan: an action that depends on the
present state alone). ``--distil N``: N rounds of expert iteration (Anthony et al. 2017): the
learned policy flies ``--missions`` training missions, the seeded planner (seeded by the
current policy) labels every state, and the policy is refitted from its own weights
(``csc_train.bc.imitation.collect`` / ``fit_actor``).

    python benchmarks/probe_seeded_planner.py --config small --worlds 30 --first-world 1000
    python benchmarks/probe_seeded_planner.py --config small --reseed 4 --first-world 0
    python benchmarks/probe_seeded_planner.py --reseed 4 --distil 6 --save /tmp/exit.zip

Prints f2 mean (%) per policy and the paired difference of the seeded planner against
``learned`` and against ``planner`` (mean ± standard error, worlds ahead); ``--distil`` prints
each round's held-out f2 (worlds 10000.. and the ``--first-world`` set).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def seeded_planner(cfg, seed_policy, reseed: int = 0, memoryless: bool = False,
                   first_sweeps: int = 0):
    """``csc_baselines.planner.PlannerPolicy`` of ``cfg`` seeded by ``seed_policy`` (reseeded
    every ``reseed`` steps; ``memoryless``: planned afresh from a rollout at every step, the
    ``replan`` planner; ``first_sweeps``: passes after a seeding, default the config's)."""
    from csc_baselines.planner import PlannerPolicy

    c = cfg.controller
    return PlannerPolicy(c.planner_turns, c.planner_blocks, c.planner_sweeps,
                         first_sweeps or c.planner_first_sweeps, c.planner_init_look,
                         c.planner_horizon, c.planner_sweep_every, replan=memoryless,
                         seed_policy=seed_policy, reseed=reseed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="small")
    ap.add_argument("--worlds", type=int, default=30)
    ap.add_argument("--first-world", type=int, default=1000)
    ap.add_argument("--reseed", type=int, default=0,
                    help="also roll the learned policy out every R steps (0: at the first only)")
    ap.add_argument("--sweeps", type=int, default=0,
                    help="passes after a seeding (default: the config's planner_first_sweeps)")
    ap.add_argument("--memoryless", action="store_true",
                    help="with --reseed: always take the rollout's plan (no carried plan to "
                         "compare with), so the action depends on the present state alone")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="dotted config override (e.g. controller.planner_horizon=0)")
    ap.add_argument("--policies", default="seeded,learned,planner",
                    help="which of seeded, learned, planner to fly")
    ap.add_argument("--distil", type=int, default=0,
                    help="rounds of expert iteration: the learned policy flies --missions "
                         "training missions, the seeded planner labels its states, the policy is "
                         "refitted from its own weights (its rollouts seed the next labels)")
    ap.add_argument("--missions", type=int, default=128)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--eval-worlds", type=int, default=16, help="held-out 10000.. per round")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init", default=None, help="start from this SB3 zip instead of the shipped one")
    ap.add_argument("--window", type=int, default=0,
                    help="--distil: fit on the last W rounds' data only (0: all rounds)")
    ap.add_argument("--save", default=None, help="write the distilled policy (SB3 zip) here")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO

    from csc_env.config import load_config
    from csc_env.experiment.missions import run_missions
    from csc_env.policy import make_policy
    from csc_train.shipped import shipped_checkpoint
    from csc_train.sb3.policy import SB3Policy

    torch.set_num_threads(1)
    import yaml

    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = yaml.safe_load(value)
    cfg = load_config(args.config, overrides=overrides)
    shipped = make_policy("learned", cfg)
    model = PPO.load(args.init or str(shipped_checkpoint(f"learned_{args.config}")), device="cpu")
    learned = SB3Policy(model, name="learned")  # its weights change with --distil
    assert learned.observation == shipped.observation and learned.speed_max == shipped.speed_max

    def make_seeded():
        # its own instance of the learned policy: a rollout resets the policy it flies
        return seeded_planner(cfg, SB3Policy(model, name="learned"), args.reseed,
                              args.memoryless, args.sweeps)

    if args.distil:
        return distil(args, cfg, model, learned, make_seeded)
    worlds = list(range(args.first_world, args.first_world + args.worlds))
    pols = {"seeded": make_seeded(), "learned": learned,
            "planner": make_policy("planner", cfg)}
    f2 = {}
    for name in args.policies.split(","):
        t0 = time.perf_counter()
        res = run_missions(cfg, pols[name], world_seeds=worlds, record_paths=False)
        f2[name] = 100 * np.array([m.f2 for m in res.metrics])
        print(f"{name}: f2 {f2[name].mean():.2f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "seeded" in f2:
        sp = pols["seeded"]
        if args.reseed:
            print(f"reseeds: the rollout's plan kept {sp.reseeds_won} times, "
                  f"the carried plan {sp.reseeds_lost}")
        for other in ("learned", "planner"):
            if other in f2:
                d = f2["seeded"] - f2[other]
                print(f"seeded - {other}: {d.mean():+.2f} ± {d.std(ddof=1) / np.sqrt(len(d)):.2f}"
                      f" (ahead on {int((d > 0).sum())} of {len(d)})")
    return 0


def distil(args, cfg, model, learned, make_seeded) -> int:
    """``--distil``: expert iteration rounds (module docstring)."""
    from csc_env.experiment.missions import run_missions
    from csc_train.bc.imitation import collect, fit_actor

    def f2_on(worlds) -> float:
        res = run_missions(cfg, learned, world_seeds=list(worlds), record_paths=False)
        return 100 * float(np.mean([m.f2 for m in res.metrics]))

    held = range(10000, 10000 + args.eval_worlds)
    tuning = range(args.first_world, args.first_world + args.worlds)
    t0 = time.perf_counter()
    print(f"round -: held-out {f2_on(held):.2f}, worlds {tuning.start}.. {f2_on(tuning):.2f}",
          flush=True)
    teacher = make_seeded()
    observation = dict(model.csc_observation)
    rng = np.random.default_rng(args.seed)
    X_all, y_all = [], []
    n_batches = -(-args.missions // 32)
    for r in range(args.distil):
        base = 2 ** 31 + 7907 * (args.seed + 1) + 10007 * r
        flown = []
        for start in range(0, args.missions, 32):
            seeds = [base + start + i for i in range(min(32, args.missions - start))]
            X, y, f2 = collect(cfg, observation, teacher, seeds, seeds, student=learned,
                               rng=rng, speed_max=learned.speed_max)
            X_all.append(X)
            y_all.append(y)
            flown += f2
        if args.window:
            X_all, y_all = X_all[-args.window * n_batches:], y_all[-args.window * n_batches:]
        X, y = np.concatenate(X_all), np.concatenate(y_all)
        losses = fit_actor(model.policy, X, y, args.epochs, 512, args.lr, args.seed + r)
        model.policy.set_training_mode(False)
        print(f"round {r}: flown {100 * np.mean(flown):.2f}, {len(y)} samples, loss "
              f"{losses[0]:.3f} -> {losses[-1]:.3f}; held-out {f2_on(held):.2f}, worlds "
              f"{tuning.start}.. {f2_on(tuning):.2f} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    if args.save:
        from pathlib import Path

        from csc_train.sb3.ppo import save_model

        save_model(model, Path(args.save))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
