"""The protocols agent backends implement, and the record that describes a backend.

What the trainer and the methods really call:

- every backend (:class:`AgentBackend`): ``act``; ``learn`` — one policy iteration on fresh
  data from an env runner, with rewards from a :class:`~metricwrap.reward.source.RewardSource`
  and the aggregator ρ̂, returning a :class:`Learned` (its diagnostics and the episodes that
  finished, and the rollout where the backend keeps it); ``clone``; ``state_dict`` /
  ``load_state_dict``; optionally ``policy_state_dict`` (what acting needs, for policy.pt
  and best.pt: :func:`policy_state` falls back to ``state_dict``);
- backends whose rollouts the method may hold (:class:`RolloutAgent`, ``Backend.rollouts``):
  also ``collect`` (a rollout, without updating), ``update`` (on a given rollout with given
  rewards) and ``policy_gradient_update`` (one weighted REINFORCE step). The candidates'
  ``outer.candidate_data: rollout`` and ``train.method: reinforce`` need them; the plan refuses
  them for other backends, naming the field. Optionally a classmethod ``update_each`` (several
  agents' updates at once, each on its own rollout: :func:`update_each` falls back to one
  ``update`` after another).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import pydantic
import torch

from ..errors import UserError
from ..reward.chain_rule import RhoHat

if TYPE_CHECKING:
    from ..data.runner import EnvRunner
    from ..data.trajectory import Trajectory
    from ..reward.source import RewardSource

__all__ = [
    "AgentBackend",
    "AgentConfigError",
    "Backend",
    "Learned",
    "RhoHat",
    "RolloutAgent",
    "policy_state",
    "update_each",
]


class AgentConfigError(ValueError, UserError):
    """An ``agent.params`` value this env's spaces cannot take: one message, no traceback."""


@dataclass
class Learned:
    """What one ``learn`` call gives back.

    Attributes:
        stats: scalar diagnostics; every key reaches metrics.csv and TensorBoard
            (``time/...`` keys say where the time went).
        episodes: the episodes that finished while the backend stepped the runner.
        rollout: the rollout the update used, where the backend keeps one (else None).
    """

    stats: dict[str, float]
    episodes: list[Trajectory] = field(default_factory=list)
    rollout: Any = None


@runtime_checkable
class AgentBackend(Protocol):
    """What the trainer needs from a learning agent. Shapes: N envs, D reward components."""

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Env-ready actions ``(N, ...)`` for observations ``(N, obs_dim)``."""
        ...

    def learn(
        self, runner: EnvRunner, reward: RewardSource, rho_hat: RhoHat, phase: str = "train"
    ) -> Learned:
        """One policy iteration on fresh data from `runner`, every step counted under
        `phase`: the inner loop's unit of work. `reward` gives the D-vector rewards (one
        batched call per rollout, or per vector step for backends that run their own loop);
        `rho_hat` ``(..., D) -> (...)`` aggregates them."""
        ...

    def clone(self, seed: int | None = None) -> AgentBackend:
        """An independent deep copy (for optimistic candidate updates); with `seed`, the copy
        draws its own noise."""
        ...

    def state_dict(self) -> dict:
        """Everything needed to resume, loadable by ``torch.load(weights_only=True)``."""
        ...

    def load_state_dict(self, state: dict) -> None:
        """Restore what `state_dict` returned (and, where the backend has one, what
        ``policy_state_dict`` returned: enough to act, not to resume)."""
        ...


def policy_state(agent: AgentBackend) -> dict:
    """What a policy file keeps of `agent`: its ``policy_state_dict()`` where the backend
    defines one (an off-policy backend leaves out its replay, hundreds of MB), else its whole
    ``state_dict()``."""
    own = getattr(agent, "policy_state_dict", None)
    return own() if callable(own) else agent.state_dict()


def update_each(
    agents: list[RolloutAgent],
    rollouts: list[Any],
    rewards: list[torch.Tensor],
    rho_hat: RhoHat,
) -> list[dict[str, float]]:
    """Each agent's ``update`` on its rollout and rewards (``(T, N, D)`` each), by the
    backend's ``update_each`` classmethod where it has one (the built-in ppo stacks the
    candidates' updates into one computation), else one after another; their diagnostics."""
    own = getattr(type(agents[0]), "update_each", None) if agents else None
    if callable(own):
        return own(agents, rollouts, rewards, rho_hat)
    return [a.update(ro, r, rho_hat) for a, ro, r in zip(agents, rollouts, rewards)]


