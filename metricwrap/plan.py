"""The resolved plan of a spec: everything decided once, before any env is built.

:func:`metricwrap.loader.load_spec` validates a spec and resolves it into a :class:`Plan`; the
trainer, the methods, the wrappers, ``check`` and evaluation read the plan and never rebuild or
re-decide what it holds:

- ``metric``: the compiled ν and ρ (the one :class:`~metricwrap.metrics.Metric` of the process
  path);
- ``backend`` and ``agent_config``: the agent backend and its typed, validated parameters;
- ``method``: the training method object (:mod:`metricwrap.methods`);
- ``reward_dim``: D′, the learned reward's dimension for this method;
- ``reward``: the reward spec actually used (``known_form`` becomes ``polynomial`` where one
  learned component must feed a ρ of D > 1 components);
- ``gamma``: the discount of the learned returns R_ψ(η) (``reward.gamma``, else the agent's γ);
- ``engineered``: the compiled per-step engineered reward (``train.engineered_reward``), if any;
- ``exact``: the ν components with an exact per-step reward (``reward.decompose: auto``,
  :mod:`metricwrap.reward.exact`), None where r_ψ learns every component.

Example:
    >>> from metricwrap.loader import load_spec
    >>> plan = Plan.of(load_spec("specs/reacher.yaml"))
    >>> plan.metric.names, plan.reward_dim, plan.gamma, plan.method.name
    (['ret'], 1, 0.99, 'lr4gpm')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pydantic

from .spec import PolynomialAggregator, RewardSpec, Spec

if TYPE_CHECKING:
    from .agents.protocol import Backend
    from .expr import StepExpr
    from .methods import Method
    from .metrics import Metric
    from .reward.exact import ExactTerms


@dataclass(frozen=True)
class Plan:
    spec: Spec
    metric: Metric
    backend: Backend
    agent_config: pydantic.BaseModel
    method: Method
    reward_dim: int
    reward: RewardSpec
    gamma: float
    engineered: StepExpr | None
    exact: ExactTerms | None = None

    @property
    def learned_dim(self) -> int:
        """The dimension of r_ψ's output: D′ less the components with an exact reward (0 where
        ``reward.decompose: auto`` leaves nothing to learn)."""
        return self.reward_dim - (self.exact.dim if self.exact is not None else 0)

    @staticmethod
    def of(spec: Spec) -> Plan:
        """The plan that loading resolved for ``spec``; resolved now for a spec built in code
        (``Spec.model_validate``), errors located as ``<spec>``."""
        plan = spec._plan
        if plan is None:
            from .loader import resolve

            plan = resolve(spec)
        return plan


def build_plan(
    spec: Spec, metric: Any, backend: Any, config: pydantic.BaseModel, engineered: Any
) -> Plan:
    """Decide D′, the ρ̂ family used and γ from validated parts (see the module docstring)."""
    from .methods import MethodError, get_method

    method = get_method(spec.train.method)
    reward_dim = method.reward_dim(spec, metric)
    if reward_dim > 1 and not backend.vector_rewards:
        raise MethodError(
            ["agent", "backend"],
            f"agent backend {backend.name!r} learns from one reward component only; "
            f"train.method {method.name} learns {reward_dim} (set reward.dim: 1, or use a "
            "vector-reward backend such as ppo)",
        )
    method.check(spec, backend)
    reward = spec.reward
    if reward_dim != metric.dim and reward.aggregator.family == "known_form":
        # one scalar reward cannot feed the declared ρ of D > 1 components: learn ρ̂
        reward = reward.model_copy(update={"aggregator": PolynomialAggregator()})
    gamma = reward.gamma
    if gamma is None:
        gamma = float(backend.discount(config)) if backend.discount is not None else 0.99
    from .reward.exact import resolve

    exact = resolve(spec, metric, method.name, gamma, backend)
    if exact is not None and reward.dim not in (None, metric.dim):
        raise MethodError(
            ["reward", "decompose"],
            f"reward.dim {reward.dim} learned components, but under reward.decompose: auto the "
            f"agent's reward is ν's {metric.dim} components (exact where they decompose, learned "
            "elsewhere): drop reward.dim, or set reward.decompose: learned",
        )
    return Plan(spec, metric, backend, config, method, reward_dim, reward, gamma, engineered, exact)
