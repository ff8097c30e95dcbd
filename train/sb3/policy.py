"""A trained stable-baselines3 policy as a csc-env :class:`~csc_env.policy.Policy`.

``make_policy("ppo:PATH", cfg)`` returns :meth:`SB3Policy.load(PATH, cfg) <SB3Policy.load>`,
so a learned policy flies in :func:`csc_env.experiment.missions.run_missions`, ``csc simulate`` /
``csc compare``, the NSGA-II problem and ``csc evaluate``. The one network is shared by every
UAV (parameter sharing) and each UAV acts on its own observation (decentralised execution).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Optional

import numpy as np
import torch
import yaml
from gymnasium import spaces

from csc_env.config import ConfigError
from csc_env.config.limits import env_observation_size
from csc_env.envs.settings import ObservationSettings, observation_fields, with_observation
from csc_env.envs.settings import observation_record as observation_fields_record
from csc_env.policy import Policy, SimView, check_observations
from csc_env.runs.folders import open_finished_run, read_status
from csc_train.sb3.vec_env import action_to_unit

__all__ = ["SB3Policy", "OBSERVATION_KEYS", "NORMALISATION_KEYS", "LEGACY_SPEED_MAX",
           "observation_record"]

#: The env settings every checkpoint records (the window sizes); the optional parts
#: (``obs_last_turn``, ``obs_teammates``) are recorded only when on, so a record without them
#: means off (:func:`csc_env.envs.settings.observation_record`).
OBSERVATION_KEYS = ("obs_window", "obs_coarse")
#: The normalisation constants of the observation (besides the grid's own size and horizon).
NORMALISATION_KEYS = ("speed_max",)
#: ``speed_max`` of checkpoints that do not record it and have no run ``config.yaml`` beside them:
#: every such checkpoint shipped or written so far was trained on ``configs/small.yaml``, whose
#: ``bounds.speed_m_s`` upper bound (30 m/s) normalised its speeds.
LEGACY_SPEED_MAX = 30.0


def observation_record(env_cfg) -> tuple[dict, dict]:
    """What ``csc train`` stores in a checkpoint for ``env_cfg``: ``(model.csc_observation,
    model.csc_normalisation)``, the window sizes and the normalisation constants."""
    return observation_fields_record(env_cfg.env), {"speed_max": float(env_cfg.bounds.speed_m_s[1])}


def _run_folder_speed_max(path: Path) -> Optional[float]:
    """``bounds.speed_m_s[1]`` of the run that wrote ``path`` (``runs/<name>/{best,...}.zip``)."""
    for folder in (path.parent, path.parent.parent):
        cfg = folder / "config.yaml"
        if cfg.is_file():
            try:
                doc = yaml.safe_load(cfg.read_text()) or {}
                return float(doc["env"]["bounds"]["speed_m_s"][1])
            except (KeyError, TypeError, IndexError, ValueError, yaml.YAMLError, OSError):
                return None
    return None


def check_checkpoint_file(path: Path) -> None:
    """A one-line :class:`ConfigError` naming ``path`` unless it looks like an SB3 checkpoint.

    Checked before SB3 reads it: a readable zip (not truncated) holding ``data`` (JSON of the
    algorithm's attributes, parsed here) and ``policy.pth``.
    """

    if path.is_dir():
        raise ConfigError(f"policy checkpoint {path}: is a folder, not a .zip file")
    if not path.is_file():
        raise ConfigError(f"policy checkpoint not found: {path}")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            missing = [n for n in ("data", "policy.pth") if n not in names]
            if missing:
                raise ConfigError(f"policy checkpoint {path}: not a stable-baselines3 checkpoint "
                                  f"(the zip has no {' or '.join(missing)})")
            bad = z.testzip()
            if bad is not None:
                raise ConfigError(f"policy checkpoint {path}: damaged zip ({bad} fails its CRC check)")
            try:
                data = json.loads(z.read("data"))
                if not isinstance(data, dict):
                    raise ValueError("not a JSON object")
            except (ValueError, UnicodeDecodeError) as exc:
                raise ConfigError(f"policy checkpoint {path}: its data entry is not valid JSON "
                                  f"({str(exc).splitlines()[0]})") from None
    except ConfigError:
        raise
    except PermissionError as exc:
        raise ConfigError(f"policy checkpoint {path}: cannot read it ({exc.strerror})") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
        raise ConfigError(f"policy checkpoint {path}: not a readable .zip "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'damaged'})") from None


def _check_run_folder(path: Path) -> None:
    """A checkpoint inside a ``csc train`` run folder is only read from a finished run."""

    for folder in (path.parent, path.parent.parent):
        st = read_status(folder)
        if st is not None and st.get("kind") == "train":
            open_finished_run(folder, kind="train", verify=False)
            return


class SB3Policy(Policy):
    """Deterministic actions of an SB3 policy network for all agents of all copies at once.

    The turn rate is ``u = a * psi_dot_max`` with ``a`` the network's mean action clipped to
    ``[-1, 1]`` (eq. 10), or the evenly spaced rate of a discrete action.

    An action-chunking network (``MultiDiscrete([n] * H)``, ``csc train`` with ``bc.chunk: H``)
    predicts at step ``k`` the probabilities of the ``n`` rates at steps ``k .. k + H - 1``; the
    UAV flies the rate of highest summed probability over the predictions made for step ``k`` at
    steps ``k - H + 1 .. k`` (temporal ensembling, equal weights; fewer at the first steps). The
    sums are kept between calls: :meth:`reset` (or a call at step 0, or out of sequence) starts
    them afresh, and each copy's sums are its own, so a mission is the same alone or in a batch.

    A checkpoint written by ``csc train`` records every observation setting it was trained with
    (``model.csc_observation = {"obs_window": K, "obs_coarse": G}``, with ``obs_last_turn`` /
    ``obs_teammates`` when on, and
    ``model.csc_normalisation = {"speed_max": v}``); the policy
    then builds its observations with them (:meth:`observation_settings`), whatever
    ``env.obs_window`` or ``bounds.speed_m_s`` the flying config has. A checkpoint without the
    window sizes flies the config's own; one without ``speed_max`` takes it from the run's
    ``config.yaml`` beside it, else :data:`LEGACY_SPEED_MAX` (what such checkpoints were trained
    with), never the flying config's optimiser bound.

    Args:
        model: a loaded SB3 algorithm (``PPO``) or its ``policy``.
        name: label used in tables.
        speed_max: normalising speed when the model does not record one (see above).
    """

    uses_observations = True

    def __init__(self, model, name: str = "ppo", speed_max: Optional[float] = None):
        self.policy = getattr(model, "policy", model)
        self.policy.set_training_mode(False)
        self.name = name
        self.obs_size = int(np.prod(self.policy.observation_space.shape))
        spec = getattr(model, "csc_observation", None)
        self.observation = None if spec is None else observation_fields_record(spec)
        norm = getattr(model, "csc_normalisation", None) or {}
        self.speed_max = float(norm.get("speed_max", speed_max if speed_max is not None
                                        else LEGACY_SPEED_MAX))
        space = self.policy.action_space
        self.chunk = len(space.nvec) if isinstance(space, spaces.MultiDiscrete) else 0
        if self.chunk and len(set(int(n) for n in space.nvec)) != 1:
            raise ConfigError(f"policy {name}: an action chunk must have one number of turn rates "
                              f"per step, got {list(space.nvec)}")
        self._votes: Optional[np.ndarray] = None  # (B, H, N, n): summed chunk probabilities
        self._next_k = -1

    def reset(self, sim: SimView, seed: Optional[int] = None) -> None:
        self._votes = None
        self._next_k = -1

    def env_settings(self, env_cfg):
        """``env_cfg`` with this policy's observation settings (if its checkpoint has them)."""
        if self.observation is None:
            return env_cfg
        return with_observation(env_cfg, self.observation)

    def observation_settings(self, cfg) -> ObservationSettings:
        """The observations the policy was trained on, for missions of ``cfg``."""
        return ObservationSettings(env=self.env_settings(cfg.env), speed_max=self.speed_max)

    @classmethod
    def load(cls, path: "str | Path", cfg=None, name: Optional[str] = None) -> "SB3Policy":
        """Load a PPO checkpoint (``.zip``) on the CPU.

        Args:
            path: checkpoint written by ``model.save`` (``csc train`` writes
                ``runs/<name>/best.zip``).
            cfg: the config the policy will fly; the observation size it gives the policy (the
                checkpoint's own settings, else ``cfg.env``'s) is checked.
            name: label (default ``ppo:<file stem>``).

        Raises:
            ConfigError: missing, damaged or foreign file (one line naming it), a checkpoint of
                an unfinished ``csc train`` run, or the observation size of ``cfg.env`` differs from the
                network's input.
        """
        from stable_baselines3 import PPO

        path = Path(path)
        check_checkpoint_file(path)
        _check_run_folder(path)
        # one thread: matmul reduction order, hence every learned action, is then the same on
        # every machine and run (with 2 threads f2 can differ in the 6th digit)
        torch.set_num_threads(1)
        try:
            model = PPO.load(str(path), device="cpu")
        except (KeyboardInterrupt, MemoryError):
            raise
        except Exception as exc:  # SB3/torch raise anything on damaged contents
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "damaged contents"
            first = first.split(". ")[0]  # torch's messages run on for several sentences
            raise ConfigError(f"policy checkpoint {path}: cannot be loaded as a PPO checkpoint "
                              f"({type(exc).__name__}: {first[:200]})") from None
        pol = cls(model, name=name or f"ppo:{path.stem}", speed_max=_run_folder_speed_max(path))
        if cfg is not None:

            e = pol.env_settings(cfg.env)
            size = env_observation_size(e)
            if size != pol.obs_size:
                given = ", ".join(f"env.{k}={v}" for k, v in observation_fields(e).items())
                raise ConfigError(
                    f"policy {path}: the network takes observations of size {pol.obs_size}, "
                    f"but {given} give {size}; use the env settings the policy was trained with")
        return pol

    def act(self, sim: SimView, obs: Optional[np.ndarray] = None) -> np.ndarray:
        """Turn rates ``(B, N)`` (rad/s) from observations ``(B, N, D)``."""
        B, N = check_observations(self.name, sim, obs, self.obs_size)
        x = torch.as_tensor(obs.reshape(B * N, -1), dtype=torch.float32)
        if self.chunk:
            return self._ensemble(sim, x, B, N)
        with torch.no_grad():
            a = self.policy._predict(x, deterministic=True).cpu().numpy()
        unit = action_to_unit(a, self.policy.action_space)
        return (unit * sim.cfg.uav.turn_rate_max_rad_s).reshape(B, N)

    def _ensemble(self, sim: SimView, x: torch.Tensor, B: int, N: int) -> np.ndarray:
        """Turn rates ``(B, N)`` of the temporal ensemble of the action chunks (class docstring)."""
        H, n = self.chunk, int(self.policy.action_space.nvec[0])
        with torch.no_grad():
            dist = self.policy.get_distribution(x).distribution  # H categoricals
            probs = torch.stack([d.probs for d in dist], dim=1).cpu().numpy()  # (B*N, H, n)
        probs = probs.reshape(B, N, H, n).astype(np.float64)
        k = int(sim.k)
        if (self._votes is None or self._votes.shape != (B, H, N, n) or k == 0
                or k != self._next_k):
            self._votes = np.zeros((B, H, N, n))
        for j in range(H):  # the prediction for step k + j, kept in slot (k + j) mod H
            self._votes[:, (k + j) % H] += probs[:, :, j]
        a = self._votes[:, k % H].argmax(-1)  # (B, N)
        self._votes[:, k % H] = 0.0  # the slot is step k + H's from the next call on
        self._next_k = k + 1
        unit = action_to_unit(a, spaces.Discrete(n))
        return (unit * sim.cfg.uav.turn_rate_max_rad_s).reshape(B, N)
