"""Reward learning: fit r_ψ and ρ̂_ξ to the true metric on sets of replayed trajectories.

Per gradient step (``reward.updates`` = H of them per outer iteration):

1. **Optimistic sampling**: draw n_B + K sets of n_η trajectories from 𝔅, score each by the
   true metric ρ(mean_{η∈B} ν(η)), keep the best n_B.
2. **Loss** over the kept sets 𝔹:

       L(ψ, ξ) = 1/n_B Σ_{B∈𝔹} ( ρ(mean_B ν(η)) − ρ̂_ξ(mean_B R_ψ(η)) )² / σ²  −  λ_RD · div(R_ψ)

   with R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t), σ the spread of the true set scores (a constant that
   makes the loss scale-free), and div the diversity of the D' components (maximised, hence
   the minus sign). With ``reward.fit_loss: rrd`` the loss gains λ_RRD · L_RRD, randomized
   return decomposition of each trajectory of the batch (:mod:`.decomposition`).

Before the gradient steps, the fit's **held-out error** is measured on the episodes that
entered 𝔅 since the last fit (no gradient step has seen them yet): n_B random sets drawn among
them, scored as the fit term, 1/n_B Σ_B ((ρ(mean_B ν) − ρ̂(mean_B R_ψ)) / σ)². Well above
``reward/fit``, the reward does not generalise to the policy's new trajectories: the fit is the
bottleneck. The sets come from a generator of their own, seeded by 𝔅's count of additions,
so measuring leaves training unchanged.

With exact components (``reward.decompose: auto``, :mod:`.exact`) r_ψ has the D − k learned
outputs and ρ̂ reads [ν_exact ; R_ψ] in ν's order: the exact components' ν beside R_ψ.

Then the target network is soft-updated, ψ⁻ ← τ·ψ + (1 − τ)·ψ⁻, and the agent is trained on
r = mix·r_ψ + (1 − mix)·r_ψ⁻.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..data.replay import TrajectoryBuffer, choose_sets
from ..errors import RunError
from ..metrics import Metric
from ..spec import RewardSpec
from . import decomposition
from .aggregator import KnownFormRhoHat, PolynomialRhoHat, set_scale
from .diversity import diversity
from .network import NumpyReward, RewardNet, soft_update

if TYPE_CHECKING:
    from .exact import ExactTerms


@dataclass
class FitStats:
    loss: float
    fit: float
    diversity: float
    kept_score: float  # mean true score of the kept sets
    all_score: float  # mean true score of all drawn sets (kept ≥ all: optimism)
    heldout: float  # the fit term on sets of episodes no gradient step has seen (NaN: none)
    rrd: float | None = None  # L_RRD, with reward.fit_loss: rrd
    flat: float | None = None  # 1 where ρ is the same on every set of 𝔅 (nothing to fit)
    outside: float | None = None  # known form: share of the drawn sets outside ρ's domain

    def as_dict(self) -> dict[str, float]:
        return {f"reward/{k}": v for k, v in self.__dict__.items() if v is not None}


def optimistic_sets(
    buffer: TrajectoryBuffer, metric: Metric, rng: np.random.Generator, keep: int, extra: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw ``keep + extra`` sets, keep the ``keep`` best by the true metric.

    Returns the kept sets ``(keep, n_η)``, their true scores ``(keep,)`` and the scores of all
    drawn sets ``(keep + extra,)``.
    """
    sets = buffer.sample_sets(rng, keep + extra, metric.set_size)
    scores = metric.rho(buffer.nus[sets].mean(axis=1))
    order = np.argsort(-scores, kind="stable")[:keep]
    return sets[order], scores[order], scores


