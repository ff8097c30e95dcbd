"""Parameter-sharing PPO for csc-env, in one readable file (CleanRL style, on stable-baselines3).

One ``MlpPolicy`` is shared by every UAV; each UAV acts on its own observation. The rollouts come
from :class:`csc_train.sb3.vec_env.CSCVecEnv` (``B`` missions stepped as one batch in the core, every
UAV of every copy one SB3 env) or, with ``adapter: supersuit``, from the SuperSuit path over the
PettingZoo env (:mod:`csc_train.sb3.supersuit_env`).

A run lives in ``runs/<name>/``::

    config.yaml          resolved training config + resolved env config
    state.json           timesteps done, stream seed, next episode, best eval f2 (for --resume)
    tb/                  TensorBoard: rollout/ep_rew_mean, rollout/f2, rollout/detections,
                         train/* losses, eval/f2_mean, eval/detections_mean
    progress.csv         the same scalars as CSV (SB3 logger)
    evaluations.csv      timesteps, mean/sd f2 and detections on the held-out worlds
    checkpoints/last.zip the latest checkpoint; checkpoints/step_<n>.zip periodic ones
    best.zip             best model by mean eval f2
    final.zip            the model at the end of training

Example::

    from csc_train.sb3.ppo import Args, train
    train(Args(config="configs/ppo_small.yaml", total_steps=20_000, name="try"))
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch
import yaml
from pydantic import ValidationError
from tqdm.auto import tqdm

from csc_env.config import ConfigError, config_to_dict, format_validation_error, read_yaml_file
from csc_env.experiment.missions import run_missions
from csc_env.experiment.runner import csv_text
from csc_env.runs.files import atomic_write, write_json, write_text
from csc_env.runs.folders import RunFolder, check_run_kind
from csc_env.runs.procs import signals_held, sigterm_raises
from csc_train.config import Args, TrainConfig, load_train_config
from csc_train.sb3.policy import observation_record

__all__ = ["Args", "train", "evaluate_model", "make_vec_env", "set_torch_determinism"]


def set_torch_determinism(threads: int, deterministic: bool) -> None:
    """One torch thread pool of ``threads`` and deterministic kernels, so a seed fixes a run."""
    torch.set_num_threads(int(threads))
    if deterministic:
        torch.use_deterministic_algorithms(True)


def stage_seed(tc: TrainConfig, k: int) -> int:
    """The world-stream seed of curriculum stage ``k`` (the run's own env: the run's seed)."""
    return int(tc.seed) if k == len(tc.curriculum) else int(tc.seed) + 100_003 * (k + 1)


def make_vec_env(tc: TrainConfig, seed: int, speed_max=None, stage: Optional[int] = None):
    """The SB3 ``VecEnv`` of a run, with the reward scale applied; returns ``(venv, base)``.

    ``speed_max`` normalises the speed in the observations (default the env config's bound; a
    fine-tuning run passes its clone's, batched adapter only). ``stage``: a curriculum stage's env
    (default the run's own); its observations normalise the speed as the run's own env does.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    if tc.adapter == "batched":
        from csc_train.sb3.vec_env import CSCVecEnv

        k = len(tc.curriculum) if stage is None else int(stage)
        cfg = tc.load_stage_config(k)
        if k < len(tc.curriculum) and speed_max is None:
            speed_max = float(tc.load_env_config().bounds.speed_m_s[1])
        # a stage's spaces and env count are the run's (checked by load_train_config)
        base = CSCVecEnv(cfg, n_copies=tc.stage_copies(k), seed=seed, speed_max=speed_max)
    else:
        if speed_max is not None:
            raise ConfigError("finetune: the supersuit adapter cannot keep the clone's speed "
                              "normalisation; use adapter: batched")
        from csc_train.sb3.supersuit_env import make_supersuit_vec_env

        base = make_supersuit_vec_env(tc.load_env_config(), n_copies=tc.n_copies, seed=seed)

    scale = float(tc.ppo.reward_scale)
    if scale == 1.0:
        return base, base

    class _ScaleReward(VecEnvWrapper):
        """Rewards times ``reward_scale`` for PPO; ``infos["episode"]`` stays unscaled."""

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            return obs, rew * scale, done, infos

    return _ScaleReward(base), base


def evaluate_model(model, env_cfg, world_seeds) -> dict:
    """Mean and sd of ``f2`` and detections of the deterministic policy on the given worlds."""

    from csc_train.sb3.policy import SB3Policy

    pol = SB3Policy(model, speed_max=float(env_cfg.bounds.speed_m_s[1]))
    res = run_missions(env_cfg, pol, world_seeds=list(world_seeds), record_paths=False)
    f2 = np.array([m.f2 for m in res.metrics])
    det = np.array([m.detected_sighting for m in res.metrics])
    return {"f2_mean": float(f2.mean()), "f2_sd": float(f2.std(ddof=1)) if len(f2) > 1 else 0.0,
            "detections_mean": float(det.mean()),
            "detections_sd": float(det.std(ddof=1)) if len(det) > 1 else 0.0}


#: Not saved in checkpoints: the last rollout observation (n_envs x obs floats, 1.9 MB at K = 21) and
#: friends. Loading resets the env anyway (SB3 ``load(force_reset=True)``).
_CHECKPOINT_EXCLUDE = ("_last_obs", "_last_original_obs", "_last_episode_starts")


def save_model(model, path: Path) -> None:
    """``model.save`` through an atomic write: a checkpoint is whole or absent. Ctrl-C and
    SIGTERM wait for the write (milliseconds): cut inside torch's zip writer, its cleanup raises
    a ``RuntimeError`` of its own that would hide the interrupt."""
    with signals_held(), atomic_write(path, "wb") as fh:
        model.save(fh, exclude=list(_CHECKPOINT_EXCLUDE))
    os.chmod(path, 0o644)  # mkstemp files are 0600; checkpoints are for sharing


def _make_callback(run: Path, tc: TrainConfig, env_cfg, base_env, state: dict, total: int,
                   progress: bool, next_stage=None):
    """``next_stage(t)``: ``(venv, base)`` of the curriculum stage starting at ``t`` if it is not
    the one flying, else ``None``."""
    from stable_baselines3.common.callbacks import BaseCallback

    eval_seeds = range(tc.eval.first_world_seed, tc.eval.first_world_seed + tc.eval.worlds)

    class RunCallback(BaseCallback):
        """Episode stats to the logger, periodic evaluation, checkpoints, best model, progress."""

        def _on_training_start(self) -> None:
            self._f2: list = []
            self._det: list = []
            self._next_eval = state.get("next_eval", tc.eval.every_steps)
            self._next_ckpt = state.get("next_ckpt", tc.checkpoint_every_steps)
            self._bar = None
            if tc.finetune is not None and not state.get("evaluations"):
                self._evaluate(self.num_timesteps)  # the clone itself: the curve's first point
            if progress:

                self._bar = tqdm(total=total, initial=self.num_timesteps, unit="step",
                                 desc="train", dynamic_ncols=True, smoothing=0.05)

        def _on_step(self) -> bool:
            n = self.training_env.num_envs
            if self._bar is not None:
                self._bar.update(n)
            infos = self.locals["infos"]
            if self.locals["dones"][0] and "episode" in infos[0]:
                # one entry per copy: agents of a copy share f2 and detections
                per_copy = {}
                for info in infos:
                    ep = info.get("episode")
                    if ep is not None and "f2" in ep:
                        per_copy.setdefault(ep.get("copy", len(per_copy)), ep)
                self._f2 += [ep["f2"] for ep in per_copy.values()]
                self._det += [ep["detections"] for ep in per_copy.values()]
            return True

        def _on_rollout_end(self) -> None:
            if self._f2:
                self.logger.record("rollout/f2", float(np.mean(self._f2)))
                self.logger.record("rollout/detections", float(np.mean(self._det)))
                self._f2, self._det = [], []
            t = self.num_timesteps
            nxt = None if next_stage is None else next_stage(t)
            if nxt is not None:  # the next curriculum stage: its env flies from the next rollout
                self._swap(*nxt)
            if t >= self._next_eval:
                self._next_eval += tc.eval.every_steps * max(1, (t - self._next_eval) // tc.eval.every_steps + 1)
                self._evaluate(t)
            if t >= self._next_ckpt:
                self._next_ckpt += tc.checkpoint_every_steps * max(1, (t - self._next_ckpt) // tc.checkpoint_every_steps + 1)
                save_model(self.model, run / "checkpoints" / f"step_{t}.zip")
            self._checkpoint(t)

        def _evaluate(self, t: int) -> None:
            ev = evaluate_model(self.model, env_cfg, eval_seeds)
            self.logger.record("eval/f2_mean", ev["f2_mean"])
            self.logger.record("eval/detections_mean", ev["detections_mean"])
            rows = state.setdefault("evaluations", [])
            rows.append({"timesteps": t, **ev, "wall_time_s": round(state["wall_time_s"] + self._elapsed(), 2)})
            write_text(run / "evaluations.csv", csv_text(rows))
            if ev["f2_mean"] > state.get("best_f2", -np.inf):
                state["best_f2"] = ev["f2_mean"]
                state["best_timesteps"] = t
                save_model(self.model, run / "best.zip")
            if getattr(self, "_bar", None) is not None:
                self._bar.set_postfix(eval_f2=f"{ev['f2_mean']:.3f}", best=f"{state['best_f2']:.3f}")

        def _elapsed(self) -> float:
            return time.perf_counter() - state["_t0"]

        def _swap(self, venv, base) -> None:
            """Fly ``venv`` from the next rollout on (same number of envs and spaces)."""
            nonlocal base_env
            old = self.model.get_env()
            self.model.set_env(venv)
            self.model._last_obs = venv.reset()
            self.model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
            base_env = base
            old.close()

        def _checkpoint(self, t: int) -> None:
            save_model(self.model, run / "checkpoints" / "last.zip")
            nxt = getattr(base_env, "_next_episode", None)
            state.update(timesteps=t, next_episode=None if nxt is None else int(nxt),
                         stream_seed=int(base_env.stream_seed), next_eval=self._next_eval,
                         next_ckpt=self._next_ckpt)
            if tc.curriculum:
                state["stage"] = tc.stage_at(t, state["stage_ends"])
            _write_state(run, state, self._elapsed())

        def _on_training_end(self) -> None:
            if self._bar is not None:
                self._bar.close()

    return RunCallback()


class LinearSchedule:
    """``lr(progress_remaining) = lr0 * progress_remaining`` (picklable, so checkpoints keep it)."""

    def __init__(self, lr0: float):
        self.lr0 = float(lr0)

    def __call__(self, progress_remaining: float) -> float:
        return self.lr0 * max(0.0, float(progress_remaining))


def _csv_format(path: Path):
    from stable_baselines3.common.logger import CSVOutputFormat

    return CSVOutputFormat(str(path))


def _write_state(run: Path, state: dict, elapsed: float) -> None:
    out = {k: v for k, v in state.items() if not k.startswith("_")}
    out["wall_time_s"] = round(state["wall_time_s"] + elapsed, 2)
    write_json(run / "state.json", out)


#: Files a training run writes into its folder (a fresh run refuses a folder holding any of them).
RUN_FILES = ("config.yaml", "state.json", "progress*.csv", "evaluations.csv", "best.zip",
             "final.zip", "checkpoints", "tb")
#: ``state.json`` keys a resume needs, with their types.
STATE_KEYS = {"timesteps": int, "wall_time_s": (int, float), "stream_seed": int}
DEFAULT_CONFIG = Args.config


def check_run_name(name: str) -> str:
    """``--name`` is one plain folder name inside ``--runs-dir`` (no separator, ``..`` or root)."""
    text = str(name)
    if (not text.strip() or text in (".", "..") or "/" in text or os.sep in text
            or (os.altsep and os.altsep in text) or Path(text).is_absolute() or "\0" in text):
        raise ConfigError(f"--name {text!r}: must be a plain folder name inside --runs-dir "
                          "(no '/', '..' or absolute path; use --out for a folder elsewhere)")
    return text


def _resolve_run(args: Args) -> Path:
    if args.resume is not None:

        text = str(args.resume)
        if not text.strip():
            raise ConfigError("--resume: give a run folder or a run name under --runs-dir")
        p = Path(text)
        if not p.is_dir():
            q = Path(args.runs_dir) / text
            if not q.is_dir():
                raise ConfigError(f"--resume {text}: no run folder at {p}"
                                  + (f" or {q}" if q != p else ""))
            p = q
        check_run_kind(p, "train", "--resume")
        missing = [n for n in ("state.json", "checkpoints/last.zip", "config.yaml") if not (p / n).is_file()]
        if missing:
            raise ConfigError(f"--resume {text}: no run with state.json and checkpoints/last.zip "
                              f"found at {p} (missing {', '.join(missing)})")
        return p
    if args.out is not None:
        return Path(args.out)
    return Path(args.runs_dir) / check_run_name(args.name)


def _load_resume(run: Path) -> tuple:
    """``(TrainConfig, state)`` of the run in ``run``, every file checked before any training.

    Raises:
        ConfigError: one line naming the damaged file: ``config.yaml`` (not YAML, not a
            mapping, no valid ``train`` section), ``state.json`` (not JSON, a key missing or of
            the wrong type) or ``checkpoints/last.zip`` (not a readable SB3 zip).
    """


    from csc_train.sb3.policy import check_checkpoint_file

    cfg_file = run / "config.yaml"
    saved = read_yaml_file(cfg_file, "--resume: run config")
    if not isinstance(saved, dict) or not isinstance(saved.get("train"), dict):
        raise ConfigError(f"--resume: {cfg_file} is damaged (no 'train' section)")
    try:
        tc = TrainConfig.model_validate(saved["train"])
    except ValidationError as err:
        raise ConfigError(f"--resume: {cfg_file} is damaged: "
                          + format_validation_error(err, TrainConfig, "training config")) from None
    state_file = run / "state.json"
    try:
        state = json.loads(state_file.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--resume: {state_file} is damaged (not JSON: {str(exc).splitlines()[0]})") from None
    except OSError as exc:
        raise ConfigError(f"--resume: cannot read {state_file} ({exc.strerror or exc})") from None
    if not isinstance(state, dict):
        raise ConfigError(f"--resume: {state_file} is damaged (not a JSON object)")
    for key, types in STATE_KEYS.items():
        v = state.get(key)
        if key not in state:
            raise ConfigError(f"--resume: {state_file} is damaged (no {key!r})")
        if isinstance(v, bool) or not isinstance(v, types) or (isinstance(v, (int, float)) and not
                                                              (np.isfinite(v) and v >= 0)):
            raise ConfigError(f"--resume: {state_file} is damaged ({key!r} = {v!r} is not a "
                              "non-negative number)")
    nxt = state.get("next_episode")
    if nxt is not None and (isinstance(nxt, bool) or not isinstance(nxt, int) or nxt < 0):
        raise ConfigError(f"--resume: {state_file} is damaged ('next_episode' = {nxt!r})")
    last = run / "checkpoints" / "last.zip"
    try:
        check_checkpoint_file(last)
    except ConfigError as exc:
        raise ConfigError(f"--resume: {exc}") from None
    _load_last(last)  # the whole checkpoint, before the folder is touched
    return tc, state


def _load_last(last: Path, cls=None, **kw):
    """``PPO.load(last)`` (or ``cls.load``), or a one-line :class:`ConfigError` naming the file."""
    from stable_baselines3 import PPO

    try:
        return (cls or PPO).load(str(last), device="cpu", **kw)
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # SB3/torch raise anything on damaged contents
        first = (str(exc).strip().splitlines() or ["damaged contents"])[0].split(". ")[0]
        raise ConfigError(f"--resume: {last} cannot be loaded ({type(exc).__name__}: "
                          f"{first[:200]})") from None


def train(args: Args):
    """Train (or resume) one run; returns the trained SB3 model (run folder: ``model.csc_run_dir``).

    Raises:
        ConfigError: bad config, or a resume target that is not a run folder, or a new run
            whose folder already holds a run; every file of a resumed run is checked first.
    """
    log = args.log or print
    if args.resume is not None:
        if args.seed is not None or args.adapter is not None or args.overrides:
            raise ConfigError("--resume continues a run with its own config; --seed, --adapter "
                              "and --set cannot change it (start a new run with --name instead)")
        if args.config not in (None, DEFAULT_CONFIG):
            raise ConfigError(f"--resume continues a run with its own saved config.yaml; --config "
                              f"{args.config} cannot change it (start a new run with --name instead)")
        if args.name is not None or args.out is not None:
            raise ConfigError("--resume continues the run in its own folder; drop --name/--out")
        run = _resolve_run(args)
        tc, state = _load_resume(run)
        if args.total_steps is not None:
            tc = tc.model_copy(update={"total_timesteps": int(args.total_steps)})
    else:
        if args.name is not None and args.out is None:
            check_run_name(args.name)
        over = dict(args.overrides or {})
        if args.total_steps is not None:
            over["total_timesteps"] = int(args.total_steps)
        if args.seed is not None:
            over["seed"] = int(args.seed)
        if args.adapter is not None:
            over["adapter"] = args.adapter
        config = DEFAULT_CONFIG if args.config is None else args.config
        tc = load_train_config(config, overrides=over)
        name = args.name or f"ppo_{Path(config).stem}_s{tc.seed}"
        run = Path(args.out) if args.out is not None else Path(args.runs_dir) / name
        if (run / "state.json").exists():
            raise ConfigError(f"run folder {run} already holds a run; use --resume {run} "
                              "or another --name / --out")
        if tc.adapter == "supersuit":
            log("note: the supersuit adapter cannot resume its world stream: a --resume of this "
                "run replays the worlds from the start of the stream (use adapter: batched)")
        state = {"timesteps": 0, "wall_time_s": 0.0}

    env_cfg = tc.load_env_config()
    # the folder is owned for the run's whole life: a second run into it fails at once; a fresh
    # run refuses a folder holding another run's files; a resume drops the sealed finals first
    folder = RunFolder(run, kind="train", outputs=RUN_FILES, temp_dirs=("checkpoints",))
    with sigterm_raises():
        if args.resume is None:
            folder.open(fresh=True)
        else:
            folder.acquire()
            try:  # the last run's final.zip and manifest go now; its state and best model stay
                folder.begin_resume(extra_finals=("final.zip",),
                                    keep=("config.yaml", "state.json", "evaluations.csv", "best.zip"))
            except BaseException:
                folder._abandon()
                raise
        with folder:
            model = _train(args, run, tc, state, env_cfg, log)
            folder.finish([f for f in ("config.yaml", "state.json", "evaluations.csv", "best.zip",
                                       "final.zip") if (run / f).is_file()],
                          timesteps=int(model.num_timesteps))
    return model


def _train(args: Args, run: Path, tc: TrainConfig, state: dict, env_cfg, log):
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger, make_output_format

    rollout = tc.ppo.n_steps * tc.n_copies * env_cfg.n_agents
    whole = -(-tc.total_timesteps // rollout) * rollout
    if whole != tc.total_timesteps:
        # SB3 collects whole rollouts: say so, and make the total (and the bar) what is trained
        log(f"note: {tc.total_timesteps} agent-steps rounded up to {whole}, a whole number of "
            f"rollouts of {rollout} (ppo.n_steps {tc.ppo.n_steps} x n_copies {tc.n_copies} x "
            f"{env_cfg.n_agents} agents)")
        tc = tc.model_copy(update={"total_timesteps": whole})
    run.mkdir(parents=True, exist_ok=True)
    tc_dict = tc.model_dump(mode="json")
    tc_dict["source_dir"] = str(Path(tc.source_dir).resolve())
    with atomic_write(run / "config.yaml") as fh:
        yaml.safe_dump({"train": tc_dict, "env": config_to_dict(env_cfg)}, fh, sort_keys=False)

    set_torch_determinism(tc.torch_threads, tc.deterministic_torch)
    clone = None
    if tc.finetune is not None:
        from csc_train.sb3.finetune import load_clone  # torch: only for a fine-tuning run

        # the clone's observations, speed normalisation included, are the run's
        clone = load_clone(tc.finetune_checkpoint_path())
    clone_norm = getattr(clone, "csc_normalisation", None) or {}
    speed_max = clone_norm.get("speed_max")
    # the stage ends are fixed when the run starts (a --resume --total-steps does not move them)
    ends = [int(e) for e in state.setdefault("stage_ends", tc.stage_ends()[:-1])] if tc.curriculum else []
    stage = tc.stage_at(int(state["timesteps"]), ends)  # 0 for a fresh run of a curriculum
    venv, base = make_vec_env(tc, seed=stage_seed(tc, stage), speed_max=speed_max, stage=stage)
    flying = {"stage": stage}

    def next_stage(t: int):
        k = tc.stage_at(t, ends)
        if k == flying["stage"]:
            return None
        flying["stage"] = k
        log(f"curriculum: stage {k} of {len(tc.curriculum)} from agent-step {t}")
        return make_vec_env(tc, seed=stage_seed(tc, k), speed_max=speed_max, stage=k)

    p = tc.ppo
    if args.resume is not None:
        if tc.finetune is not None:
            from csc_train.sb3.finetune import GuidedPPO, attach_clone

            model = _load_last(run / "checkpoints" / "last.zip", env=venv, cls=GuidedPPO)
            attach_clone(model, clone)
        else:
            model = _load_last(run / "checkpoints" / "last.zip", env=venv)
        # continue the training stream where the checkpoint left it (a partial episode is lost)
        base.seed(state["stream_seed"])
        if getattr(base, "resumes_stream", True) and state.get("next_episode") is not None:
            base._next_episode = int(state["next_episode"])
        else:
            log("note: the supersuit adapter cannot resume its world stream: this leg replays the "
                "worlds from the start of the run's stream")
    else:
        from csc_train.sb3.networks import policy_kwargs

        lr = p.learning_rate if p.lr_schedule == "constant" else LinearSchedule(p.learning_rate)
        algo, extra = PPO, {}
        if tc.finetune is not None:
            from csc_train.sb3.finetune import GuidedPPO  # torch: only for a fine-tuning run

            ft = tc.finetune
            algo = GuidedPPO
            extra = {"critic_warmup_updates": ft.critic_warmup_updates, "kl_coef": ft.kl_coef,
                     "kl_anneal_timesteps": int(round(ft.kl_anneal_fraction * tc.total_timesteps))}
        model = algo(
            "MlpPolicy", venv, learning_rate=lr, n_steps=p.n_steps,
            batch_size=p.batch_size, n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda,
            clip_range=p.clip_range, ent_coef=p.ent_coef, vf_coef=p.vf_coef,
            max_grad_norm=p.max_grad_norm, target_kl=p.target_kl,
            normalize_advantage=p.normalize_advantage, seed=tc.seed, device="cpu", verbose=0,
            policy_kwargs=policy_kwargs(p.net_arch, p.activation, p.log_std_init, p.shared_trunk),
            **extra)
        base.seed(stage_seed(tc, stage))  # SB3 seeded the env with the run's seed: a stage has its own
        # saved with every checkpoint: the policy later builds the observations it was trained on
        model.csc_observation, model.csc_normalisation = observation_record(env_cfg)
        if tc.finetune is not None:
            from csc_train.sb3.finetune import start_from_clone

            if clone_norm:
                model.csc_normalisation = dict(clone_norm)
            start_from_clone(model, tc.finetune_checkpoint_path(), model.csc_observation, clone=clone)
    csv_name = "progress.csv" if state["timesteps"] == 0 else f"progress_from_{state['timesteps']}.csv"
    # SB3's CSV writer truncates its file, so a resumed leg writes its own progress CSV
    model.set_logger(Logger(str(run), [make_output_format("tensorboard", str(run / "tb")),
                                       _csv_format(run / csv_name)]))
    remaining = tc.total_timesteps - model.num_timesteps
    state["_t0"] = time.perf_counter()
    cb = _make_callback(run, tc, env_cfg, base, state, tc.total_timesteps, args.progress,
                        next_stage=next_stage if tc.curriculum else None)
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=cb, reset_num_timesteps=False,
                    tb_log_name="tb")
    else:  # a resume whose --total-steps the run has already done: seal it as it is
        log(f"note: the run has done {model.num_timesteps} agent-steps, at least the "
            f"{tc.total_timesteps} asked: no more training")
        cb.init_callback(model)
    save_model(model, run / "final.zip")
    evals = state.get("evaluations", [])
    if not evals or evals[-1]["timesteps"] != model.num_timesteps:
        cb._evaluate(model.num_timesteps)  # always end with an evaluation of the final model
    state["timesteps"] = model.num_timesteps
    _write_state(run, state, time.perf_counter() - state["_t0"])
    model.get_env().close()
    model.csc_run_dir = run
    return model
