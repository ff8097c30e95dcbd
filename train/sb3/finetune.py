"""PPO fine-tuning of a behaviour clone: critic warm-up, then PPO with an annealed KL to the clone.

A clone (``train/imitation.py``, e.g. ``train/checkpoints/learned_paper.zip``) stops at its
teacher; its critic is untrained. :class:`GuidedPPO` is SB3's PPO with two changes to its update
(:meth:`GuidedPPO.train`), set by the training config's ``finetune:`` section
(:class:`csc_train.config.FinetuneSettings`):

1. **Critic warm-up.** The first ``critic_warmup_updates`` updates minimise the value loss only and
   move only the critic's own layers (``mlp_extractor.value_net`` and ``value_net``; a trunk
   shared with the actor stays), so the policy that flies is the clone until the critic can
   judge it (Jump-Start RL's guide-policy phase, with the guide as the learner's own start).
2. **KL to the clone.** Afterwards the loss is PPO's plus ``c(t) KL(pi_clone(.|s) || pi(.|s))``
   averaged over the minibatch's states, with ``c(t) = kl_coef * max(0, 1 - t / (
   kl_anneal_fraction * total_timesteps))``, ``t`` the agent-steps done: a behaviour-cloning
   term with the clone's soft labels (its gradient is that of the cross-entropy to the clone's
   action distribution), zero where the policy equals the clone, faded out so PPO alone has the
   last word.

The clone is frozen and never saved in the run's checkpoints (``finetune.checkpoint`` names it);
a checkpoint is an ordinary PPO zip (``ppo:PATH`` flies it, ``PPO.load`` reads it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import sum_independent_dims
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from csc_env.config import ConfigError

__all__ = ["GuidedPPO", "load_clone", "start_from_clone", "attach_clone", "critic_parameters",
           "kl_to_clone"]


def critic_parameters(policy) -> list:
    """The parameters only the critic uses: its own MLP layers, its head and, when the features
    extractor is not shared, the critic's extractor."""
    mods = [policy.mlp_extractor.value_net, policy.value_net]
    if not policy.share_features_extractor:
        mods.append(policy.vf_features_extractor)
    return list({id(p): p for m in mods for p in m.parameters()}.values())


def kl_to_clone(clone_dist, dist) -> th.Tensor:
    """``(n,)`` ``KL(clone || policy)`` per state of two SB3 distributions of one action space."""
    kl = th.distributions.kl_divergence(clone_dist.distribution, dist.distribution)
    return kl if kl.dim() == 1 else sum_independent_dims(kl)


def load_clone(path: "str | Path"):
    """``PPO.load(path)`` on the CPU, or a one-line :class:`ConfigError` naming
    ``finetune.checkpoint``."""
    from csc_train.sb3.policy import check_checkpoint_file

    path = Path(path)
    try:
        check_checkpoint_file(path)
        return PPO.load(str(path), device="cpu")
    except ConfigError as exc:
        raise ConfigError(f"finetune.checkpoint: {exc}") from None
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # SB3/torch raise anything on damaged contents
        first = (str(exc).strip().splitlines() or ["damaged contents"])[0].split(". ")[0]
        raise ConfigError(f"finetune.checkpoint: {path} cannot be loaded ({type(exc).__name__}: "
                          f"{first[:200]})") from None


def attach_clone(model: "GuidedPPO", clone) -> None:
    """Give ``model`` the frozen copy of ``clone``'s policy its KL term compares against."""
    guide = clone.policy
    guide.set_training_mode(False)
    for p in guide.parameters():
        p.requires_grad_(False)
    model.guide_policy = guide


def start_from_clone(model: "GuidedPPO", path: "str | Path", observation: dict,
                     clone=None) -> None:
    """Copy the clone's weights into ``model`` and attach it as the guide (``clone``: the loaded
    checkpoint at ``path``, else it is loaded). The run must build the clone's observations,
    its speed normalisation (``csc_normalisation``) included: pass the clone's ``speed_max`` to
    the run's env (:func:`train.ppo.make_vec_env`) and record it in ``model``.

    Raises:
        ConfigError: naming ``finetune.checkpoint`` when the clone's observation or action space,
            its recorded observation settings or normalisation, or its network differ from the
            run's.
    """
    clone = load_clone(path) if clone is None else clone
    norm = getattr(clone, "csc_normalisation", None)
    if norm is not None and dict(norm) != dict(getattr(model, "csc_normalisation", None) or {}):
        raise ConfigError(f"finetune.checkpoint: {path} normalises observations with {dict(norm)}, "
                          f"the run with {getattr(model, 'csc_normalisation', None)}")
    ours, theirs = model.observation_space, clone.observation_space
    if ours.shape != theirs.shape:
        raise ConfigError(f"finetune.checkpoint: {path} takes observations of shape "
                          f"{theirs.shape}, the run's env gives {ours.shape} (set the env_overrides "
                          "the clone was trained with, e.g. env.obs_window)")
    if model.action_space != clone.action_space:
        raise ConfigError(f"finetune.checkpoint: {path} acts in {clone.action_space}, the run's "
                          f"env in {model.action_space} (env.action_mode / env.n_discrete_actions)")
    rec = getattr(clone, "csc_observation", None)
    if rec is not None and dict(rec) != dict(observation):
        raise ConfigError(f"finetune.checkpoint: {path} was trained on observations {dict(rec)}, "
                          f"the run builds {dict(observation)}")
    try:
        model.policy.load_state_dict(clone.policy.state_dict())
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise ConfigError(f"finetune.checkpoint: {path} has another network than ppo.net_arch / "
                          f"ppo.shared_trunk / ppo.activation give ({first[:200]})") from None
    attach_clone(model, clone)


