"""Reward diversity between the D' components of the learned returns (to be *maximised*).

``returns`` is ``(U, D')``: the learned return R_ψ(η) of U trajectories. Each distance sums
over pairs of components i < j (KL over ordered pairs, it is asymmetric):

- ``l2`` (the paper's):  mean_η (R_i(η) − R_j(η))²
- ``wasserstein``:       W1 between the empirical distributions of R_i and R_j over the
                         trajectories = mean |sort(R_i) − sort(R_j)|
- ``kl`` / ``js``:       each component's returns over the trajectories normalised into a
                         distribution p_i = softmax(R_i); KL(p_i ‖ p_j), JS(p_i, p_j)
"""

from __future__ import annotations

import torch


def _pairs(d: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(d) for j in range(i + 1, d)]


def diversity(returns: torch.Tensor, distance: str) -> torch.Tensor:
    """Σ over component pairs of the distance; 0 when D' = 1.

    Example:
        >>> r = torch.tensor([[0.0, 1.0], [0.0, 3.0]])
        >>> float(diversity(r, "l2"))   # mean of 1² and 3²
        5.0
    """
    d = returns.shape[-1]
    if d < 2:
        return returns.new_zeros(())
    if distance == "l2":
        return sum(((returns[:, i] - returns[:, j]) ** 2).mean() for i, j in _pairs(d))
    if distance == "wasserstein":
        s = torch.sort(returns, dim=0).values
        return sum((s[:, i] - s[:, j]).abs().mean() for i, j in _pairs(d))
    logp = torch.log_softmax(returns, dim=0)
    p = logp.exp()
    if distance == "kl":
        return sum((p[:, i] * (logp[:, i] - logp[:, j])).sum()
                   for i in range(d) for j in range(d) if i != j)
    if distance == "js":
        total = returns.new_zeros(())
        for i, j in _pairs(d):
            logm = torch.log(0.5 * (p[:, i] + p[:, j]))
            total = total + 0.5 * (p[:, i] * (logp[:, i] - logm)).sum() \
                + 0.5 * (p[:, j] * (logp[:, j] - logm)).sum()
        return total
    raise ValueError(f"unknown diversity distance {distance!r} (known: l2, wasserstein, kl, js)")
