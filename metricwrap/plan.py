"""The resolved plan of a spec: everything decided once, before any env is built.

:func:`metricwrap.loader.load_plan` validates a spec and resolves it into a :class:`Plan`, the
only place anything is decided; everything below takes the part it needs and never re-decides
it. A plan has two halves:

- :class:`RewardPlan`, the reward side (what :mod:`metricwrap.reward` and the wrappers need):
  the compiled ν and ρ (``metric``), the reward settings used (``settings``: ``known_form``
  becomes ``polynomial`` where one learned component must feed a ρ of D > 1), the replay and
  set sizes (``outer``), the discount of the learned returns R_ψ(η) (``gamma``:
  ``reward.gamma``, else the agent's γ), D′ (``dim``) and the ν components with an exact
  per-step reward (``exact``, :mod:`metricwrap.reward.exact`; None where r_ψ learns all);
- :class:`TrainingPlan`, the training side (what :mod:`metricwrap.train` needs): the method
  class (:mod:`metricwrap.methods`), the agent backend and its typed, validated parameters,
  and the compiled engineered reward (``train.engineered_reward``), if any.

The record imports nothing above it: the loader builds it from parts it has resolved.

Example:
    >>> from metricwrap.loader import load_plan
    >>> plan = load_plan("specs/reacher.yaml")
    >>> plan.metric.names, plan.reward.dim, plan.reward.gamma, plan.training.method.name
    (['ret'], 1, 0.99, 'lr4gpm')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import pydantic

from .document import SpecSource
from .spec import OuterSpec, RewardSpec, Spec

if TYPE_CHECKING:
    from .agents.protocol import Backend
    from .expr import StepExpr
    from .methods.protocol import Method
    from .metrics import Metric
    from .reward.exact import ExactTerms


@dataclass(frozen=True)
class RewardPlan:
    """The reward side: what r_ψ, ρ̂, 𝔅 and the exact terms are built from."""

    metric: Metric
    settings: RewardSpec
    outer: OuterSpec
    gamma: float
    dim: int
    exact: ExactTerms | None = None
    #: ``reward.shaping`` compiled, for a method that shapes (lr4gpm, single_reward); None: off
    shaping: StepExpr | None = None

    @property
    def learned_dim(self) -> int:
        """The dimension of r_ψ's output: D′ less the components with an exact reward (0 where
        ``reward.decompose: auto`` leaves nothing to learn)."""
        return self.dim - (self.exact.dim if self.exact is not None else 0)

    @property
    def learns(self) -> bool:
        """Is anything left for r_ψ to learn?"""
        return self.exact is None or self.exact.learns


@dataclass(frozen=True)
class TrainingPlan:
    """The training side: the method, the agent backend and its parameters."""

    method: type[Method]
    backend: Backend
    agent_config: pydantic.BaseModel
    engineered: StepExpr | None = None


@dataclass(frozen=True)
class Plan:
    """A spec (with the overrides its method states applied), where it came from, and its two
    resolved halves."""

    spec: Spec
    source: SpecSource
    reward: RewardPlan
    training: TrainingPlan

    @property
    def metric(self) -> Metric:
        return self.reward.metric
