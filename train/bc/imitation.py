"""Behaviour cloning (with DAgger rounds) of a scripted teacher into an SB3 PPO checkpoint.

The teacher (default ``greedy``, :class:`csc_baselines.greedy.GreedyPolicy`) flies missions on
training worlds (``csc_env.core.episode_seeds``, all ``>= 2**31``: never the evaluation worlds
0..29 nor the tuning worlds 1000..1029). Every agent-step records the agent's observation exactly
as :class:`csc_train.sb3.policy.SB3Policy` builds it (the training config's ``env.obs_window`` /
``env.obs_coarse`` on whatever region is flown, normalised by the flown config's speed bound) and
the teacher's turn rate normalised to the action space ``[-1, 1]``. The actor of a PPO model built
from the training config (same network as ``csc train`` builds: ``net_arch``, ``shared_trunk``,
``activation``) is fitted to those targets (Adam, CPU): MSE of its mean action, or, with a
discrete action space (``env.action_mode: discrete``), cross-entropy against the nearest of the
evenly spaced turn rates (greedy's 5 turn rates are exactly the 5 discrete actions).

Action chunking (``chunk: H > 1``, Zhao et al. 2023, "Learning Fine-Grained Bimanual
Manipulation with Low-Cost Hardware"): the teacher must keep a plan (the team ``planner``); each
agent-step's target is then the teacher's next ``H`` planned turn rates, the actor gets ``H``
categorical heads (a ``MultiDiscrete`` action space) and the student flies the temporal ensemble
of its predictions (:class:`csc_train.sb3.policy.SB3Policy`): the planner commits to a plan and
revises it, which the chunk's heads see and a next-action target does not.

DAgger (Ross et al. 2011): after the first round, each further round flies the current student and
labels the states it visits with the teacher's action, so the student learns to recover from its
own mistakes rather than only from the teacher's states.

Expert iteration (Anthony et al. 2017, "Thinking Fast and Slow with Deep Learning and Tree
Search"): with ``init`` (a checkpoint the student starts from; every round is then flown by the
student) and the teacher ``planner-seeded:student``, the teacher is the team planner whose search
starts from the *current* student flown forward (:mod:`csc_baselines.planner`, ``seed_policy``),
so as the student is refitted on its labels the search it is cloned from starts from a better
plan: search improves the policy, the policy improves the search.

The result is a PPO ``.zip`` with ``model.csc_observation`` recorded like ``csc train`` does, so
``ppo:PATH`` flies it anywhere and ``PPO.load(PATH, env=...)`` can fine-tune it. The critic is
left untrained. Next to it, ``PATH.json`` holds the arguments, data sizes and losses.

Example::

    from csc_train.bc.imitation import BCArgs, train_bc
    train_bc(BCArgs(config="configs/ppo_small.yaml", episodes=64, out="/tmp/bc/bc_small.zip"))
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Optional, Sequence

import numpy as np
import torch
import yaml
from gymnasium import spaces
from tqdm.auto import tqdm

from csc_baselines.planner import PlannerPolicy
from csc_env.config import ConfigError, CSCConfig, load_config
from csc_env.core import STREAM_SEED_FLOOR, Simulation, episode_seeds
from csc_env.envs.observation import ObservationBuilder
from csc_env.envs.settings import with_observation
from csc_env.experiment.runner import csv_text
from csc_env.policy import make_policy
from csc_env.runs.files import atomic_write, write_json, write_text
from csc_env.runs.folders import RunFolder
from csc_env.runs.procs import sigterm_raises
from csc_train.bc.config import STUDENT_SEEDED, BCConfig, check_chunk_teacher
from csc_train.config import TrainConfig, load_train_config
from csc_train.sb3.policy import SB3Policy, check_checkpoint_file, observation_record
from csc_train.sb3.widen import widen_actions, widen_hidden, widen_observation, widened_space

__all__ = ["BCArgs", "train_bc", "collect", "fit_actor", "new_model", "bc_args", "train_bc_run",
           "action_targets", "IGNORED"]


@dataclass
class BCArgs:
    """Arguments of a behaviour-cloning run."""

    config: str = "configs/ppo_small.yaml"
    """training config YAML: the network, the observation settings, the default env config"""
    env_overrides: dict = field(default_factory=dict)
    """dotted env overrides added to the training config's (e.g. {"env.action_mode": "discrete",
    "env.n_discrete_actions": 5} for a categorical head on greedy's 5 turn rates)"""
    data_configs: Sequence[str] = ()
    """env configs the teacher flies on (default: the training config's env config)"""
    teacher: str = "greedy"
    """policy spec of the teacher (csc_baselines.make_policy), or ``planner-seeded:student``:
    the team planner seeded by the student being trained (expert iteration; needs ``init``)"""
    init: Optional[str] = None
    """a PPO zip the student starts from (its network and observation); every round, the first
    included, is then flown by the student"""
    widen_actions: Optional[int] = None
    """the init's discrete head widened to this many turn rates before the first round
    (``csc_train.sb3.widen.widen_actions``: its own rates among them, flying as before)"""
    add_inputs: Mapping[str, object] = field(default_factory=dict)
    """observation parts the init lacks, appended with zero weights before the first round
    (``csc_train.sb3.widen.widen_observation``: flying as before)"""
    widen_layers: Optional[Sequence[int]] = None
    """the init's hidden layers widened to these widths before the first round
    (``csc_train.sb3.widen.widen_hidden``: new units read with weight 0, flying as before)"""
    episodes: int = 64
    """teacher missions per data config in the first round"""
    dagger_rounds: int = 2
    """further rounds flown by the student and labelled by the teacher"""
    dagger_episodes: Optional[int] = None
    """missions per data config per DAgger round (default: episodes // 2)"""
    copies: int = 16
    """missions flown together (one batch of the core)"""
    keep_fraction: Sequence[float] = ()
    """per data config, fraction of agent-steps kept (default 1; thin out big missions)"""
    epochs: int = 8
    """passes over the aggregated data after each round"""
    batch_size: int = 512
    learning_rate: float = 1e-3
    seed: int = 1
    """stream seed of the training worlds, the subsampling and torch"""
    torch_threads: int = 1
    chunk: int = 1
    """planned turn rates predicted per agent-step (action chunking; 1: the next action only)"""
    out: str = "runs/bc/bc.zip"
    """checkpoint path (a PATH.json with the run's record is written beside it)"""
    progress: bool = True
    eval_config: Optional[str] = None
    """env config of the per-round evaluation (default: the first data config)"""
    eval_worlds: Sequence[int] = ()
    """world seeds (< 2**31) the student flies after each round (f2 in the log); none: no eval"""
    on_round: Optional[Callable[[dict], None]] = field(default=None, repr=False)
    """called with each round's record (after its evaluation)"""
    log: list = field(default_factory=list, repr=False)
    """filled by train_bc: one dict per round"""


