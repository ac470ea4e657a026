"""Advantage estimators: per-component GAE and the two metric-aware scalarisations.

Shapes: T rollout steps, N parallel envs, D reward components. All functions are pure and take
time-major tensors. The metric-aware estimators turn vector quantities into the scalar
advantage that the clipped surrogate (eq. ePPO of the paper) multiplies:

- `paper_advantage`: Â_t = ρ̂(G_t) − ρ̂(V_φ(s_t))  (eq. adv);
- `chain_rule_advantage`: Â_t = ∇ρ̂(Ĵ) · A_t^GAE, the exact policy gradient of ρ̂(J(π)), with
  Ĵ and ∇ρ̂ from :mod:`metricwrap.reward.chain_rule`.
"""

from __future__ import annotations

import numpy as np
import torch

from ..reward.chain_rule import RhoHat, apply_rho, rho_gradient


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    bootstrap_values: torch.Tensor,
    next_value: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation, independently for each reward component.

    The rollout comes from envs that reset in the same step, so ``values[t + 1]`` belongs to the
    next episode wherever step t ended one. Terminations are not bootstrapped, timeouts are:

        V_next_t = bootstrap_values_t      if truncated_t  (V(final_obs), the true s_{t+1})
                   values_{t+1}            otherwise        (next_value for t = T − 1)
        δ_t      = r_t + γ · (1 − terminated_t) · V_next_t − V_t
        A_t      = δ_t + γ · λ · (1 − done_t) · A_{t+1},    done_t = terminated_t or truncated_t

    Args:
        rewards: ``(T, N, D)``.
        values: ``(T, N, D)`` critic outputs V(s_t).
        bootstrap_values: ``(T, N, D)`` V(final_obs_t) where truncated, anything elsewhere.
        next_value: ``(N, D)`` V of the observation after the last step.
        terminated: ``(T, N)`` bool.
        truncated: ``(T, N)`` bool.
        gamma: discount γ.
        lam: GAE λ.

    Returns:
        ``(advantages, returns)``, both ``(T, N, D)``; returns = advantages + values, the
        per-component λ-returns (the critic's regression targets).

    Example:
        >>> import torch
        >>> r = torch.tensor([[[1.0]], [[1.0]]])            # T=2, N=1, D=1
        >>> v = torch.zeros(2, 1, 1)
        >>> done = torch.tensor([[False], [True]])
        >>> adv, ret = gae(r, v, v, torch.zeros(1, 1), done, torch.zeros(2, 1, dtype=torch.bool),
        ...                gamma=0.5, lam=1.0)
        >>> adv.flatten().tolist()                           # 1 + 0.5·1, then 1 (terminated)
        [1.5, 1.0]
    """
    T, N, D = rewards.shape
    _check_shape("values", values, (T, N, D))
    _check_shape("bootstrap_values", bootstrap_values, (T, N, D))
    _check_shape("next_value", next_value, (N, D))
    _check_shape("terminated", terminated, (T, N))
    _check_shape("truncated", truncated, (T, N))
    term = terminated.unsqueeze(-1)
    trunc = truncated.unsqueeze(-1)
    following = torch.cat([values[1:], next_value.unsqueeze(0)], dim=0)
    v_next = torch.where(trunc, bootstrap_values, following)
    # δ_t = r_t + γ (1 − term_t) V_next_t − V_t, batched over the whole rollout.
    delta = rewards + gamma * (~term) * v_next - values
    # Only the recursion A_t = δ_t + γλ(1 − done_t) A_{t+1} is sequential; numpy costs about a
    # microsecond per small-array op where torch costs several.
    carry = (gamma * lam * ~(term | trunc)).to(rewards.dtype)
    delta_np = delta.detach().cpu().numpy()
    carry_np = carry.detach().cpu().numpy()
    adv_np = np.empty_like(delta_np)
    last = np.zeros((N, D), dtype=delta_np.dtype)
    for t in range(T - 1, -1, -1):
        last = delta_np[t] + carry_np[t] * last
        adv_np[t] = last
    advantages = torch.from_numpy(adv_np).to(rewards.device)
    return advantages, advantages + values


def paper_advantage(returns: torch.Tensor, values: torch.Tensor, rho_hat: RhoHat) -> torch.Tensor:
    """Â_t = ρ̂(G_t) − ρ̂(V_φ(s_t))  (eq. adv of the paper).

    The paper writes G_t as the discounted reward-to-go from t to the end H, averaged over the
    trajectories of the batch at equal t. Rollouts here are not aligned episodes, so G_t is read
    as the per-step vector λ-return from `gae` (with λ = 1 it is exactly the reward-to-go,
    bootstrapped by the critic where the rollout cuts an episode); ρ̂ is applied to each step's
    return, not to a cross-trajectory average.

    Args:
        returns: ``(T, N, D)`` vector returns G_t.
        values: ``(T, N, D)`` critic outputs V_φ(s_t).
        rho_hat: maps ``(..., D)`` to ``(...)``.

    Returns:
        ``(T, N)`` scalar advantages, without gradient.
    """
    _check_shape("values", values, returns.shape)
    with torch.no_grad():
        return apply_rho(rho_hat, returns) - apply_rho(rho_hat, values)


def chain_rule_advantage(
    advantages: torch.Tensor, j_hat: torch.Tensor, rho_hat: RhoHat
) -> torch.Tensor:
    """Â_t = ∇ρ̂(Ĵ) · A_t^GAE.

    ∇_θ ρ̂(J(π_θ)) = ∇ρ̂(J) · ∇_θ J, and each component of ∇_θ J is an ordinary policy gradient
    whose advantage is that component's GAE. Weighting the components by ∇ρ̂ at the current
    estimate Ĵ therefore gives the exact gradient of the metric (up to the estimation of Ĵ).

    Args:
        advantages: ``(T, N, D)`` per-component GAE.
        j_hat: ``(D,)`` estimate of the expected vector return J(π).
        rho_hat: maps ``(..., D)`` to ``(...)``; must be differentiable at Ĵ.

    Returns:
        ``(T, N)`` scalar advantages, without gradient.
    """
    D = advantages.shape[-1]
    _check_shape("j_hat", j_hat, (D,))
    weights = rho_gradient(rho_hat, j_hat)
    return advantages.detach() @ weights


def _check_shape(name: str, tensor: torch.Tensor, shape: tuple[int, ...] | torch.Size) -> None:
    if tuple(tensor.shape) != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}; got {tuple(tensor.shape)}")
