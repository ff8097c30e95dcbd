"""Probes of the evolution-strategies plateau (docs/rl.md, "What did not move the plateau"):
several ES solutions of one config flown alone, as their weight average (a "model soup", or an
iterate average of one run) and as a logit ensemble (log-softmax summed over the members,
argmax), and the first member with a commitment rule (``--hysteresis M``: a UAV keeps its last
action unless another's logit is more than ``M`` above it), all on the same worlds and sensor
seeds, paired against the first member.

The members are PPO zips (``ppo:`` checkpoints, or a shipped name such as ``learned_small``) or
an ES run's ``state.pt`` (its centre at the last evaluation), all with the first member's layers;
the flight is :func:`csc_train.es.search.fly_population`'s (one batch of the core, the actor as
``SB3Policy`` flies it).

Usage::

    python benchmarks/probe_es_plateau.py --config small --worlds 30 \\
        --out docs/results/rl/es/plateau/small_w0 learned_small runs/es_small_s1/final.zip
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from csc_env.config import load_config
from csc_env.core import Simulation, make_world
from csc_env.envs.observation import ObservationBuilder
from csc_env.runs.files import write_json, write_text


def load_members(specs):
    """``(model of the first member, PopulationActor, thetas (K, n))``."""
    from stable_baselines3 import PPO

    from csc_train.es.search import PopulationActor
    from csc_train.shipped import resolve_checkpoint

    zips = [s for s in specs if not s.endswith(".pt")]
    if not zips:
        raise SystemExit("the first PPO zip gives the layers: name at least one")
    base = PPO.load(str(resolve_checkpoint(zips[0])), device="cpu")
    actor = PopulationActor(base.policy)
    thetas = []
    for s in specs:
        if s.endswith(".pt"):
            th = torch.load(s, weights_only=False)["theta"]
        else:
            th = PopulationActor(PPO.load(str(resolve_checkpoint(s)), device="cpu").policy).theta()
        if th.numel() != actor.size:
            raise SystemExit(f"{s}: {th.numel()} actor parameters, the first member {actor.size}")
        thetas.append(th)
    return base, actor, torch.stack(thetas)


def fly(cfg, observation, actor, flat: torch.Tensor, seeds, ensemble: bool,
        hysteresis: float = 0.0) -> np.ndarray:
    """f2 per world: ``flat (K, n)`` flown each alone (``(K, M)``), or as one logit ensemble
    (``(1, M)``). With ``hysteresis > 0`` each UAV keeps its last action unless another's
    logit (the ensemble's summed log-probability) is more than that above it: a commitment rule
    at flight time, the way the planner holds its plan."""
    from csc_train.sb3.vec_env import action_to_unit

    K, M = flat.shape[0], len(seeds)
    P = 1 if ensemble else K
    worlds = [make_world(cfg, w) for w in seeds]
    sim = Simulation(cfg, batch=P * M, record=False)
    sim.reset(worlds=worlds * P, sensor_seeds=list(seeds) * P)
    builder = ObservationBuilder(sim, observation.env, speed_max=observation.speed_max)
    umax, N = float(cfg.uav.turn_rate_max_rad_s), sim.n_agents
    prev = None
    while not sim.done:
        x = torch.as_tensor(builder.build(), dtype=torch.float32).reshape(P, M * N, -1)
        if ensemble:
            logits = torch.log_softmax(actor.forward(flat, x.expand(K, -1, -1)), -1).sum(0)[None]
        elif hysteresis > 0:
            logits = actor.forward(flat, x)
        else:
            sim.step(actor.turn_rates(flat, x, umax).reshape(P * M, N))
            continue
        a = logits.argmax(-1)  # (P, M * N)
        if prev is not None and hysteresis > 0:
            held = logits.gather(-1, prev[..., None])[..., 0]
            a = torch.where(logits.max(-1).values - held <= hysteresis, prev, a)
        prev = a
        sim.step(action_to_unit(a.numpy(), actor.space).reshape(P * M, N) * umax)
    return sim.removed().sum(1).reshape(P, M)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("members", nargs="+", help="PPO zips / shipped names / ES state.pt files")
    ap.add_argument("--config", default="small")
    ap.add_argument("--worlds", type=int, default=30)
    ap.add_argument("--first-world", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="env config override, dotted (YAML value), e.g. mission.duration_s=10")
    ap.add_argument("--hysteresis", type=float, action="append", default=[], metavar="M",
                    help="also fly member 0 keeping each UAV's last action unless another's "
                         "logit is more than M above it (repeatable)")
    ap.add_argument("--out", required=True, help="folder: probe.json and probe.md")
    args = ap.parse_args(argv)
    import yaml
    from gymnasium import spaces

    from csc_train.sb3.policy import SB3Policy

    torch.set_num_threads(1)
    if len(args.members) < 2:
        raise SystemExit("name at least two members")
    overrides = {}
    for kv in args.set:
        key, sep, value = kv.partition("=")
        if not sep:
            raise SystemExit(f"--set {kv!r}: expected KEY=VALUE")
        overrides[key] = yaml.safe_load(value)
    cfg = load_config(args.config, overrides=overrides)
    base, actor, thetas = load_members(args.members)
    if not isinstance(actor.space, spaces.Discrete):
        raise SystemExit("the ensemble sums categorical logits: a Discrete-action checkpoint")
    observation = SB3Policy(base, name="probe").observation_settings(cfg)
    seeds = list(range(args.first_world, args.first_world + args.worlds))
    alone = fly(cfg, observation, actor, thetas, seeds, ensemble=False)
    rows = {f"member {i}: {s}": alone[i] for i, s in enumerate(args.members)}
    rows["weight average"] = fly(cfg, observation, actor, thetas.mean(0, keepdim=True), seeds,
                                 ensemble=False)[0]
    rows["logit ensemble"] = fly(cfg, observation, actor, thetas, seeds, ensemble=True)[0]
    for m in args.hysteresis:
        if not m > 0:
            raise SystemExit(f"--hysteresis {m}: a margin above 0")
        rows[f"member 0, hysteresis {m:g}"] = fly(cfg, observation, actor, thetas[:1], seeds,
                                                  ensemble=False, hysteresis=m)[0]
    ref = alone[0]
    out = {"config": args.config, "overrides": overrides, "world_seeds": seeds, "members": args.members, "rows": {}}
    lines = [f"{args.config}, worlds {seeds[0]}..{seeds[-1]}: f2 mean (%), and paired against "
             "member 0 (mean ± standard error over the worlds, worlds ahead)", "",
             "| policy | f2 | − member 0 | ahead |", "|---|---:|---:|---:|"]
    for name, f in rows.items():
        d = f - ref
        se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
        out["rows"][name] = {"f2_mean": float(f.mean()), "diff_mean": float(d.mean()),
                             "diff_se": float(se), "ahead": int((d > 0).sum()),
                             "per_world": [float(v) for v in f]}
        lines.append(f"| {name} | {100 * f.mean():.2f} | {100 * d.mean():+.2f} ± {100 * se:.2f} | "
                     f"{int((d > 0).sum())} |")
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "probe.json", out)
    write_text(folder / "probe.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