def new_model(tc: TrainConfig, seed: int, chunk: int = 1):
    """An untrained PPO model exactly as ``csc train`` builds it for ``tc`` (and its VecEnv).

    ``chunk > 1`` (discrete actions): the policy's action space is ``MultiDiscrete([n] * chunk)``,
    one head per planned step (``model.csc_chunk = chunk``); such a model flies, it is not
    fine-tuned (its action space is not the env's).
    """
    from stable_baselines3 import PPO

    from csc_train.sb3.networks import policy_kwargs
    from csc_train.sb3.ppo import LinearSchedule, make_vec_env

    venv, _ = make_vec_env(tc, seed=seed)
    p = tc.ppo
    lr = p.learning_rate if p.lr_schedule == "constant" else LinearSchedule(p.learning_rate)
    model = PPO(
        "MlpPolicy", venv, learning_rate=lr, n_steps=p.n_steps,
        batch_size=p.batch_size, n_epochs=p.n_epochs,
        gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range, ent_coef=p.ent_coef,
        vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, target_kl=p.target_kl,
        normalize_advantage=p.normalize_advantage, seed=seed, device="cpu", verbose=0,
        policy_kwargs=policy_kwargs(p.net_arch, p.activation, p.log_std_init, p.shared_trunk))
    # window sizes and normalisation constants, recorded as csc train records them
    model.csc_observation, model.csc_normalisation = observation_record(tc.load_env_config())
    if chunk > 1:
        if not isinstance(model.action_space, spaces.Discrete):
            raise ConfigError(f"bc.chunk: {chunk} needs env.action_mode: discrete")
        model.action_space = spaces.MultiDiscrete([int(model.action_space.n)] * int(chunk))
        model.policy = model.policy_class(model.observation_space, model.action_space,
                                          model.lr_schedule, **model.policy_kwargs).to(model.device)
        model.csc_chunk = int(chunk)
    return model, venv


