"""Exploration shaping where ρ is flat: the env's own reward drives the policy until the metric
moves, then fades (``reward.shaping``).

A metric that is the same on every episode seen so far — a success indicator, a threshold no
random episode reaches, a goal never found — gives the reward fit nothing to tell apart: r_ψ
learns a constant and the chain-rule advantage is noise. Where the random fill of 𝔅 shows ρ
flat, LR4GPM adds one component to the agent's reward vector, the shaping reward s_t (the env's
own reward by default; a per-step expression where the spec declares one), scaled so that an
episode's shaping return is of order one, and mixes it into ρ̂:

    ρ̂_s(x, x_s) = (1 − β_k) · ρ̂(x) / σ_ρ + β_k · x_s,    ∇ρ̂_s = ((1 − β_k) ∇ρ̂(Ĵ) / σ_ρ, β_k)

σ_ρ the spread (std) of ρ over 𝔅's episodes, each alone (1 where it is 0), so that both parts
are of the same order. The scalar advantage is the mix of the metric's chain-rule advantage and
the shaping reward's: at β = 1 the policy learns from the shaping reward alone, as PPO on the
env's reward would, and at β = 0 from the metric alone (a positive factor on ρ̂ changes
nothing where advantages are normalised). β fades as the metric moves: after each outer
iteration

    β_k = min(β_{k−1}, 1 − q_k),   q_k = the share of 𝔅's episodes whose ρ is above the fill's

— 1 while no episode has done better than the random ones, 0 once every episode 𝔅 holds has,
and never rising again (a policy that succeeds on every episode makes ρ flat again, at its
best). A rare success leaves most of the shaping in place, so the policy keeps finding them
until r_ψ has enough of them to carry the metric. Where ρ is not flat on the fill, nothing
changes: the agent's reward is ν's components alone.

Example:
    >>> import numpy as np
    >>> flat_rho(np.array([0.0, 0.0, 0.0])), flat_rho(np.array([0.0, 1.0]))
    (True, False)
    >>> s = Shaping(StepExpr("reward"))
    >>> s.on, s.ref = True, 0.0
    >>> s.observe(np.array([0.0, 0.0, 0.0, 1.0]), steps=40), s.beta, s.moved_at
    (0.75, 0.75, 40)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..expr import StepExpr
from .chain_rule import RhoHat
from .source import EngineeredReward, RewardSource

if TYPE_CHECKING:
    from ..agents.rollout import Rollout
    from ..data.runner import StepResult
    from ..metrics import Metric


def flat_rho(per_episode: np.ndarray) -> bool:
    """Whether ρ takes one value on every episode (ρ of each episode's ν alone), at least two
    episodes, every value finite."""
    v = np.asarray(per_episode, dtype=np.float64)
    return len(v) > 1 and bool(np.isfinite(v).all()) and float(np.ptp(v)) == 0.0


def shaping_expr(setting: str) -> str | None:
    """The per-step expression ``reward.shaping`` names: ``auto`` is the env's own reward (a
    vector reward's sum), ``none`` none."""
    return {"auto": "reward", "none": None}.get(setting, setting)


class Shaping:
    """The shaping term of one run: whether it is on, its scale, and β over the run.

    Args:
        expr: the compiled shaping reward s_t (a per-step expression, ``reward`` for the env's).
    """

    def __init__(self, expr: StepExpr):
        self.source = EngineeredReward(expr, "reward.shaping")
        self.on = False  # decided on the random fill (:meth:`decide`)
        self.ref: float | None = None  # ρ's one value on the fill
        self.scale: float | None = None  # s_t's multiplier, fixed on the first rollout
        self.beta = 1.0  # the shaping weight β
        self.spread = 1.0  # σ_ρ: the std of ρ over 𝔅's episodes (1 where it is 0)
        self.moved_at: int | None = None  # env steps when an episode's ρ first beat ref

    @property
    def info_keys(self) -> frozenset[str]:
        return self.source.info_keys

    def decide(self, metric: Metric, nus: np.ndarray) -> bool:
        """On where ρ is flat on the fill's episodes ``nus`` ``(n, D)``; returns ``on``."""
        per_episode = metric.rho(np.asarray(nus, dtype=np.float64))
        self.on = flat_rho(per_episode)
        self.ref = float(per_episode[0]) if self.on else None
        return self.on

    def observe(self, per_episode: np.ndarray, steps: int) -> float:
        """β after an iteration, from ρ of each episode 𝔅 holds (alone), at ``steps`` env
        steps: ``min(β, 1 − q)``, q the share above the fill's value; returns β."""
        if not self.on or not len(per_episode):
            return self.weight()
        v = np.asarray(per_episode, dtype=np.float64)
        share = float(np.mean(v > self.ref))
        finite = v[np.isfinite(v)]
        sigma = float(finite.std()) if len(finite) > 1 else 0.0
        self.spread = sigma if sigma > 0 else 1.0
        if share > 0 and self.moved_at is None:
            self.moved_at = int(steps)
        self.beta = min(self.beta, 1.0 - share)
        return self.beta

    def weight(self) -> float:
        """β now: 0 where shaping is off."""
        return self.beta if self.on else 0.0

    def fix_scale(self, values: np.ndarray, horizon: float) -> None:
        """s_t's multiplier from the first rollout's shaping rewards ``values``: one over their
        typical size (the larger of |mean| and std) times the horizon ``horizon`` (the shorter of
        the mean episode length and 1/(1 − γ)), so that a shaping return is of order one; 1
        where every value is 0."""
        v = np.asarray(values, dtype=np.float64)
        size = max(abs(float(v.mean())), float(v.std())) * max(1.0, horizon)
        self.scale = 1.0 / size if size > 0 else 1.0

    def reward(self, inner: RewardSource, horizon: float) -> ShapedReward:
        return ShapedReward(inner, self, horizon)

    def rho(self, rho_hat: RhoHat) -> RhoHat:
        """ρ̂_s(x) = (1 − β) · ρ̂(x[..., :−1]) / σ_ρ + β · x[..., −1], β and σ_ρ as they are."""
        beta, spread = self.weight(), self.spread

        def shaped(x: torch.Tensor) -> torch.Tensor:
            return (1.0 - beta) / spread * rho_hat(x[..., :-1]) + beta * x[..., -1]

        return shaped

    def state_dict(self) -> dict[str, Any]:
        return {
            "on": self.on,
            "ref": self.ref,
            "scale": self.scale,
            "beta": self.beta,
            "spread": self.spread,
            "moved_at": self.moved_at,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.on, self.ref, self.scale = bool(state["on"]), state["ref"], state["scale"]
        self.beta, self.moved_at = float(state["beta"]), state["moved_at"]
        self.spread = float(state["spread"])


class ShapedReward:
    """``inner``'s rewards with the scaled shaping reward as one more, last, component."""

    flat = None  # the shaping term reads the step's fields, not only (s, a)

    def __init__(self, inner: RewardSource, shaping: Shaping, horizon: float):
        self.inner, self.shaping, self.horizon = inner, shaping, horizon
        self.dim = inner.dim + 1
        self.info_keys = inner.info_keys | shaping.info_keys
        self.gamma = getattr(inner, "gamma", None)

    def _scaled(self, values: np.ndarray) -> np.ndarray:
        if self.shaping.scale is None:
            self.shaping.fix_scale(values, self.horizon)
        return (values * self.shaping.scale).astype(np.float32)

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        own = self.shaping.source.rollout(rollout).numpy()
        extra = torch.from_numpy(self._scaled(own))
        return torch.cat([self.inner.rollout(rollout).float(), extra], dim=-1)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        extra = self._scaled(self.shaping.source.step(obs, actions, result))
        inner = np.asarray(self.inner.step(obs, actions, result), dtype=np.float32)
        return np.concatenate([inner, extra], axis=-1)
