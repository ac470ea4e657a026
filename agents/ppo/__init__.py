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


def check_rollout(config: PPOConfig, num_envs: int) -> tuple[str, str] | None:
    """A minibatch the spec states must fit in a rollout of num_steps × num_envs samples; the
    default (128) beside a smaller rollout is the whole rollout, one step an epoch.

    Example:
        >>> check_rollout(PPOConfig(num_steps=256, minibatch_size=64), num_envs=2) is None
        True
        >>> check_rollout(PPOConfig(num_steps=256, minibatch_size=4096), num_envs=2)[0]
        'minibatch_size'
        >>> check_rollout(PPOConfig(num_steps=64), num_envs=1) is None  # the default's 128
        True
    """
    samples = config.num_steps * num_envs
    if config.minibatch_size <= samples or "minibatch_size" not in config.model_fields_set:
        return None
    return "minibatch_size", (
        f"{config.minibatch_size:,} samples per gradient step are more than a rollout holds "
        f"(num_steps {config.num_steps:,} × env.num_envs {num_envs} = {samples:,}): at most "
        f"{samples:,}, or raise num_steps"
    )


BACKEND = Backend(
    name="ppo",
    config_model=PPOConfig,
    factory=PPOAgent,
    supports_vector_critic=True,
    description="PPO with a D-output critic and a metric-aware advantage (built in)",
    rollouts=True,
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.num_steps,
    check_rollout=check_rollout,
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
