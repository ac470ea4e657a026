"""One SAC gradient step on tensors: the vector critics' targets, the three losses, Polyak.

Shapes: B transitions, D reward components, twins j = 1, 2. Q_j(s, a) ∈ R^D has one head per
reward component; the actor maximises the chain-rule scalarisation w · Q with w = ∇ρ̂(Ĵ)
(:mod:`metricwrap.reward.chain_rule`), so its gradient is that of ρ̂(J(π)) at J = Ĵ, to first
order, plus the entropy bonus.

    y_d      = r_d + γ (1 − term) (min_j Q'_{j,d}(s', a') − α log π(a' | s')),  a' ~ π(· | s')
    L_Q      = Σ_j Σ_d mean_B (Q_{j,d}(s, a) − y_d)²
    L_π      = mean_B (α log π(ã | s) − w · min_j Q_j(s, ã)),                    ã ~ π(· | s)
    L_α      = −mean_B log α · (log π(ã | s) + H̄)                    (H̄: the target entropy)
    θ'      ← θ' + τ (θ − θ')

The min over the twins is taken per component; every component's target carries the entropy
term, so with D = 1 and w = 1 this is SAC exactly (Haarnoja et al. 2018).
A truncated transition (a time limit) bootstraps like any other: only ``terminated`` ends it.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


def critic_targets(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
    next_logp: torch.Tensor,
    alpha: float | torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """y ``(B, D)`` from rewards ``(B, D)``, ``terminated`` ``(B,)``, the target critics at
    (s', a') ``(2, B, D)`` and log π(a' | s') ``(B,)``.

    Example:
        >>> r = torch.tensor([[1.0, 0.0]]); term = torch.tensor([False])
        >>> q = torch.tensor([[[4.0, 2.0]], [[3.0, 5.0]]])       # twins disagree per component
        >>> critic_targets(r, term, q, torch.tensor([-1.0]), 0.5, 0.5).tolist()
        [[2.75, 1.25]]
    """
    soft = next_q.amin(dim=0) - alpha * next_logp[:, None]  # min_j Q'_j − α log π, (B, D)
    return reward + gamma * (~terminated).to(reward.dtype)[:, None] * soft


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Σ_j Σ_d mean_B (Q_{j,d} − y_d)² for Q ``(2, B, D)``, y ``(B, D)``."""
    return (q - target).square().mean(dim=1).sum()


def actor_loss(
    q: torch.Tensor, logp: torch.Tensor, weights: torch.Tensor, alpha: float | torch.Tensor
) -> torch.Tensor:
    """mean_B (α log π − w · min_j Q_j) for Q at (s, ã) ``(2, B, D)``, log π ``(B,)`` and the
    chain-rule weights w ``(D,)``.

    Example:
        >>> q = torch.tensor([[[1.0, 4.0]], [[2.0, 3.0]]])
        >>> float(actor_loss(q, torch.tensor([0.5]), torch.tensor([2.0, -1.0]), 0.25))
        1.125
    """
    return (alpha * logp - q.amin(dim=0) @ weights).mean()


def alpha_loss(log_alpha: torch.Tensor, logp: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """−mean_B log α · (log π + H̄): α grows while the entropy −log π is below H̄."""
    return -(log_alpha * (logp.detach() + target_entropy)).mean()


@torch.no_grad()
def soft_update(target: Iterable[torch.Tensor], source: Iterable[torch.Tensor], tau: float) -> None:
    """θ' ← θ' + τ (θ − θ'), in place."""
    for t, s in zip(target, source):
        t.lerp_(s, tau)
