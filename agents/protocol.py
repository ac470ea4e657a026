"""The protocol every agent backend implements, and the record that describes a backend.

The trainer only talks to `AgentBackend`: it collects a rollout from an env runner, computes
learned rewards for it in one batched pass, and hands both back with the aggregator ρ̂.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import pydantic
import torch


@runtime_checkable
class AgentBackend(Protocol):
    """What the trainer needs from a learning agent.

    Shapes: T rollout steps, N envs, D reward components.
    """

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Env-ready actions ``(N, ...)`` for observations ``(N, obs_dim)``."""
        ...

    def learn(
        self,
        runner: Any,
        reward_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None,
        rho_hat: Callable[[torch.Tensor], torch.Tensor],
        phase: str = "train",
    ) -> dict[str, float]:
        """One policy iteration on fresh data from `runner`: the inner loop's unit of work.

        `reward_fn(obs (T, N, obs_dim), env_actions (T, N, act_dim)) -> (T, N, D)` gives the
        learned rewards of a whole rollout in one batched pass; ``None`` means the env's own
        (or engineered) reward, D = 1. Returns scalar diagnostics (``time/...`` keys for where
        the time went)."""
        ...

    def collect(self, runner: Any, num_steps: int | None = None, phase: str = "train") -> Any:
        """Step `runner` for `num_steps` steps and return the rollout (time-major tensors)."""
        ...

    def update(
        self,
        rollout: Any,
        rewards: torch.Tensor,
        rho_hat: Callable[[torch.Tensor], torch.Tensor],
    ) -> dict[str, float]:
        """Improve the policy on `rollout` with vector `rewards` ``(T, N, D)`` aggregated by
        `rho_hat` ``(..., D) -> (...)``; return scalar diagnostics."""
        ...

    def clone(self, seed: int | None = None) -> AgentBackend:
        """An independent deep copy (for optimistic candidate updates); with `seed`, the copy
        draws its own noise."""
        ...

    def state_dict(self) -> dict:
        """Everything needed to resume, loadable by ``torch.load(weights_only=True)``."""
        ...

    def load_state_dict(self, state: dict) -> None:
        """Restore what `state_dict` returned."""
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
        supports_vector_critic: whether the backend learns from D > 1 reward components.
        description: one line for listings.
    """

    name: str
    config_model: type[pydantic.BaseModel]
    factory: Factory
    supports_vector_critic: bool
    description: str = ""

    def create(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        reward_dim: int,
        params: Mapping[str, Any] | pydantic.BaseModel | None = None,
        seed: int = 0,
    ) -> AgentBackend:
        """Validate `params` with `config_model` and build the agent.

        Raises:
            pydantic.ValidationError: `params` do not fit `config_model`.
            ValueError: ``reward_dim > 1`` for a backend without a vector critic.
        """
        if reward_dim > 1 and not self.supports_vector_critic:
            raise ValueError(
                f"agent backend {self.name!r} learns from one reward component only; "
                f"got reward_dim={reward_dim} (use a scalar learned reward or a "
                "vector-critic backend)"
            )
        if isinstance(params, self.config_model):
            config = params
        else:
            config = self.config_model.model_validate(dict(params or {}))
        return self.factory(observation_space, action_space, reward_dim, config, seed)
