"""What every method shares: the context the trainer lends it, what an iteration returns, the
defaults of a method, the divergence check.

A method instance is built on a :class:`Context` — the runners, the step counter, the seed,
the reward side of the plan — never on the trainer. Its ``iterate(agent, iteration)`` returns
an :class:`Outcome`: the policy to keep (the same agent, or a candidate that won the optimistic
update) and its diagnostics for metrics.csv. The trainer owns the loop, the agent and the
checkpoint; the method owns its own state (LR4GPM's reward loop and 𝔅).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import torch

from ..errors import RunError

if TYPE_CHECKING:
    from ..agents.protocol import AgentBackend, Backend
    from ..data.runner import EnvRunner, StepCounter
    from ..expr import StepExpr
    from ..metrics import Metric
    from ..plan import RewardPlan
    from ..spec import Spec


@dataclass(frozen=True)
class Context:
    """What the trainer lends a method for a run."""

    spec: Spec  # its outer and train sections
    reward: RewardPlan  # the reward side of the plan (metric, D′, γ, exact terms)
    engineered: StepExpr | None  # train.engineered_reward, compiled
    runner: EnvRunner  # training and candidate rollouts
    eval_runner: EnvRunner  # selection episodes and the random fill
    counter: StepCounter  # every env step, by phase
    seed: int

    @property
    def metric(self) -> Metric:
        return self.reward.metric

    @property
    def steps_left(self) -> int:
        """Env steps the method may still use: ``train.total_steps`` minus those it used."""
        return self.spec.train.total_steps - self.counter.method


@dataclass
class Outcome:
    """What one outer iteration changed: the policy kept, and its row for metrics.csv."""

    agent: AgentBackend
    stats: dict[str, float]


class MethodBase:
    """Defaults for a method: no capability requirements, nothing to do at the start, no
    state of its own."""

    name: ClassVar[str]
    two_timescale: ClassVar[bool] = False
    exact_rewards: ClassVar[bool] = False

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx

    @classmethod
    def overrides(cls, spec: Spec, backend: Backend) -> dict[str, Any]:
        return {}

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        return None

    @classmethod
    def budget(
        cls, spec: Spec, rollout: int, episode_length: float, learns: bool
    ) -> tuple[int, dict, list[str]]:
        return 0, {"train": rollout}, []  # one rollout per iteration

    def start(self) -> None:
        """Before the first outer iteration (e.g. the random fill of 𝔅)."""
        return None

    def iterate(self, agent: AgentBackend, iteration: int) -> Outcome:
        """One outer iteration from ``agent``."""
        raise NotImplementedError

    def episode_length(self) -> float | None:
        """The mean length of the episodes the method has seen so far (None: none), for the
        budget's episode-counted phases."""
        return None

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        return None


def identity_rho(v: torch.Tensor) -> torch.Tensor:
    """ρ̂(y) = y for one reward component: ``(..., 1)`` → ``(...)``."""
    return v[..., 0]


def checked(stats: dict[str, float], what: str) -> dict[str, float]:
    """``stats`` unchanged, or a RunError naming the non-finite ones (a diverged update)."""
    bad = {k: v for k, v in stats.items() if isinstance(v, float) and not math.isfinite(v)}
    if bad:
        raise RunError(f"the {what} diverged ({', '.join(f'{k}={v}' for k, v in bad.items())})")
    return stats