def collect(cfg: CSCConfig, observation: dict, teacher, world_seeds: Sequence[int],
            sensor_seeds: Sequence[int], student=None, keep: float = 1.0,
            rng: Optional[np.random.Generator] = None, speed_max: Optional[float] = None,
            chunk: int = 1,
            extras: Optional[Callable[[Simulation, np.ndarray], np.ndarray]] = None):
    """Fly one batch of missions and record ``(observations, teacher actions)``.

    Args:
        cfg: the env config flown.
        observation: ``{"obs_window": K, "obs_coarse": G}`` (with ``obs_last_turn`` /
            ``obs_teammates`` when on), the student's observation settings.
        teacher: a scripted policy (labels every visited state).
        world_seeds, sensor_seeds: one per mission.
        student: an :class:`SB3Policy` to fly instead of the teacher (DAgger), or ``None``.
        keep: fraction of agent-steps recorded (drawn with ``rng``).
        speed_max: the speed normalising ``v`` (the student's ``csc_normalisation``; default the
            flown config's bound).
        chunk: ``> 1``: record the teacher's next ``chunk`` planned turn rates
            (``teacher.planned_turn_rates``) instead of its action.
        extras: ``extras(sim, teacher_actions) -> (B, N, m)``, called at every step before it
            is flown: ``m`` columns appended to each recorded observation (probes of inputs the
            env does not build, ``benchmarks/probe_joint_fit.py``).

    Returns:
        ``(X (n, D) float32, y float32 in [-1, 1], f2 list of the flown missions)``, ``y`` of
        shape ``(n,)``, or ``(n, chunk)`` with NaN past ``t_f``.
    """

    sim = Simulation(cfg, batch=len(world_seeds), record=False)
    sim.reset(world_seeds=list(world_seeds), sensor_seeds=list(sensor_seeds))
    teacher.reset(sim, seed=0)
    if student is not None:
        student.reset(sim, seed=0)
    # the builder the mission runner makes for the student on this config
    # (SB3Policy.observation_settings: its windows and its normalisation constants)
    speed_max = float(cfg.bounds.speed_m_s[1] if speed_max is None else speed_max)
    builder = ObservationBuilder(sim, with_observation(cfg.env, observation), speed_max=speed_max)
    umax = float(cfg.uav.turn_rate_max_rad_s)
    xs, ys = [], []
    while not sim.done:
        obs = builder.build()
        u_teacher = teacher.act(sim)
        u = u_teacher if student is None else student.act(sim, obs)
        target = u_teacher if chunk == 1 else teacher.planned_turn_rates(sim, chunk)
        if extras is not None:
            obs = np.concatenate([obs, extras(sim, u_teacher)], axis=-1)
        mask = np.ones(u.shape, dtype=bool) if keep >= 1.0 else rng.random(u.shape) < keep
        xs.append(np.asarray(obs[mask], dtype=np.float32))
        ys.append(np.asarray(target[mask] / umax, dtype=np.float32))
        sim.step(u)
    f2 = [sim.metrics(b).f2 for b in range(sim.batch)]
    return np.concatenate(xs), np.concatenate(ys), f2


def _actor_out(policy, x: torch.Tensor) -> torch.Tensor:
    """The mean action ``(n,)`` (continuous), the logits ``(n, n_actions)`` (discrete) or
    ``(n, chunk, n_actions)`` (action chunks, ``MultiDiscrete``)."""
    features = policy.extract_features(x, policy.pi_features_extractor)
    out = policy.action_net(policy.mlp_extractor.forward_actor(features))
    if isinstance(policy.action_space, spaces.MultiDiscrete):
        return out.reshape(len(out), len(policy.action_space.nvec), -1)
    return out if isinstance(policy.action_space, spaces.Discrete) else out.squeeze(-1)


