"""PPO's update on tensors: the metric-aware advantages, the clipped-surrogate epochs, their
diagnostics. The agent hands these functions its networks, optimisers and flat batch."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from ...reward.chain_rule import critic_j_hat, start_j_hat
from ..advantage import chain_rule_advantage, gae, paper_advantage
from ..networks import Actor
from ..protocol import RhoHat
from ..rollout import Rollout
from .config import PPOConfig

#: ``(obs, actions) -> (log π(a | s), entropy)``: the actor's, or one log-probability per
#: action dimension (:func:`~metricwrap.agents.ppo.per_agent.factorised_log_prob_entropy`)
LogProb = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


@dataclass
class Batch:
    """One rollout flattened to B = T·N samples.

    Attributes:
        obs: ``(B, obs_dim)`` normalised observations.
        actions: ``(B, act_dim)`` float32 samples (Discrete: ``(B,)`` int64).
        logprobs: ``(B,)`` log π_θ̄(a | s) of the behaviour policy (per agent: ``(B, A)``,
            log π̄_i(a_i | s) of each action dimension).
        advantages: ``(B,)`` scalar Â (per agent: ``(B, A)``, Â_i).
        returns: ``(B, D)`` vector λ-returns G (per agent: ``(B, A·D)``).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor


def rollout_gae(
    rollout: Rollout, rewards: torch.Tensor, cfg: PPOConfig
) -> tuple[torch.Tensor, torch.Tensor, Callable[[], torch.Tensor]]:
    """GAE of `rewards` ``(T, N, K)`` against the rollout's values ``(T, N, K)``: the vector
    advantages and λ-returns, and ``to_go()``, the rollout's own discounted rewards to go
    Σ_k γ^k r_{t+k} with no value bootstrapped (the last fallback of Ĵ), computed on demand."""
    ends = rollout.terminated if cfg.bootstrap_timeouts else rollout.terminated | rollout.truncated
    flat = rewards.detach().float()

    def to_go() -> torch.Tensor:
        zero = torch.zeros_like(rollout.values)
        return gae(flat, zero, zero, zero[0], ends, rollout.truncated, cfg.gamma, 1.0)[1]

    with torch.no_grad():
        vector_adv, returns = gae(
            flat,
            rollout.values,
            rollout.bootstrap_values,
            rollout.next_value,
            ends,
            rollout.truncated,
            cfg.gamma,
            cfg.gae_lambda,
        )
    return vector_adv, returns, to_go


