"""A third-party agent backend: the built-in PPO under another name, with its own model.

Example:
    >>> BACKEND.name, BACKEND.config_model().num_steps
    ('toy_ppo', 2048)
"""

from metricwrap.agents import Backend, PPOAgent, PPOConfig


class ToyConfig(PPOConfig):
    """The PPO hyperparameters; a real plugin validates its own here."""


def make_agent(observation_space, action_space, reward_dim, config, seed):
    """``factory(observation_space, action_space, reward_dim, config, seed)``."""
    return PPOAgent(observation_space, action_space, reward_dim, config, seed)


BACKEND = Backend(
    name="toy_ppo",
    config_model=ToyConfig,
    factory=make_agent,
    supports_vector_critic=True,
    description="the built-in PPO, installed as a plugin (tests)",
)