def action_targets(y: np.ndarray, action_space) -> np.ndarray:
    """Normalised turn rates ``y`` as training targets: themselves (continuous) or the index of
    the nearest of the ``n`` evenly spaced discrete rates ``-1 + 2 j / (n - 1)`` (discrete, or
    ``MultiDiscrete`` action chunks, where a NaN, a step past ``t_f``, becomes
    :data:`IGNORED`)."""
    if isinstance(action_space, (spaces.Discrete, spaces.MultiDiscrete)):
        n = int(action_space.n if isinstance(action_space, spaces.Discrete)
                else action_space.nvec[0])
        y = np.asarray(y)
        missing = np.isnan(y)
        idx = np.rint((np.clip(np.where(missing, 0.0, y), -1, 1) + 1.0) * (n - 1) / 2.0)
        return np.where(missing, IGNORED, idx).astype(np.int64)
    return y


#: the target of a planned step past ``t_f`` (no loss): ``cross_entropy``'s ``ignore_index``
IGNORED = -100


def fit_actor(policy, X: np.ndarray, y: np.ndarray, epochs: int, batch_size: int,
              learning_rate: float, seed: int, progress: bool = False,
              probs: Optional[np.ndarray] = None) -> list[float]:
    """Fit the actor to the teacher's normalised turn rates ``y`` (Adam); returns the mean loss
    of each epoch.

    Continuous actions: MSE of the mean action. Discrete actions: cross-entropy of the logits
    against the nearest discrete rate (:func:`action_targets`), or, with ``probs (n, n_actions)``
    (``Discrete`` only; ``y`` then unused), against those target distributions (soft labels,
    ``benchmarks/probe_value_fit.py``). Only the actor's layers move (the shared trunk,
    ``policy_net``, ``action_net``); the critic's own layers and ``log_std`` stay.
    """
    params = list(policy.pi_features_extractor.parameters()) \
        + list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    params = list({id(p): p for p in params}.values())
    opt = torch.optim.Adam(params, lr=learning_rate)
    gen = torch.Generator().manual_seed(int(seed))
    discrete = isinstance(policy.action_space, spaces.Discrete)
    if isinstance(policy.action_space, spaces.MultiDiscrete):  # every planned step's head
        def loss_fn(logits, target):
            return torch.nn.functional.cross_entropy(
                logits.reshape(-1, logits.shape[-1]), target.reshape(-1), ignore_index=IGNORED)
    else:
        loss_fn = torch.nn.functional.cross_entropy if discrete else torch.nn.functional.mse_loss
    if probs is not None:
        if not discrete or np.shape(probs) != (len(X), policy.action_space.n):
            raise ValueError(f"fit_actor: probs must be ({len(X)}, n_actions) for a Discrete "
                             f"action space, got {np.shape(probs)} for {policy.action_space}")
        yt = torch.as_tensor(np.asarray(probs, dtype=np.float32))
    else:
        yt = torch.as_tensor(action_targets(y, policy.action_space))
    Xt = torch.as_tensor(X)
    n = len(Xt)
    policy.set_training_mode(True)
    losses = []
    epochs_iter = range(epochs)
    if progress:

        epochs_iter = tqdm(epochs_iter, desc="fit", unit="epoch", leave=False)
    for _ in epochs_iter:
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch_size):
            idx = perm[i:i + batch_size]
            loss = loss_fn(_actor_out(policy, Xt[idx]), yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / n)
    policy.set_training_mode(False)
    return losses


