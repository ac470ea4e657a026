"""The reward network r_ψ(s, a) ∈ R^D' (an MLP) with its input normaliser."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


class RewardNet(nn.Module):
    """r_ψ(s, a): ``(..., obs_dim)``, ``(..., act_dim)`` → ``(..., D')``.

    Inputs are standardised with running statistics of the trajectories added to the replay
    buffer (``observe``); the last layer starts small so that learned returns start O(1).

    Example:
        >>> net = RewardNet(3, 2, dim=4, hidden_sizes=[16])
        >>> net(torch.zeros(5, 3), torch.zeros(5, 2)).shape
        torch.Size([5, 4])
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        dim: int,
        hidden_sizes: list[int],
        activation: str = "relu",
    ):
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim + act_dim
        for h in hidden_sizes:
            layers += [nn.Linear(width, h), _ACTIVATIONS[activation]()]
            width = h
        last = nn.Linear(width, dim)
        nn.init.uniform_(last.weight, -1e-2, 1e-2)
        nn.init.zeros_(last.bias)
        self.body = nn.Sequential(*layers, last)
        self.dim = dim
        self.register_buffer("in_mean", torch.zeros(obs_dim + act_dim))
        self.register_buffer("in_var", torch.ones(obs_dim + act_dim))
        self.register_buffer("in_count", torch.zeros(()))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action], dim=-1)
        x = ((x - self.in_mean) / torch.sqrt(self.in_var + 1e-8)).clamp(-10.0, 10.0)
        return self.body(x)

    @torch.no_grad()
    def observe(self, obs: torch.Tensor, action: torch.Tensor) -> None:
        """Fold a batch of rows into the input statistics (parallel Welford)."""
        x = torch.cat([obs, action.reshape(len(obs), -1)], dim=-1).double()
        n_b = x.shape[0]
        if n_b == 0:
            return
        mean_b, var_b = x.mean(0), x.var(0, unbiased=False)
        n = self.in_count.double()
        total = n + n_b
        delta = mean_b - self.in_mean.double()
        mean = self.in_mean.double() + delta * n_b / total
        m2 = self.in_var.double() * n + var_b * n_b + delta**2 * n * n_b / total
        self.in_mean.copy_(mean.float())
        self.in_var.copy_((m2 / total).float())
        self.in_count.fill_(float(total))

    def predict(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """numpy in, numpy out, no gradients."""
        with torch.no_grad():
            return self(
                torch.as_tensor(obs, dtype=torch.float32),
                torch.as_tensor(action, dtype=torch.float32),
            ).numpy()

    def copy(self) -> RewardNet:
        return copy.deepcopy(self)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """ψ⁻ ← τ·ψ + (1 − τ)·ψ⁻ (buffers copied)."""
    for t, s in zip(target.parameters(), source.parameters()):
        t.mul_(1.0 - tau).add_(s, alpha=tau)
    for t, s in zip(target.buffers(), source.buffers()):
        t.copy_(s)