class RewardLearner:
    """r_ψ, its target ψ⁻, ρ̂_ξ and their optimiser."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        metric: Metric,
        spec: RewardSpec,
        gamma: float,
        dim: int | None = None,
        seed: int = 0,
        exact: ExactTerms | None = None,
    ):
        self.metric, self.spec, self.gamma = metric, spec, gamma
        self.dim = dim or spec.dim or metric.dim
        # reward.decompose: auto — ρ̂ sees the exact components' ν beside the learned returns
        self.exact = exact
        rho_dim = self.dim + (exact.dim if exact is not None else 0)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.net = RewardNet(obs_dim, act_dim, self.dim, spec.hidden_sizes, spec.activation)
        self.target = self.net.copy()
        if spec.aggregator.family == "polynomial":
            self.rho_hat: torch.nn.Module = PolynomialRhoHat(rho_dim, spec.aggregator.degree)
        else:
            self.rho_hat = KnownFormRhoHat(metric.rho_torch, rho_dim)
        params = list(self.net.parameters()) + list(self.rho_hat.parameters())
        self.optimizer = torch.optim.Adam(params, lr=spec.learning_rate)
        self._numpy: NumpyReward | None = None  # numpy copy of `rewards`, made on demand
        self.fitted_added = 0  # 𝔅's count of additions at the last fit
        # RRD's targets: each learned output decomposes its own ν component (D′ = D, or the
        # D − k learned ones beside k exact components), or one scalar reward ρ(ν) (D′ = 1)
        rrd_dims = (1, metric.dim) if exact is None else (exact.learned_dim,)
        if spec.fit_loss == "rrd" and self.dim not in rrd_dims:  # the loader says so
            raise ValueError(f"RRD needs D' in {rrd_dims}, got D' = {self.dim}")

    def observe(self, obs: torch.Tensor, action: torch.Tensor) -> None:
        self.net.observe(obs, action)
        self._numpy = None

    def numpy_rewards(self) -> NumpyReward:
        """`rewards` as a numpy function ``(B, obs_dim), (B, act_dim) -> (B, D')`` from weights
        copied once per change (fit, observe, load): the per-step path."""
        if self._numpy is None:
            if self.spec.use_target:
                mix = self.spec.target_mix
                self._numpy = NumpyReward([self.net, self.target], [mix, 1.0 - mix])
            else:
                self._numpy = NumpyReward([self.net], [1.0])
        return self._numpy

    def learned_returns(self, batch, net: RewardNet | None = None) -> torch.Tensor:
        """R_ψ(η) of every trajectory in a flat batch: ``(U, D')``."""
        return self._returns(self._discounted(batch, net), batch)

    def _discounted(self, batch, net: RewardNet | None = None) -> torch.Tensor:
        """γ^t r_ψ(s_t, a_t) of every row of a flat batch: ``(R, D')``."""
        return (net or self.net)(batch.obs, batch.action) * batch.discount[:, None]

    def fit_returns(self, batch) -> tuple[torch.Tensor, torch.Tensor]:
        """The rows γ^t r_ψ a gradient step reads and the learned returns ``(U, D')`` the loss
        takes: the batch's own, or, where it carries ``sampled`` rows, R_ψ valued on every row
        with its gradient through the sampled ones (:class:`~metricwrap.data.replay.SampledRows`):

            R = R_ψ(every row, no gradient) + (R̂_ψ − sg(R̂_ψ))
        """
        if batch.sampled is None:
            rows = self._discounted(batch)
            return rows, self._returns(rows, batch)
        with torch.no_grad():
            every = self._returns(self._discounted(batch), batch)
        rows = self._discounted(batch.sampled)
        sampled = self._returns(rows, batch.sampled)
        return rows, every + (sampled - sampled.detach())

    def _returns(self, rows: torch.Tensor, batch) -> torch.Tensor:
        out = rows.new_zeros(int(batch.row_traj.max()) + 1, self.dim)
        return out.index_add_(0, batch.row_traj, rows)

    @torch.no_grad()
    def set_error(self, buffer: TrajectoryBuffer, sets: np.ndarray, sigma: float) -> float:
        """The fit term on given sets ``(S, n_η)`` of 𝔅's positions, no gradients:
        1/S Σ_B ((ρ(mean_B ν) − ρ̂(mean_B R_ψ)) / σ)²; with the known form over the sets
        inside ρ's domain only, as in the fit (NaN if none is)."""
        scores = self.metric.rho(buffer.nus[sets].mean(axis=1))
        batch = buffer.gather(sets, self.gamma)
        y = self.learned_returns(batch)[batch.sets].mean(dim=1)
        pred = self.rho_hat(self._rho_input(y, batch))
        # a copy: ρ may return a read-only view, which torch warns about
        target = torch.as_tensor(np.array(scores), dtype=pred.dtype)
        if isinstance(self.rho_hat, KnownFormRhoHat):  # the sets inside ρ's domain (fit)
            inside = torch.isfinite(pred)
            pred, target = pred[inside], target[inside]
        return float((((target - pred) / sigma) ** 2).mean())

    def _rho_input(self, y: torch.Tensor, batch) -> torch.Tensor:
        """What ρ̂ reads for sets whose mean learned returns are ``y``: y itself, or with exact
        components [ν_exact ; R_ψ] in ν's order."""
        if self.exact is None:
            return y
        return self.exact.merge(self.exact.set_values(batch.nu).to(y.dtype), y)

    def heldout_error(self, buffer: TrajectoryBuffer, num_sets: int, sigma: float) -> float:
        """:meth:`set_error` on ``num_sets`` random sets of the episodes added to 𝔅 since the
        last fit (NaN if none), drawn with a generator seeded by ``buffer.added``."""
        new = min(buffer.added - self.fitted_added, len(buffer))
        if new <= 0:
            return float("nan")
        pos = (buffer.added - 1 - np.arange(new)) % buffer.capacity
        rng = np.random.default_rng(buffer.added)
        size = self.metric.set_size
        if new >= size:
            picks = choose_sets(rng, new, size, num_sets)
        else:
            picks = rng.integers(0, new, size=(num_sets, size))
        return self.set_error(buffer, pos[picks], sigma)

    def fit(
        self,
        buffer: TrajectoryBuffer,
        rng: np.random.Generator,
        batch_sets: int,
        extra_sets: int,
        updates: int | None = None,
    ) -> FitStats:
        """H gradient steps on the reward loss (``updates`` of them where given, else
        ``reward.updates``); then soft-update the target."""
        known = isinstance(self.rho_hat, KnownFormRhoHat)
        if self.fitted_added == 0 and known:
            self._anchor_known_form(buffer)
        spread = metric_spread(buffer, self.metric, rng)
        set_scale(self.rho_hat, *spread)
        sigma = spread[1]
        # at σ's floor the true scores do not vary: an error against them means nothing
        flat = sigma <= SIGMA_FLOOR * max(1.0, abs(spread[0]))
        heldout = math.nan if flat else self.heldout_error(buffer, batch_sets, sigma)
        self.fitted_added = buffer.added
        rrd = self.spec.fit_loss == "rrd"
        if rrd:  # the targets y of every trajectory of 𝔅 and their spreads s (decomposition)
            nus = buffer.nus if self.exact is None else buffer.nus[:, self.exact.learned]
            y_all = decomposition.targets(self.metric, nus, self.dim)
            s = torch.as_tensor(decomposition.spread(y_all), dtype=torch.float32)
        stats = []
        for _ in range(self.spec.updates if updates is None else updates):
            sets, scores, all_scores = optimistic_sets(
                buffer, self.metric, rng, batch_sets, extra_sets
            )
            batch = buffer.gather(sets, self.gamma)
            rows, returns = self.fit_returns(batch)
            x = self._rho_input(returns[batch.sets].mean(dim=1), batch)
            pred = self.rho_hat(x)
            target = torch.as_tensor(scores, dtype=pred.dtype)
            if known:
                pred, target, outside = self._inside_domain(x, pred, target)
            fit = (((target - pred) / sigma) ** 2).mean()
            div = diversity(returns, self.spec.diversity.distance)
            loss = fit - self.spec.diversity.weight * div
            if rrd:  # L += λ_RRD · L_RRD over the U trajectories of the batch
                unique = np.unique(sets)
                lengths = np.array([len(buffer.obs[i]) for i in unique])
                mask, scale = decomposition.subsequence_mask(
                    lengths, self.spec.rrd.subsequence, rng
                )
                y = torch.as_tensor(y_all[unique], dtype=torch.float32)
                rrd_term = decomposition.rrd_loss(rows, batch.row_traj, mask, scale, y, s)
                loss = loss + self.spec.rrd.weight * rrd_term
            if not torch.isfinite(loss):
                raise RunError(
                    f"the reward network diverged (reward loss {loss.item()}); "
                    "lower reward.learning_rate or reward.diversity.weight"
                )
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            stats.append(
                (loss.item(), fit.item(), div.item(), scores.mean(), all_scores.mean())
                + ((rrd_term.item(),) if rrd else ())
                + ((outside,) if known else ())
            )
        if self.spec.use_target:
            soft_update(self.target, self.net, self.spec.target_rate)
        else:
            self.target.load_state_dict(self.net.state_dict())
        self._numpy = None
        means = np.mean(np.array(stats), axis=0).tolist()
        return FitStats(
            *means[:5],
            heldout=heldout,
            rrd=means[5] if rrd else None,
            flat=1.0 if flat else None,
            outside=means[-1] if known else None,
        )

    def _inside_domain(
        self, x: torch.Tensor, pred: torch.Tensor, target: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, float]:
        """The known form's fit on the sets where ρ̂ = ρ(a ⊙ y + b) is finite, and the share
        of sets left out. A learned return can leave ρ's domain on some sets (a log of a
        return ≤ 0): those sets give no fit term, and ρ̂ is evaluated again on the others only,
        so that no NaN reaches the gradient (0 · NaN is NaN: a mask on ``pred`` would not do).
        The RRD and diversity terms still see every trajectory. No set inside: a RunError."""
        inside = torch.isfinite(pred)
        if bool(inside.all()):
            return pred, target, 0.0
        if not bool(inside.any()):
            raise RunError(
                "reward.aggregator: the known form ρ(a ⊙ y + b) left ρ's domain on every set "
                "of the batch (ρ̂ is not finite, e.g. a log of a learned return ≤ 0); use "
                "reward.aggregator.family: polynomial, or lower reward.learning_rate"
            )
        return self.rho_hat(x[inside]), target[inside], 1.0 - float(inside.float().mean())

    @torch.no_grad()
    def _anchor_known_form(self, buffer: TrajectoryBuffer) -> None:
        """Start ρ̂ = ρ(a ⊙ y + b) inside ρ's domain. Its identity start (a = 1, b = 0) reads
        the untrained R_ψ as ν; where ρ is not finite at their mean over 𝔅 (a log of a return
        ≤ 0), the learned components' b is set to

            b = mean_𝔅 ν − mean_𝔅 R_ψ,

        so that ρ̂ reads ν's mean at the start, where ρ is finite (the set scores are). Once,
        before the first fit; where ρ is finite at the identity nothing changes."""
        every = np.arange(len(buffer))[None, :]
        batch = buffer.gather(every, self.gamma)
        y = self.learned_returns(batch)[batch.sets].mean(dim=1)
        if torch.isfinite(self.rho_hat(self._rho_input(y, batch))).all():
            return
        learned = list(range(self.dim)) if self.exact is None else self.exact.learned
        nu = torch.as_tensor(buffer.nus[every[0]].mean(axis=0)[learned], dtype=y.dtype)
        self.rho_hat.b[learned] = nu - self.rho_hat.a[learned] * y[0]

    @torch.no_grad()
    def rewards(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The agent's rewards for a whole rollout in one pass: ``(T, N, D')``."""
        r = self.net(obs, action)
        if self.spec.use_target:
            mix = self.spec.target_mix
            r = mix * r + (1.0 - mix) * self.target(obs, action)
        if not torch.isfinite(r).all():
            raise RunError("the reward network produced non-finite rewards")
        return r

    def rho_hat_fn(self):
        """ρ̂ as a frozen differentiable function of ``(..., D')`` for the agent's advantages."""
        module = self.rho_hat

        def rho_hat(y: torch.Tensor) -> torch.Tensor:
            return module(y)

        return rho_hat

    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "rho_hat": self.rho_hat.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "fitted_added": self.fitted_added,
        }

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.target.load_state_dict(state["target"])
        self.rho_hat.load_state_dict(state["rho_hat"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.fitted_added = int(state.get("fitted_added", 0))
        self._numpy = None


def metric_spread(
    buffer: TrajectoryBuffer, metric: Metric, rng: np.random.Generator, num_sets: int = 256
) -> tuple[float, float]:
    """(μ, σ) of the true score over random sets of the buffer (σ floored for constant data)."""
    sets = buffer.sample_sets(rng, num_sets, metric.set_size)
    scores = metric.rho(buffer.nus[sets].mean(axis=1))
    mu, sigma = float(scores.mean()), float(scores.std())
    return mu, max(sigma, SIGMA_FLOOR * max(1.0, abs(mu)))


#: σ of the set scores never falls below this share of max(1, |μ|)
SIGMA_FLOOR = 1e-3