def start_model(path: str, chunk: int = 1):
    """The PPO model of checkpoint ``path``, the student's start (``BCArgs.init``).

    Raises:
        ConfigError: a damaged checkpoint, one without an observation record, or action chunks
            that disagree with ``chunk``.
    """
    from stable_baselines3 import PPO

    check_checkpoint_file(Path(path))
    model = PPO.load(str(path), device="cpu")
    if getattr(model, "csc_observation", None) is None:
        raise ConfigError(f"bc.init: {path} records no observation settings (a checkpoint "
                          "written by csc train has them)")
    has = len(model.action_space.nvec) if isinstance(model.action_space,
                                                     spaces.MultiDiscrete) else 1
    if has != chunk:
        raise ConfigError(f"bc.init: {path} predicts {has} turn rate(s) per step, bc.chunk is "
                          f"{chunk}")
    if chunk > 1:
        model.csc_chunk = chunk
    return model


class LabelStore:
    """The labels of every round so far, ``(X, y)`` rows in one pair of arrays.

    ``capacity`` is the rows expected over the whole run (every agent-step kept of every round);
    the arrays are made at the first :meth:`add`, when the row shapes are known, and grow by a
    quarter (a copy) only if more rows come. A round's fit reads views of the rows so far
    (:meth:`arrays`), so the labels are held once, not once more per round by a concatenation of
    all the rounds' pieces.
    """

    def __init__(self, capacity: int):
        self.capacity = max(1, int(capacity))
        self.n = 0
        self.X: Optional[np.ndarray] = None
        self.y: Optional[np.ndarray] = None

    def add(self, X: np.ndarray, y: np.ndarray) -> None:
        """Append the rows ``X`` (n, D) and their targets ``y`` (n, ...)."""
        if len(X) != len(y):
            raise ValueError(f"LabelStore.add: {len(X)} observations and {len(y)} targets")
        if self.X is None:
            self.X = np.empty((self.capacity,) + X.shape[1:], dtype=X.dtype)
            self.y = np.empty((self.capacity,) + y.shape[1:], dtype=y.dtype)
        if self.n + len(X) > self.capacity:
            self.capacity = max(self.n + len(X), self.capacity + self.capacity // 4)
            for name in ("X", "y"):
                old = getattr(self, name)
                grown = np.empty((self.capacity,) + old.shape[1:], dtype=old.dtype)
                grown[:self.n] = old[:self.n]
                setattr(self, name, grown)
        self.X[self.n:self.n + len(X)] = X
        self.y[self.n:self.n + len(y)] = y
        self.n += len(X)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Views of the rows added so far, in the order they were added."""
        if self.X is None:
            raise ValueError("LabelStore.arrays: no rows added")
        return self.X[:self.n], self.y[:self.n]


def train_bc(args: BCArgs):
    """Behaviour cloning + DAgger of ``args.teacher``; writes ``args.out``; returns the model.

    Raises:
        ConfigError: bad training or data config, or bad arguments (naming the field).
    """

    from csc_train.sb3.ppo import evaluate_model, save_model, set_torch_determinism

    for name in ("episodes", "copies", "epochs", "batch_size"):
        if int(getattr(args, name)) < 1:
            raise ConfigError(f"bc.{name} must be >= 1, got {getattr(args, name)}")
    if args.dagger_rounds < 0:
        raise ConfigError(f"bc.dagger_rounds must be >= 0, got {args.dagger_rounds}")
    if not args.learning_rate > 0:
        raise ConfigError(f"bc.learning_rate must be > 0, got {args.learning_rate}")
    if int(args.chunk) < 1:
        raise ConfigError(f"bc.chunk must be >= 1, got {args.chunk}")
    tc = load_train_config(args.config)
    if args.env_overrides:
        tc = tc.with_env_overrides(args.env_overrides)
        tc.load_env_config()  # a bad override fails here, naming the field
    data_cfgs = [load_config(c) for c in args.data_configs] if args.data_configs \
        else [tc.load_env_config()]
    keep = list(args.keep_fraction) or [1.0] * len(data_cfgs)
    if len(keep) != len(data_cfgs) or not all(0.0 < k <= 1.0 for k in keep):
        raise ConfigError(f"bc.keep_fraction must hold one value in (0, 1] per data config "
                          f"({len(data_cfgs)}), got {list(args.keep_fraction)}")
    set_torch_determinism(args.torch_threads, True)
    torch.manual_seed(int(args.seed))
    if args.teacher == STUDENT_SEEDED and args.init is None:
        raise ConfigError(f"bc.teacher: {STUDENT_SEEDED} needs bc.init (the student's start)")
    for key in ("widen_actions", "widen_layers", "add_inputs"):
        if getattr(args, key) and args.init is None:
            raise ConfigError(f"bc.{key} widens the checkpoint the student starts from, which "
                              "needs bc.init")
    if args.init is not None:
        model = start_model(args.init, int(args.chunk))
        if args.add_inputs:
            widen_observation(model, dict(args.add_inputs),
                              widened_space(data_cfgs[0], model, dict(args.add_inputs)))
        if args.widen_actions is not None:
            widen_actions(model, int(args.widen_actions))
        if args.widen_layers is not None:
            widen_hidden(model, list(args.widen_layers), seed=int(args.seed))
    else:
        model, venv = new_model(tc, args.seed, int(args.chunk))
        venv.close()
    observation = dict(model.csc_observation)
    rng = np.random.default_rng(int(args.seed))
    episode = 0
    t0 = time.perf_counter()
    args.log = []
    rounds = 1 + int(args.dagger_rounds)
    dagger_eps = args.dagger_episodes or max(1, args.episodes // 2)
    # the rows the run keeps: every agent-step of every round, a fraction kf of a data config's
    # (drawn, so about that many; the store grows if more come)
    kept_per_episode = sum(kf * c.n_agents * c.mission.n_steps for c, kf in zip(data_cfgs, keep))
    labels = LabelStore(int(np.ceil(1.01 * kept_per_episode
                                    * (args.episodes + (rounds - 1) * dagger_eps))))
    eval_cfg = load_config(args.eval_config) if args.eval_config else data_cfgs[0]
    eval_worlds = [int(w) for w in args.eval_worlds]
    if any(not 0 <= w < STREAM_SEED_FLOOR for w in eval_worlds):
        raise ConfigError(f"bc.eval_worlds must lie in [0, 2**31) (held out from training), "
                          f"got {eval_worlds}")
    agent_steps = 0
    eval_time = 0.0
    for r in range(rounds):
        student = None if r == 0 and args.init is None else SB3Policy(model, name="bc")
        n_eps = args.episodes if r == 0 else dagger_eps
        f2_flown = []
        for cfg, kf in zip(data_cfgs, keep):
            if args.teacher == STUDENT_SEEDED:  # its own instance: a rollout resets its policy
                teacher = PlannerPolicy.from_config(cfg, seed_policy=SB3Policy(model, name="bc"))
            else:
                teacher = make_policy(args.teacher, cfg)
            check_chunk_teacher(int(args.chunk), teacher, args.teacher, "bc.chunk")
            for start in range(0, n_eps, args.copies):
                seeds = [episode_seeds(args.seed, episode + e) for e in
                         range(min(args.copies, n_eps - start))]
                episode += len(seeds)
                agent_steps += len(seeds) * cfg.n_agents * cfg.mission.n_steps
                X, y, f2 = collect(cfg, observation, teacher, [w for w, _ in seeds],
                                   [z for _, z in seeds], student=student, keep=kf, rng=rng,
                                   speed_max=model.csc_normalisation["speed_max"],
                                   chunk=int(args.chunk))
                labels.add(X, y)
                f2_flown += f2
        X, y = labels.arrays()
        losses = fit_actor(model.policy, X, y, args.epochs, args.batch_size,
                           args.learning_rate, args.seed + r, args.progress)
        rec = {"round": r, "flown_by": "student" if student is not None else "teacher",
               "missions": len(f2_flown), "f2_flown_mean": float(np.mean(f2_flown)),
               "samples": int(len(y)), "loss_first": losses[0], "loss_last": losses[-1],
               "target_var": float(np.nanvar(y)), "agent_steps": agent_steps,
               "wall_time_s": round(time.perf_counter() - t0 - eval_time, 1)}
        if eval_worlds:
            t_eval = time.perf_counter()
            ev = evaluate_model(model, eval_cfg, eval_worlds)
            rec.update(eval_f2_mean=ev["f2_mean"], eval_f2_sd=ev["f2_sd"])
            eval_time += time.perf_counter() - t_eval
        args.log.append(rec)
        if args.on_round is not None:
            args.on_round(rec)
        if args.progress:
            print(f"bc round {r}: {rec}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(model, out)
    record = {k: v for k, v in asdict(args).items() if k not in ("log", "on_round")}
    record.update(rounds=args.log, observation=observation,
                  wall_time_s=round(time.perf_counter() - t0 - eval_time, 1))
    write_json(out.with_suffix(".json"), record)
    return model


# ---------------------------------------------------------------------------------------------
# ``csc train --config configs/bc_small.yaml``: the YAML form of BCArgs and its run folder


def bc_args(bc: BCConfig, out: "str | Path", progress: bool = False) -> BCArgs:
    """The :class:`BCArgs` of a config, writing the checkpoint to ``out``."""
    return BCArgs(
        config=bc.path(bc.train_config), env_overrides=dict(bc.env_overrides),
        data_configs=tuple(bc.path(c) for c in bc.data_configs), teacher=bc.teacher,
        init=None if bc.init is None else str(bc.init_path()), widen_actions=bc.widen_actions,
        add_inputs=dict(bc.add_inputs),
        widen_layers=None if bc.widen_layers is None else tuple(bc.widen_layers),
        episodes=bc.episodes, dagger_rounds=bc.dagger_rounds, dagger_episodes=bc.dagger_episodes,
        copies=bc.copies, keep_fraction=tuple(bc.keep_fraction), epochs=bc.epochs,
        batch_size=bc.batch_size, learning_rate=bc.learning_rate, seed=bc.seed,
        torch_threads=bc.torch_threads, chunk=bc.chunk, out=str(out), progress=progress,
        eval_config=bc.path(bc.eval.config) if bc.eval.config else None,
        eval_worlds=tuple(range(bc.eval.first_world_seed,
                                bc.eval.first_world_seed + bc.eval.worlds)))


#: columns of a behaviour-cloning run's evaluations.csv
BC_CURVE_COLUMNS = ("round", "flown_by", "missions", "agent_steps", "samples", "wall_time_s",
                    "eval_f2_mean", "eval_f2_sd", "loss_last")


def train_bc_run(bc: BCConfig, run: "str | Path", progress: bool = False):
    """Train ``bc`` into the run folder ``run``; returns the model.

    The folder gets ``config.yaml`` (the resolved config), ``evaluations.csv`` (one row per round:
    agent-steps of data flown so far, training wall time without the evaluations, the held-out
    f2; rewritten after every round), ``final.zip`` (the policy: ``ppo:RUN/final.zip``) and
    ``final.json`` (the run's record).

    Raises:
        ConfigError: ``run`` already holds a run, or another process holds it.
    """

    run = Path(run)
    # owned for the run's whole life (lock, status, manifest): a second run into it fails at
    # once, a folder holding another run's files is refused
    folder = RunFolder(run, kind="train", outputs=BC_RUN_FILES)
    with sigterm_raises():
        folder.open(fresh=True)
        with folder:
            model = _train_bc_in(bc, run, progress)
            folder.finish(BC_FINAL_FILES)
    return model


#: what a bc run folder holds, and the final files sealed by its manifest
BC_RUN_FILES = ("config.yaml", "evaluations.csv", "final.zip", "final.json")
BC_FINAL_FILES = ("config.yaml", "evaluations.csv", "final.zip", "final.json")


def _train_bc_in(bc: BCConfig, run: Path, progress: bool):
    tree = bc.model_dump(mode="json")
    tree["source_dir"] = str(Path(bc.source_dir).resolve())
    with atomic_write(run / "config.yaml") as fh:
        yaml.safe_dump({"bc": tree}, fh, sort_keys=False)
    args = bc_args(bc, run / "final.zip", progress=progress)
    rows: list = []

    def on_round(rec: dict) -> None:
        rows.append({c: rec.get(c, "") for c in BC_CURVE_COLUMNS})
        write_text(run / "evaluations.csv", csv_text(rows, BC_CURVE_COLUMNS))

    args.on_round = on_round
    model = train_bc(args)
    model.csc_run_dir = run
    return model
