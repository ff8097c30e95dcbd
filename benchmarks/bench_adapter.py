"""Agent-steps per second during PPO rollout collection, through the project's adapter and SuperSuit.

Measures SB3's own ``PPO.collect_rollouts`` (policy inference, action sampling, rollout buffer,
auto-reset; no PPO update) on the small config, one torch thread, side by side:

* ``batched``: :class:`csc_train.sb3.vec_env.CSCVecEnv`, ``B`` copies stepped as one batch in the core;
* ``supersuit``: ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(B, num_cpus=0)`` over
  the PettingZoo env (:mod:`csc_train.sb3.supersuit_env`).

Also the bare acting loop (sample actions for all agents in one forward, step the env; no
rollout buffer) through both, and for the batched adapter the env step alone (observations
included) and the policy forward alone. Results go to ``benchmarks/results/bench_adapter.json``.

Usage::

    python benchmarks/bench_adapter.py [--train-config configs/ppo_small.yaml] [--copies B] [--rollouts 5]

By default the env, its overrides (``env.obs_window: 11``), the copies and the network are
those of ``configs/ppo_small.yaml``, i.e. what ``csc train`` collects rollouts with.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


#: the training config whose network is timed (set from --train-config)
TRAIN_CONFIG = ROOT / "configs/ppo_small.yaml"


def _ppo(venv, n_steps: int):
    """The network of the training config (first hidden layer shared by actor and critic)."""
    from stable_baselines3 import PPO

    from csc_train.config import load_train_config
    from csc_train.sb3.networks import policy_kwargs

    p = load_train_config(TRAIN_CONFIG).ppo
    return PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=venv.num_envs, seed=0,
               device="cpu",
               policy_kwargs=policy_kwargs(p.net_arch, p.activation, p.log_std_init, p.shared_trunk))


def collect_rate(venv, n_steps: int, rollouts: int) -> float:
    """Agent-steps/s of ``rollouts`` calls of ``PPO.collect_rollouts`` (one warm-up first)."""
    model = _ppo(venv, n_steps)
    _, cb = model._setup_learn(10**9, callback=None)
    cb.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=n_steps)  # warm-up
    t = time.perf_counter()
    for _ in range(rollouts):
        model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=n_steps)
    dt = time.perf_counter() - t
    return rollouts * n_steps * venv.num_envs / dt


def act_loop_rate(venv, steps: int) -> float:
    """Agent-steps/s of the bare acting loop: sample actions for all agents, step the env.

    Policy inference (one batched forward over all ``B * N`` agents, with sampling) is
    included; SB3's rollout-buffer bookkeeping is not.
    """
    model = _ppo(venv, 60)
    obs = venv.reset()
    with torch.no_grad():
        for _ in range(3):
            obs, *_ = venv.step(model.policy(torch.as_tensor(obs))[0].numpy())
        t = time.perf_counter()
        for _ in range(steps):
            obs, *_ = venv.step(model.policy(torch.as_tensor(obs))[0].numpy())
    return steps * venv.num_envs / (time.perf_counter() - t)


def breakdown(venv, steps: int) -> dict:
    """Env step alone (zero actions) and policy forward alone, agent-steps/s."""
    venv.reset()
    a = np.zeros((venv.num_envs, 1), dtype=np.float32)
    for _ in range(3):
        obs, *_ = venv.step(a)
    t = time.perf_counter()
    for _ in range(steps):
        obs, *_ = venv.step(a)
    env_rate = steps * venv.num_envs / (time.perf_counter() - t)
    model = _ppo(venv, 60)
    x = torch.as_tensor(obs)
    with torch.no_grad():
        model.policy(x)
        t = time.perf_counter()
        for _ in range(steps):
            model.policy(x)
    pol_rate = steps * venv.num_envs / (time.perf_counter() - t)
    return {"env_step": env_rate, "policy_forward": pol_rate}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-config", default=str(ROOT / "configs/ppo_small.yaml"),
                    help="training config: env (with its overrides), copies and network")
    ap.add_argument("--config", default=None,
                    help="env config instead of the training config's (its env_config + env_overrides)")
    ap.add_argument("--copies", type=int, default=None,
                    help="missions B stepped together (default: the training config's n_copies)")
    ap.add_argument("--rollouts", type=int, default=5, help="timed rollouts of 60 steps each")
    ap.add_argument("--skip-supersuit", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/bench_adapter.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    from csc_env.config import load_config
    from csc_env.runs.files import write_json
    from csc_train.config import load_train_config
    from csc_train.sb3.vec_env import CSCVecEnv

    global TRAIN_CONFIG
    TRAIN_CONFIG = args.train_config
    tc = load_train_config(args.train_config)
    cfg = tc.load_env_config() if args.config is None else load_config(args.config)
    if args.copies is None:
        args.copies = tc.n_copies
    n_steps = cfg.mission.n_steps
    res = {"config": args.config or args.train_config, "copies": args.copies, "agents_per_copy": cfg.n_agents,
           "obs_size": None, "torch_threads": 1, "python": platform.python_version(),
           "torch": torch.__version__, "rollout_steps": n_steps, "rollouts": args.rollouts}
    venv = CSCVecEnv(cfg, n_copies=args.copies, seed=0)
    res["obs_size"] = int(venv.observation_space.shape[0])
    res["num_envs"] = venv.num_envs
    res["batched_collect"] = collect_rate(venv, n_steps, args.rollouts)
    res["batched_act_loop"] = act_loop_rate(venv, 2 * n_steps)
    res["batched_breakdown"] = breakdown(venv, 30)
    print("agent-steps/s        SB3 collect_rollouts   act loop (env + policy)")
    print(f"batched adapter      {res['batched_collect']:>20,.0f}   {res['batched_act_loop']:>23,.0f}")
    if not args.skip_supersuit:
        from csc_train.sb3.supersuit_env import make_supersuit_vec_env

        ss = make_supersuit_vec_env(cfg, n_copies=args.copies, seed=0)
        res["supersuit_collect"] = collect_rate(ss, n_steps, max(1, args.rollouts // 2))
        res["supersuit_act_loop"] = act_loop_rate(ss, n_steps)
        print(f"SuperSuit            {res['supersuit_collect']:>20,.0f}   {res['supersuit_act_loop']:>23,.0f}")
        res["speedup_collect"] = res["batched_collect"] / res["supersuit_collect"]
        res["speedup_act_loop"] = res["batched_act_loop"] / res["supersuit_act_loop"]
        print(f"speed-up             {res['speedup_collect']:>19.1f}x   {res['speedup_act_loop']:>22.1f}x")
    print(f"batched breakdown: env step alone {res['batched_breakdown']['env_step']:,.0f}, "
          f"policy forward alone {res['batched_breakdown']['policy_forward']:,.0f} agent-steps/s")
    write_json(args.out, res)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
