"""Agent backends: the protocol, the registry, and the built-in PPO.

Example:
    >>> from metricwrap.agents import registry
    >>> "ppo" in registry.names()
    True
    >>> registry.get("ppo").config_model().num_steps
    2048
"""

from . import registry
from .ppo import BACKEND as _PPO_BACKEND
from .ppo import PPOAgent, PPOConfig, Rollout
from .protocol import AgentBackend, Backend, Learned, RolloutAgent
from .registry import UnknownBackendError

registry.register(_PPO_BACKEND, replace=True)
registry.register_lazy("sac", "metricwrap.agents.sac:BACKEND")
registry.register_lazy("rsl_rl", "metricwrap.agents.rsl_rl:BACKEND")

__all__ = [
    "AgentBackend",
    "Backend",
    "Learned",
    "PPOAgent",
    "PPOConfig",
    "Rollout",
    "RolloutAgent",
    "UnknownBackendError",
    "registry",
]
