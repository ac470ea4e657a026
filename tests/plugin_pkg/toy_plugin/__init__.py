"""A third-party agent backend: the built-in PPO under another name, with its own model, and a
diagnostic of its own (``toy/learn_calls``) that metricwrap has never heard of.

Example:
    >>> BACKEND.name, BACKEND.config_model().num_steps
    ('toy_ppo', 2048)
"""

from metricwrap.agents import Backend, PPOAgent, PPOConfig


class ToyConfig(PPOConfig):
    """The PPO hyperparameters; a real plugin validates its own here."""


class ToyAgent(PPOAgent):
    """The built-in PPO, reporting how many times it learned (a stat of its own)."""

    learn_calls = 0

    def learn(self, runner, reward, rho_hat, phase="train"):
        learned = super().learn(runner, reward, rho_hat, phase)
        self.learn_calls += 1
        learned.stats["toy/learn_calls"] = float(self.learn_calls)
        return learned


def make_agent(observation_space, action_space, reward_dim, config, seed):
    """``factory(observation_space, action_space, reward_dim, config, seed)``."""
    return ToyAgent(observation_space, action_space, reward_dim, config, seed)


BACKEND = Backend(
    name="toy_ppo",
    config_model=ToyConfig,
    factory=make_agent,
    supports_vector_critic=True,
    description="the built-in PPO, installed as a plugin (tests)",
    rollouts=True,
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.num_steps,
)