@runtime_checkable
class RolloutAgent(AgentBackend, Protocol):
    """A backend whose rollouts the method can hold, re-use and update on."""

    def collect(
        self,
        runner: EnvRunner,
        num_steps: int | None = None,
        phase: str = "train",
        episodes: int | None = None,
    ):
        """Step `runner` for `num_steps` steps (with `episodes`: at most, stopping once every
        env finished its share of them); the rollout (time-major tensors) with the episodes
        that finished in it."""
        ...

    def learn(
        self,
        runner: EnvRunner,
        reward: RewardSource,
        rho_hat: RhoHat,
        phase: str = "train",
        reuse: Any = None,
    ) -> Learned:
        """`AgentBackend.learn`, whose batch may begin with `reuse`: a rollout this policy took
        with its current parameters (e.g. its selection episodes)."""
        ...

    def update(self, rollout: Any, rewards: torch.Tensor, rho_hat: RhoHat) -> dict[str, float]:
        """Improve the policy on `rollout` with vector `rewards` ``(T, N, D)`` aggregated by
        `rho_hat`; return scalar diagnostics."""
        ...

    def policy_gradient_update(
        self, obs: torch.Tensor, actions: torch.Tensor, weights: torch.Tensor
    ) -> dict[str, float]:
        """One REINFORCE step: loss = −mean(w · log π(a | s)) over ``(B, ...)`` samples."""
        ...


Factory = Callable[[gym.Space, gym.Space, int, pydantic.BaseModel, int], AgentBackend]


@dataclass(frozen=True)
class Backend:
    """A named agent backend, as the registry holds it.

    Attributes:
        name: the value of ``agent.backend`` in a spec.
        config_model: the Pydantic model that validates the spec's ``agent.params``.
        factory: ``factory(observation_space, action_space, reward_dim, config, seed)``, with
            `config` an instance of `config_model`.
        supports_vector_critic: the critic has one output per reward component (D > 1 rewards
            are aggregated by ρ̂ in the advantage).
        description: one line for listings.
        scalarizes_rewards: the backend takes D > 1 reward components and scalarises them
            itself by the chain rule (a scalar critic on w · r, w = ∇ρ̂(Ĵ)).
        rollouts: its agents are `RolloutAgent`s (collect / update / policy_gradient_update).
        discount: the agent's γ from its config, the default γ of the learned returns (None:
            0.99).
        rollout_steps: env steps per env of one ``learn`` call, from the config (None: not
            declared; budgets then say so).
        check_rollout: ``check_rollout(config, num_envs)``: the parameter that a rollout of
            ``num_envs`` envs cannot serve and why, as ``(name, message)`` (None: all can);
            the loader refuses the spec there, located at ``agent.params.<name>``.
        exact_rewards: its agents take their rewards from ``RewardSource.rollout`` on the
            steps' fields, so ``reward.decompose: auto`` may feed them exact per-step terms
            (a backend that keeps its rollouts does too).
        outer_defaults: ``(field, value)`` pairs of ``outer`` whose default this backend
            changes (sac: ``("candidates", 0)``); LR4GPM applies them where the spec did not
            set the field.
    """

    name: str
    config_model: type[pydantic.BaseModel]
    factory: Factory
    supports_vector_critic: bool
    description: str = ""
    scalarizes_rewards: bool = False
    rollouts: bool = False
    discount: Callable[[Any], float] | None = None
    rollout_steps: Callable[[Any], int] | None = None
    check_rollout: Callable[[Any, int], tuple[str, str] | None] | None = None
    exact_rewards: bool = False
    outer_defaults: tuple[tuple[str, Any], ...] = ()

    @property
    def vector_rewards(self) -> bool:
        """Whether the backend learns from D > 1 reward components."""
        return self.supports_vector_critic or self.scalarizes_rewards

    def create(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        reward_dim: int,
        params: Mapping[str, Any] | pydantic.BaseModel | None = None,
        seed: int = 0,
    ) -> AgentBackend:
        """Validate `params` with `config_model` (unless already an instance) and build the
        agent.

        Raises:
            pydantic.ValidationError: `params` do not fit `config_model`.
            ValueError: ``reward_dim > 1`` for a backend that learns from one component.
        """
        if reward_dim > 1 and not self.vector_rewards:
            raise ValueError(
                f"agent backend {self.name!r} learns from one reward component only; "
                f"got reward_dim={reward_dim} (use a scalar learned reward or a "
                "vector-reward backend)"
            )
        if isinstance(params, self.config_model):
            config = params
        else:
            config = self.config_model.model_validate(dict(params or {}))
        return self.factory(observation_space, action_space, reward_dim, config, seed)