def ppo_advantages(
    rollout: Rollout, rewards: torch.Tensor, rho_hat: RhoHat, cfg: PPOConfig
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """The scalar advantages Â ``(T, N)``, the vector λ-returns G ``(T, N, D)`` of `rewards`
    ``(T, N, D)``, and ρ̂(Ĵ) (``cfg.advantage``: paper or chain_rule)."""
    vector_adv, returns, to_go = rollout_gae(rollout, rewards, cfg)
    with torch.no_grad():
        if cfg.advantage == "paper":
            j_hat = critic_j_hat(rollout.values, rollout.episode_start)
            advantages = paper_advantage(returns, rollout.values, rho_hat)
        else:
            j_hat = (
                start_j_hat(rho_hat, rollout.values, returns, rollout.episode_start, to_go)
                if cfg.j_hat == "critic"
                else critic_j_hat(returns, rollout.episode_start)
            )
            advantages = chain_rule_advantage(vector_adv, j_hat, rho_hat)
        return advantages, returns, float(rho_hat(j_hat))


def minibatch_epochs(
    batch: Batch,
    actor: Actor,
    critic: nn.Module,
    optimizers: tuple[torch.optim.Optimizer, torch.optim.Optimizer],
    cfg: PPOConfig,
    generator: torch.Generator,
    log_prob: LogProb | None = None,
) -> list[torch.Tensor]:
    """``cfg.update_epochs`` passes over `batch` in minibatches drawn from `generator`, each
    one gradient step of actor and critic; stopped at the first minibatch whose approximate KL
    exceeds 1.5 × ``cfg.target_kl`` (after the first). Each step's (policy loss, value loss,
    entropy, approx KL, clip fraction) ``(5,)``. ``log_prob``: ``(obs, actions) -> (log-probs,
    entropy)``, the actor's own by default; per agent, one log-probability per action
    dimension ``(B, A)``, each with its own ratio and advantage."""
    B = batch.obs.shape[0]
    log_prob = actor.log_prob_entropy if log_prob is None else log_prob
    stats: list[torch.Tensor] = []
    for _ in range(cfg.update_epochs):
        order = torch.randperm(B, generator=generator)
        for start in range(0, B, cfg.minibatch_size):
            idx = order[start : start + cfg.minibatch_size]
            logprob, entropy = log_prob(batch.obs[idx], batch.actions[idx])
            log_ratio = logprob - batch.logprobs[idx]
            ratio = log_ratio.exp()  # ω_t(θ) = π_θ(a|s) / π_θ̄(a|s), or ω_t,i per dimension
            with torch.no_grad():
                if log_ratio.ndim == 1:
                    approx_kl = ((ratio - 1) - log_ratio).mean()  # k3 estimator of KL(old‖new)
                else:  # the joint ratio Π_i ω_t,i
                    joint = log_ratio.sum(-1)
                    approx_kl = ((joint.exp() - 1) - joint).mean()
                clipped = ((ratio - 1).abs() > cfg.clip_coef).float().mean()
            if cfg.target_kl is not None and stats and approx_kl > 1.5 * cfg.target_kl:
                return stats
            losses = _step(ratio, entropy, batch, idx, actor, critic, optimizers, cfg)
            with torch.no_grad():
                stats.append(torch.stack([*losses, approx_kl, clipped]))
    return stats


def clipped_surrogate(ratio: torch.Tensor, adv: torch.Tensor, clip_coef: float) -> torch.Tensor:
    """The clipped-surrogate loss (to minimise) of ratios and advantages ``(B,)``, or per
    action dimension ``(B, A)`` (the diagonal Gaussian's ratio factorises).

    eq. ePPO: maximise mean_t min(ω_t Â_t, clip_ε(ω_t) Â_t); per agent, maximise
    mean_t Σ_i min(ω_t,i Â_t,i, clip_ε(ω_t,i) Â_t,i).

    Example:
        >>> ratio, adv = torch.tensor([1.5, 0.5]), torch.tensor([1.0, 1.0])
        >>> clipped_surrogate(ratio, adv, 0.25).item()      # −(1.25 + 0.5) / 2
        -0.875
    """
    clipped = ratio.clamp(1 - clip_coef, 1 + clip_coef)
    loss = torch.max(-adv * ratio, -adv * clipped)
    return (loss if loss.ndim == 1 else loss.sum(-1)).mean()


def _step(
    ratio: torch.Tensor,
    entropy: torch.Tensor,
    batch: Batch,
    idx: torch.Tensor,
    actor: Actor,
    critic: nn.Module,
    optimizers: tuple[torch.optim.Optimizer, torch.optim.Optimizer],
    cfg: PPOConfig,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One gradient step of actor and critic on the minibatch `idx`; its (policy loss, value
    loss, mean entropy)."""
    adv = batch.advantages[idx]
    if cfg.norm_adv and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    policy_loss = clipped_surrogate(ratio, adv, cfg.clip_coef)
    entropy = entropy.mean()
    # eq. l2critic, componentwise and summed: Σ_d mean_t (V_φ,d(s_t) − G_t,d)²
    value_loss = (critic(batch.obs[idx]) - batch.returns[idx]).square().mean(0).sum()
    loss = policy_loss - cfg.ent_coef * entropy + cfg.vf_coef * value_loss
    for optimizer in optimizers:
        optimizer.zero_grad(set_to_none=True)
    loss.backward()  # actor and critic share no parameters: one backward serves both
    nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm, foreach=True)
    nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm, foreach=True)
    for optimizer in optimizers:
        optimizer.step()
    return policy_loss, value_loss, entropy


def update_stats(
    stats: list[torch.Tensor],
    values: torch.Tensor,
    returns: torch.Tensor,
    rho_of_j: float,
    cfg: PPOConfig,
    actor: Actor,
) -> dict[str, float]:
    """The update's diagnostics: its minibatch steps' mean losses, KL and clip fraction, the
    critic's explained variance of the flat returns ``(B, D)`` by the rollout's `values`
    ``(T, N, D)``, ρ̂(Ĵ), the share of planned steps taken (with a target KL) and σ."""
    B, D = returns.shape
    mean_stats = torch.stack(stats).mean(0).tolist()
    flat_values = values.reshape(B, D)
    explained = 1 - (returns - flat_values).var(0) / returns.var(0).clamp_min(1e-8)
    result = dict(
        zip(["policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"], mean_stats)
    )
    result["explained_variance"] = float(explained.mean())
    result["rho_hat_of_j_hat"] = rho_of_j
    if cfg.target_kl is not None:
        planned = cfg.update_epochs * -(-B // cfg.minibatch_size)
        result["update_fraction"] = len(stats) / planned  # minibatch steps taken
    if actor.log_std is not None:
        result["action_std"] = actor.log_std.detach().exp().mean().item()
    return result


def reinforce_step(
    actor: Actor,
    optimizer: torch.optim.Optimizer,
    obs: torch.Tensor,
    actions: torch.Tensor,
    weights: torch.Tensor,
    cfg: PPOConfig,
) -> dict[str, float]:
    """One REINFORCE step on the actor, loss = −mean(w · log π(a | s)), on normalised `obs`
    ``(B, obs_dim)``, stored samples `actions` and per-sample `weights` ``(B,)``."""
    logprob, entropy = actor.log_prob_entropy(obs, actions)
    loss = -(weights.detach() * logprob).mean()
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm, foreach=True)
    optimizer.step()
    return {"policy_loss": loss.item(), "entropy": entropy.mean().item()}
