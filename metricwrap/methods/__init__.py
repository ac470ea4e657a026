"""Training methods, one module each, chosen by ``train.method`` (:mod:`.registry`).

A method is a class whose class-level decisions the loader takes once (:mod:`.protocol`: D′,
overrides of the spec's defaults, capability checks, the budget) and whose instance, built on
a :class:`~.base.Context`, runs each outer iteration (:mod:`.base`).

- :mod:`.lr4gpm`: LR4GPM, Algorithm 1 of the paper (and ``single_reward``, D′ = 1);
- :mod:`.ppo`: PPO on the env's own reward or an engineered one (a reward source like any);
- :mod:`.reinforce`: REINFORCE directly on ρ.
"""

from .base import Context, Outcome
from .lr4gpm import LR4GPM, SingleReward
from .ppo import PPO
from .protocol import Method
from .registry import METHODS, get_method
from .reinforce import Reinforce

__all__ = [
    "LR4GPM", "METHODS", "PPO", "Context", "Method", "Outcome", "Reinforce", "SingleReward",
    "get_method",
]
