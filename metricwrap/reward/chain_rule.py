"""The chain rule of the metric: Ĵ, w = ∇ρ̂(Ĵ) and the scalarised reward — the one place.

The objective is ρ̂(J(π)), J the D′-vector of expected learned returns. By the chain rule

    ∇_θ ρ̂(J(π_θ)) = ∇ρ̂(J) · ∇_θ J,

so with the weights w = ∇ρ̂(Ĵ) fixed at an estimate Ĵ, the scalar reward w · r_ψ(s, a) (or the
scalar advantage w · A^GAE) has the policy gradient of the metric to first order around Ĵ.
Every consumer estimates Ĵ from what it has, through this module:

- the built-in PPO, from its vector critic: Ĵ = mean V_φ(s_0) over the rollout's episode
  starts, or of the λ-returns there where ρ̂ is not defined at the critic's estimate
  (:func:`start_j_hat`);
- the rsl-rl backend, from the episodes its rollout finished: Ĵ = mean R_ψ(η)
  (:func:`returns_j_hat` over :func:`episode_returns`), or mean_t r_ψ / (1 − γ) when none
  finished (:func:`stationary_j_hat`);
- the wrappers, from the most recent trajectories of the replay buffer (the same
  :func:`returns_j_hat`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from ..data.replay import flat_batch

RhoHat = Callable[[torch.Tensor], torch.Tensor]
#: r(obs (R, obs_dim), encoded actions (R, act_dim)) -> (R, D′)
FlatReward = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def rho_gradient(rho_hat: RhoHat, point: torch.Tensor) -> torch.Tensor:
    """w = ∇ρ̂ at `point` ``(D,)``, detached, by autograd; raises if it is not finite.

    Example:
        >>> rho_gradient(lambda y: (y ** 2).sum(-1), torch.tensor([1.0, -2.0])).tolist()
        [2.0, -4.0]
    """
    x = point.detach().clone().requires_grad_(True)
    with torch.enable_grad():
        y = apply_rho(rho_hat, x)
        if y.ndim != 0:
            raise ValueError(
                f"rho_hat must map a (D,) vector to a scalar; got shape {tuple(y.shape)}"
            )
        (grad,) = torch.autograd.grad(y, x, allow_unused=True)
    if grad is None:
        grad = torch.zeros_like(x)
    if not torch.isfinite(grad).all():
        raise ValueError(
            f"the gradient of rho_hat at J_hat={point.tolist()} is {grad.tolist()}: not finite "
            "(is rho_hat defined there, e.g. log of a non-positive return? use "
            "reward.aggregator.family: polynomial)"
        )
    return grad.detach()


def defined_at(rho_hat: RhoHat, point: torch.Tensor) -> bool:
    """Whether ρ̂ has a finite value and gradient at `point` ``(D,)``.

    Example:
        >>> defined_at(lambda y: torch.log(y).sum(-1), torch.tensor([1.0, 0.0]))
        False
    """
    try:
        rho_gradient(rho_hat, point)  # raises where the gradient is not finite
    except ValueError:
        return False
    with torch.no_grad():
        return bool(torch.isfinite(apply_rho(rho_hat, point)).all())


def start_j_hat(
    rho_hat: RhoHat,
    values: torch.Tensor,
    returns: torch.Tensor,
    episode_start: torch.Tensor,
    empirical: Callable[[], torch.Tensor] | None = None,
) -> torch.Tensor:
    """The built-in PPO's Ĵ: the critic's (:func:`critic_j_hat`), or the mean λ-return at the
    episode starts where ρ̂ is not defined at the critic's (an untrained critic outputs ≈ 0,
    outside a log's domain), or, where it is defined at neither (λ-returns mix the critic's
    values in), the mean of ``empirical()`` there: the rollout's own discounted rewards to go,
    no value bootstrapped. ``values``, ``returns``: ``(T, N, D)``; ``episode_start``: ``(T, N)``.

    Example:
        >>> v, g = torch.zeros(2, 1, 1), torch.full((2, 1, 1), 3.0)
        >>> log, starts = lambda y: torch.log(y).sum(-1), torch.ones(2, 1, dtype=bool)
        >>> start_j_hat(log, v, g, starts).tolist()
        [3.0]
        >>> start_j_hat(log, v, -g, starts, lambda: torch.full((2, 1, 1), 0.5)).tolist()
        [0.5]
    """
    for estimate in (values, returns):
        j_hat = critic_j_hat(estimate, episode_start)
        if defined_at(rho_hat, j_hat):
            return j_hat
    return j_hat if empirical is None else critic_j_hat(empirical(), episode_start)


def critic_j_hat(values: torch.Tensor, episode_start: torch.Tensor) -> torch.Tensor:
    """Ĵ from a vector critic: the mean value over the rollout's episode-start states.

    V_φ(s_0) estimates the expected return from a start state, i.e. J(π). When the rollout holds
    no episode start (episodes longer than the rollout), the mean over all states stands in.

    Args:
        values: ``(T, N, D)``.
        episode_start: ``(T, N)`` bool, True where obs_t is an episode's first observation.

    Returns:
        ``(D,)``, without gradient.

    Example:
        >>> v = torch.tensor([[[1.0]], [[5.0]], [[3.0]]])          # T=3, N=1, D=1
        >>> critic_j_hat(v, torch.tensor([[True], [False], [True]])).tolist()
        [2.0]
    """
    T, N, D = values.shape
    if tuple(episode_start.shape) != (T, N):
        raise ValueError(
            f"episode_start must have shape {(T, N)}; got {tuple(episode_start.shape)}"
        )
    values = values.detach()
    if episode_start.any():
        return values[episode_start].mean(dim=0)
    return values.reshape(-1, D).mean(dim=0)


def episode_returns(
    reward: FlatReward,
    obs: Sequence[torch.Tensor],
    actions: Sequence[torch.Tensor],
    gamma: float,
    dim: int,
) -> torch.Tensor:
    """R(η) = Σ_t γ^t r(s_t, a_t) of U whole episodes in one batched pass: ``(U, D′)``.

    Args:
        reward: the flat reward function ``(R, obs_dim), (R, act_dim) -> (R, D′)``.
        obs, actions: per episode ``(T_u, obs_dim)`` and encoded ``(T_u, act_dim)`` tensors.

    Example:
        >>> ones = lambda o, a: torch.ones(len(o), 1)
        >>> episode_returns(ones, [torch.zeros(2, 1), torch.zeros(3, 1)],
        ...                 [torch.zeros(2, 1), torch.zeros(3, 1)], 0.5, 1).flatten().tolist()
        [1.5, 1.75]
    """
    if len(obs) == 0:
        return torch.zeros(0, dim)
    batch = flat_batch(list(obs), list(actions), gamma)
    with torch.no_grad():
        rows = reward(batch.obs, batch.action) * batch.discount[:, None]
    out = rows.new_zeros(len(obs), dim)
    return out.index_add_(0, batch.row_traj, rows)


def returns_j_hat(returns: torch.Tensor) -> torch.Tensor:
    """Ĵ = mean over episodes of R(η): ``(U, D′)`` → ``(D′,)``."""
    if returns.shape[0] == 0:
        raise ValueError("returns_j_hat needs at least one episode's return")
    return returns.mean(0)


def stationary_j_hat(reward_sum: np.ndarray, count: int, gamma: float) -> torch.Tensor:
    """Ĵ ≈ mean_t r_t / (1 − γ) when no episode was seen whole: ``(D′,)``.

    Example:
        >>> stationary_j_hat(np.array([2.0]), 4, 0.5).tolist()
        [1.0]
    """
    j = np.asarray(reward_sum, dtype=np.float64) / count / (1.0 - gamma)
    return torch.from_numpy(j).float()


def pinned(rho_hat: RhoHat, index: Sequence[int], values: torch.Tensor) -> RhoHat:
    """ρ̂ with the components ``index`` read at ``values`` ``(len(index),)`` whatever the point:

        ρ̂_pin(x) = ρ̂(x + m ⊙ (v − sg(x))),   ∇ρ̂_pin(x) = ∇ρ̂(x with x_i = v_i for i in index)

    (m the 0/1 mask of ``index``, sg no gradient), so w = ∇ρ̂_pin(Ĵ) is ∇ρ̂ at those
    components' known values and the backend's Ĵ for the rest. LR4GPM pins an exact component
    whose ν the agent's critic cannot estimate — a ``sum`` under γ < 1 — at its mean over the
    policy's latest episodes.

    Example:
        >>> budget = lambda y: y[..., 0] - torch.relu(y[..., 1] - 100)  # ret − max(burn − 100, 0)
        >>> rho_gradient(budget, torch.tensor([1.0, 60.0])).tolist()  # the critic's burn ≤ 100
        [1.0, 0.0]
        >>> at_nu = pinned(budget, [1], torch.tensor([600.0]))  # burn's ν: 600 steps
        >>> rho_gradient(at_nu, torch.tensor([1.0, 60.0])).tolist()
        [1.0, -1.0]
    """
    dim = None
    mask: torch.Tensor | None = None
    shift: torch.Tensor | None = None

    def rho(x: torch.Tensor) -> torch.Tensor:
        nonlocal dim, mask, shift
        if dim != x.shape[-1]:
            dim = x.shape[-1]
            mask = torch.zeros(dim, dtype=x.dtype)
            mask[list(index)] = 1.0
            shift = torch.zeros(dim, dtype=x.dtype)
            shift[list(index)] = values.to(x.dtype)
        return rho_hat(x + mask * (shift - x.detach()))

    return rho


def shifted(rho_hat: RhoHat, offsets: torch.Tensor) -> RhoHat:
    """ρ̂(x + c), ``offsets`` c ``(D,)``: for returns that are ν less a constant.

    Example:
        >>> shifted(lambda y: y.prod(-1), torch.tensor([1.0, 0.0]))(torch.tensor([2.0, 5.0]))
        tensor(15.)
    """
    return lambda x: rho_hat(x + offsets.to(x.dtype))


def apply_rho(rho_hat: RhoHat, x: torch.Tensor) -> torch.Tensor:
    """ρ̂(x) with its shape checked: ``(..., D)`` → ``(...)``."""
    y = rho_hat(x)
    if not isinstance(y, torch.Tensor) or y.shape != x.shape[:-1]:
        got = tuple(y.shape) if isinstance(y, torch.Tensor) else type(y).__name__
        raise ValueError(
            f"rho_hat must map shape (..., D)={tuple(x.shape)} to {tuple(x.shape[:-1])}; got {got}"
        )
    return y
