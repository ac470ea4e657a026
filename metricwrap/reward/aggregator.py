"""The approximate aggregator ρ̂_ξ: R^D' → R, fitted jointly with the reward network.

Both families output in the units of the true metric; ``scale`` (μ, σ of the true set scores
seen at the last fit) lets the polynomial work in standardised units:

- polynomial (the paper's choice):  ρ̂_ξ(y) = μ + σ · Σ_{|α| ≤ p} ξ_α · y^α
- known form:                       ρ̂_ξ(y) = ρ(a ⊙ y + b), a, b ∈ R^D learnable (D' = D)
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import torch
from torch import nn


class PolynomialRhoHat(nn.Module):
    """A learnable polynomial of total degree ≤ ``degree`` in ``dim`` inputs.

    Example:
        >>> p = PolynomialRhoHat(dim=2, degree=2)
        >>> len(p.monomials)   # y0, y1, y0², y0·y1, y1²
        5
        >>> p(torch.zeros(3, 2)).shape
        torch.Size([3])
    """

    def __init__(self, dim: int, degree: int = 2):
        super().__init__()
        self.monomials = [
            m
            for k in range(1, degree + 1)
            for m in itertools.combinations_with_replacement(range(dim), k)
        ]
        coef = torch.zeros(len(self.monomials))
        coef[:dim] = 1.0 / dim  # start as the mean of the components: increasing in each
        self.coef = nn.Parameter(coef)
        self.bias = nn.Parameter(torch.zeros(()))
        self.register_buffer("mu", torch.zeros(()))
        self.register_buffer("sigma", torch.ones(()))

    def features(self, y: torch.Tensor) -> torch.Tensor:
        cols = [torch.prod(y[..., list(m)], dim=-1) for m in self.monomials]
        return torch.stack(cols, dim=-1)

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        return self.mu + self.sigma * (self.features(y) @ self.coef + self.bias)


class KnownFormRhoHat(nn.Module):
    """The declared ρ applied to a learnable per-component affine map of the learned returns."""

    def __init__(self, rho: Callable[[torch.Tensor], torch.Tensor], dim: int):
        super().__init__()
        self.rho = rho
        self.a = nn.Parameter(torch.ones(dim))
        self.b = nn.Parameter(torch.zeros(dim))
        self.register_buffer("mu", torch.zeros(()))
        self.register_buffer("sigma", torch.ones(()))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        return self.rho((self.a * y + self.b).double()).to(y.dtype)


def set_scale(rho_hat: nn.Module, mu: float, sigma: float) -> None:
    """Move (μ, σ) to the current spread of the true scores without changing ρ̂ itself.

    For the polynomial, μ + σ·(ξ·φ(y) + b) = μ' + σ'·(ξ'·φ(y) + b') with ξ' = ξ·σ/σ' and
    b' = (μ + σ·b − μ')/σ': the fitted function survives the rescaling exactly.
    """
    sigma = max(sigma, 1e-6)
    with torch.no_grad():
        if isinstance(rho_hat, PolynomialRhoHat):
            old_mu, old_sigma = rho_hat.mu.item(), rho_hat.sigma.item()
            rho_hat.coef.mul_(old_sigma / sigma)
            rho_hat.bias.copy_((old_mu + old_sigma * rho_hat.bias - mu) / sigma)
        rho_hat.mu.fill_(mu)
        rho_hat.sigma.fill_(sigma)
