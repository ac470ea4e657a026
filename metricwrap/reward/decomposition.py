"""Randomized return decomposition (RRD; Ren et al., ICLR 2022), an option of the reward fit.

The paper's loss (:mod:`.learner`) sees a trajectory only through the mean of a set's learned
returns inside ρ̂; RRD adds a per-trajectory signal. For a trajectory η_u of T_u steps, draw a
sub-sequence I_u of K_u = min(K, T_u) distinct steps uniformly (K = ``reward.rrd.subsequence``)
and regress its target y_u on the scaled partial return

    R̂_ψ(η_u; I_u) = T_u/K_u · Σ_{t∈I_u} γ^t r_ψ(s_t, a_t)          (D′ components)

in the learned returns' convention R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t): E_I[R̂_ψ(η; I)] = R_ψ(η),
so the loss

    L_RRD = 1/(U·D′) Σ_u Σ_d ( (y_ud − R̂_ψ,d(η_u; I_u)) / s_d )²

is, in expectation over I, the return-decomposition regression plus the variance of the
estimate (R̂ is unbiased: E_I[(y − R̂)²] = (y − R_ψ(η))² + Var_I R̂), a regulariser against
per-step rewards that swing within a trajectory.

The targets are the trajectory's own ν (D′ = D: component d of r_ψ decomposes ν_d; beside k
exact components of ``reward.decompose: auto``, D′ = D − k and y is ν's learned components), or
its score as a set of one, ρ(ν(η)), for one scalar reward (D′ = 1 < D), in ν's own units for
either ρ̂ family (standardising them for the polynomial ρ̂, whose input starts in standardised
units, fitted worse on Hopper: docs/RESULTS.md, MuJoCo); s_d is the spread of y_d
over 𝔅 (floored like σ of the set scores) so that L_RRD is scale-free.

How it meets ρ̂: with ``reward.fit_loss: rrd`` the learner minimises

    L = L_sets + λ_RRD · L_RRD − λ_RD · div

L_sets (the paper's set-level fit through ρ̂) still fits ρ̂ and shapes r_ψ through it; L_RRD
pins each component of R_ψ to its ν component, trajectory by trajectory. An auxiliary term
rather than a replacement, because only L_sets fits ρ̂ (for ρ = identity the two agree at
the optimum, for a non-linear ρ ρ̂ must still learn it) and λ_RRD → 0 gives the paper's loss
back.
"""

from __future__ import annotations

import numpy as np
import torch

from ..metrics import Metric


def subsequence_mask(
    lengths: np.ndarray, size: int, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Draw I_u for every trajectory of a flat batch at once: each row gets a uniform key and a
    trajectory keeps the rows of its ``min(size, T_u)`` smallest keys (uniform without
    replacement).

    ``lengths (U,)`` are the T_u of a flat batch whose rows are grouped by trajectory in order
    (:func:`metricwrap.data.replay.flat_batch`). Returns ``mask (R,)`` (True for t ∈ I_u) and
    ``scale (U,)`` = T_u / K_u.

    Example:
        >>> mask, scale = subsequence_mask(np.array([4, 2]), 2, np.random.default_rng(0))
        >>> mask.reshape(-1).tolist().count(True), scale.tolist()
        (4, [2.0, 1.0])
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    row_traj = np.repeat(np.arange(len(lengths)), lengths)
    keys = rng.random(len(row_traj))
    order = np.lexsort((keys, row_traj))  # by trajectory, then by key
    starts = np.cumsum(lengths) - lengths
    rank = np.empty(len(row_traj), dtype=np.int64)
    rank[order] = np.arange(len(row_traj)) - starts[row_traj[order]]
    kept = np.minimum(lengths, size)
    mask = rank < kept[row_traj]
    return torch.from_numpy(mask), torch.from_numpy(lengths / kept).float()


def targets(metric: Metric, nus: np.ndarray, dim: int) -> np.ndarray:
    """y_u: ν(η_u) itself ``(U, D)`` where D′ = D, else ρ(ν(η_u)) ``(U, 1)`` for D′ = 1.

    Example:
        >>> from metricwrap.metrics import Metric
        >>> from metricwrap.spec import MetricSpec
        >>> m = Metric(MetricSpec(components={"a": "sum(reward)", "b": "length()"},
        ...                       aggregator="a - b"))
        >>> targets(m, np.array([[5.0, 2.0], [1.0, 3.0]]), 1).tolist()   # ρ(ν(η)), D' = 1
        [[3.0], [-2.0]]
    """
    if dim == nus.shape[1]:
        return nus
    if dim == 1:
        return metric.rho(nus)[:, None]
    raise ValueError(f"RRD needs D' = D ({nus.shape[1]}) or D' = 1, got D' = {dim}")


def spread(y: np.ndarray) -> np.ndarray:
    """s_d: the standard deviation of each target component over 𝔅, floored for constant data
    at 10⁻³·max(1, |mean|) as σ is (:func:`.learner.metric_spread`)."""
    mu, sd = y.mean(axis=0), y.std(axis=0)
    return np.maximum(sd, 1e-3 * np.maximum(1.0, np.abs(mu)))


def rrd_loss(
    discounted: torch.Tensor,
    row_traj: torch.Tensor,
    mask: torch.Tensor,
    scale: torch.Tensor,
    y: torch.Tensor,
    s: torch.Tensor,
) -> torch.Tensor:
    """L_RRD of a flat batch (module docstring).

    ``discounted (R, D′)`` = γ^t r_ψ(s_t, a_t) per row, ``row_traj (R,)``, ``mask (R,)``,
    ``scale (U,)``, targets ``y (U, D′)``, spreads ``s (D′,)``.

    Example (r = 1 everywhere, γ = 1, the whole of each trajectory drawn):
        >>> d = torch.ones(3, 1)
        >>> rrd_loss(d, torch.tensor([0, 0, 1]), torch.ones(3, dtype=torch.bool),
        ...          torch.ones(2), torch.tensor([[2.0], [3.0]]), torch.ones(1)).item()
        2.0
    """
    rows = discounted * mask[:, None].to(discounted.dtype)
    partial = rows.new_zeros(len(scale), discounted.shape[1]).index_add_(0, row_traj, rows)
    estimate = scale[:, None] * partial
    return (((y - estimate) / s) ** 2).mean()
