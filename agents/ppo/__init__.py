"""The built-in PPO backend (``agent.backend: ppo``): a vector critic and a metric-aware advantage.

- `config`: `PPOConfig`, the ``agent.params`` it takes, and the policy ``distribution: auto``
  picks;
- `agent`: `PPOAgent` — act, collect, update, clone and checkpoint;
- `storage`: `RolloutStorage`, the buffers a rollout is collected into;
- `update`: the update on tensors (advantages, clipped-surrogate epochs, diagnostics);
- `bounds`: a Box policy's samples onto the env's bounds and back.

The actor's shape is `~metricwrap.agents.networks.ActorNetwork` (``agent.params.actor``) and
every schedule a `~metricwrap.agents.schedule.Schedule`.
"""

from ..networks import Width
from ..protocol import AgentConfigError, Backend, RhoHat
from ..rollout import Rollout
from .agent import PPOAgent
from .config import FINITE_ASYMMETRIC_DEFAULT, PPOConfig, resolve_distribution
from .storage import RolloutStorage

BACKEND = Backend(
    name="ppo",
    config_model=PPOConfig,
    factory=PPOAgent,
    supports_vector_critic=True,
    description="PPO with a D-output critic and a metric-aware advantage (built in)",
    rollouts=True,
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.num_steps,
)

__all__ = [
    "BACKEND",
    "FINITE_ASYMMETRIC_DEFAULT",
    "AgentConfigError",
    "PPOAgent",
    "PPOConfig",
    "RhoHat",
    "Rollout",
    "RolloutStorage",
    "Width",
    "resolve_distribution",
]