class GuidedPPO(PPO):
    """SB3 PPO with a critic-only warm-up and an annealed ``KL(clone || policy)`` term.

    Args (besides PPO's):
        critic_warmup_updates: first updates that train the critic's own layers only.
        kl_coef: initial weight of the KL term.
        kl_anneal_timesteps: agent-steps over which the weight falls linearly to 0.

    Attach the clone with :func:`attach_clone` (or :func:`start_from_clone`) before learning.
    """

    def __init__(self, *args, critic_warmup_updates: int = 0, kl_coef: float = 0.0,
                 kl_anneal_timesteps: int = 1, **kwargs):
        super().__init__(*args, **kwargs)
        self.critic_warmup_updates = int(critic_warmup_updates)
        self.kl_coef = float(kl_coef)
        self.kl_anneal_timesteps = max(1, int(kl_anneal_timesteps))
        self.guided_updates = 0  # train() calls so far (saved: a resume keeps the schedule)
        self.guide_policy = None

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + ["guide_policy"]

    def kl_weight(self, timesteps: int | None = None) -> float:
        """``kl_coef * max(0, 1 - t / kl_anneal_timesteps)`` at ``t`` agent-steps (default now)."""
        t = self.num_timesteps if timesteps is None else timesteps
        return self.kl_coef * max(0.0, 1.0 - t / self.kl_anneal_timesteps)

    def in_warmup(self) -> bool:
        """Whether the next update is a critic-only one."""
        return self.guided_updates < self.critic_warmup_updates

    def train(self) -> None:
        """One update on the rollout buffer: SB3's ``PPO.train`` with the warm-up and KL term."""
        warmup = self.in_warmup()
        coef = 0.0 if warmup else self.kl_weight()
        if coef > 0.0 and self.guide_policy is None:
            raise RuntimeError("GuidedPPO: attach the clone (csc_train.sb3.finetune.attach_clone) first")
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        critic = {id(p) for p in critic_parameters(policy)}
        frozen = [p for p in policy.parameters() if id(p) not in critic]
        pg_losses, value_losses, entropy_losses, clip_fractions, kls = [], [], [], [], []
        approx_kl_divs = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for data in self.rollout_buffer.get(self.batch_size):
                actions = data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = data.actions.long().flatten()
                if warmup:
                    values = policy.predict_values(data.observations).flatten()
                    value_loss = F.mse_loss(data.returns, values)
                    value_losses.append(value_loss.item())
                    loss = self.vf_coef * value_loss
                else:
                    # SB3's evaluate_actions, keeping the distribution for the KL term
                    features = policy.extract_features(data.observations)
                    if policy.share_features_extractor:
                        latent_pi, latent_vf = policy.mlp_extractor(features)
                    else:
                        latent_pi = policy.mlp_extractor.forward_actor(features[0])
                        latent_vf = policy.mlp_extractor.forward_critic(features[1])
                    dist = policy._get_action_dist_from_latent(latent_pi)
                    log_prob = dist.log_prob(actions)
                    values = policy.value_net(latent_vf).flatten()
                    entropy = dist.entropy()
                    adv = data.advantages
                    if self.normalize_advantage and len(adv) > 1:
                        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                    ratio = th.exp(log_prob - data.old_log_prob)
                    policy_loss = -th.min(adv * ratio,
                                          adv * th.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                    pg_losses.append(policy_loss.item())
                    clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                    value_loss = F.mse_loss(data.returns, values)  # no value clipping (clip_range_vf)
                    value_losses.append(value_loss.item())
                    entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                    entropy_losses.append(entropy_loss.item())
                    loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                    if coef > 0.0:
                        with th.no_grad():
                            clone_dist = self.guide_policy.get_distribution(data.observations)
                        kl = kl_to_clone(clone_dist, dist).mean()
                        kls.append(kl.item())
                        loss = loss + coef * kl
                    with th.no_grad():
                        log_ratio = log_prob - data.old_log_prob
                        approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                        approx_kl_divs.append(approx_kl_div)
                    if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                        continue_training = False
                        break
                policy.optimizer.zero_grad()
                loss.backward()
                if warmup:
                    for p in frozen:  # Adam skips parameters without a gradient: they stay put
                        p.grad = None
                th.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        self.guided_updates += 1
        ev = explained_variance(self.rollout_buffer.values.flatten(),
                                self.rollout_buffer.returns.flatten())
        rec = self.logger.record
        rec("train/value_loss", float(np.mean(value_losses)))
        rec("train/explained_variance", ev)
        rec("train/critic_warmup", int(warmup))
        rec("train/clone_kl_coef", coef)
        if kls:
            rec("train/clone_kl", float(np.mean(kls)))
        if not warmup:
            rec("train/policy_gradient_loss", float(np.mean(pg_losses)))
            rec("train/entropy_loss", float(np.mean(entropy_losses)))
            rec("train/clip_fraction", float(np.mean(clip_fractions)))
            if approx_kl_divs:
                rec("train/approx_kl", float(np.mean(approx_kl_divs)))
        rec("train/n_updates", self._n_updates, exclude="tensorboard")
        rec("train/clip_range", clip_range)
