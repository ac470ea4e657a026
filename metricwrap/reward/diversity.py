"""Reward diversity between the D' components of the learned returns (to be *maximised*).

``returns`` is ``(U, D')``: the learned return R_ψ(η) of U trajectories. Each distance sums
over pairs of components i < j (KL over ordered pairs, it is asymmetric). Every distance is
scale-free: the paper maximises the raw squared distance λ_RD·Σ‖R_i − R_j‖², which is unbounded
— maximising it lets the components grow without limit while ρ̂ compensates (we saw the fit
loss explode on the driving task) — so each is divided by the components' own scale:

- ``l2`` (the paper's choice):  mean_η (R_i − R_j)² / (mean_η R_i² + mean_η R_j²)   ∈ [0, 2]
- ``wasserstein``:  W1 between the empirical distributions of R_i and R_j over the
                    trajectories, mean |sort(R_i) − sort(R_j)|, over mean |R_i| + mean |R_j|
- ``kl`` / ``js``:  each component's standardised returns z_i = R_i / std(R_i) turned into a
                    distribution over the trajectories, p_i = softmax(z_i); KL(p_i ‖ p_j),
                    JS(p_i, p_j)
"""

from __future__ import annotations

import torch

EPS = 1e-8


def _pairs(d: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(d) for j in range(i + 1, d)]


def diversity(returns: torch.Tensor, distance: str) -> torch.Tensor:
    """Σ over component pairs of the distance; 0 when D' = 1.

    Example:
        >>> r = torch.tensor([[0.0, 1.0], [0.0, 3.0]])
        >>> round(float(diversity(r, "l2")), 6)   # mean (R0 − R1)² = 5 over 0 + 5
        1.0
    """
    d = returns.shape[-1]
    if d < 2:
        return returns.new_zeros(())
    if distance == "l2":
        sq = (returns**2).mean(0)
        return sum(
            ((returns[:, i] - returns[:, j]) ** 2).mean() / (sq[i] + sq[j] + EPS)
            for i, j in _pairs(d)
        )
    if distance == "wasserstein":
        s = torch.sort(returns, dim=0).values
        mag = returns.abs().mean(0)
        return sum((s[:, i] - s[:, j]).abs().mean() / (mag[i] + mag[j] + EPS) for i, j in _pairs(d))
    z = returns / (returns.std(0, correction=0) + EPS)
    logp = torch.log_softmax(z, dim=0)
    p = logp.exp()
    if distance == "kl":
        return sum(
            (p[:, i] * (logp[:, i] - logp[:, j])).sum()
            for i in range(d)
            for j in range(d)
            if i != j
        )
    if distance == "js":
        total = returns.new_zeros(())
        for i, j in _pairs(d):
            logm = torch.log(0.5 * (p[:, i] + p[:, j]))
            total = (
                total
                + 0.5 * (p[:, i] * (logp[:, i] - logm)).sum()
                + 0.5 * (p[:, j] * (logp[:, j] - logm)).sum()
            )
        return total
    raise ValueError(f"unknown diversity distance {distance!r} (known: l2, wasserstein, kl, js)")
