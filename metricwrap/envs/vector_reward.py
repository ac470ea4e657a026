"""Vector-reward envs (MO-Gymnasium's convention) made fit for a Gymnasium vector env.

An MO-Gymnasium env returns its reward as a ``(k,)`` ndarray and declares ``reward_space``
(a Box of shape ``(k,)``). Gymnasium's ``SyncVectorEnv`` stores rewards in a float64 ``(N,)``
array, so such a sub-env fails there ("setting an array element with a sequence"). The sub-env
is wrapped in :class:`VectorRewardInfo`, which follows MO-Gymnasium's ``LinearReward``
convention: ``step`` returns the scalar ``w · r`` (w = ones: the sum of the components) and puts
the vector in ``info["vector_reward"]``. The episode recorder stores that vector as the
trajectory's ``reward`` field, ``(T, k)``, so that ``reward[i]`` in a ν component selects a
component; the scalar is what a method training on the env's own reward sees.

An env already wrapped in ``LinearReward`` needs nothing more: it puts the same info key.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np

#: the info key holding a sub-env's reward vector (MO-Gymnasium's LinearReward uses it)
VECTOR_REWARD = "vector_reward"


def reward_space(env: gym.Env) -> gym.spaces.Box | None:
    """The env's ``reward_space`` when it declares a vector reward, else None.

    Example:
        >>> reward_space(gym.make("CartPole-v1")) is None
        True
    """
    try:
        space = env.get_wrapper_attr("reward_space")
    except AttributeError:
        return None
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return space
    return None


class VectorRewardInfo(gym.Wrapper):
    """Return the sum of a vector reward; keep the vector in ``info["vector_reward"]``.

    Example:
        >>> class TwoRewards(gym.Env):
        ...     observation_space = gym.spaces.Box(-1, 1, (1,))
        ...     action_space = gym.spaces.Discrete(2)
        ...     reward_space = gym.spaces.Box(-1, 1, (2,))
        ...     def reset(self, *, seed=None, options=None):
        ...         return np.zeros(1, np.float32), {}
        ...     def step(self, action):
        ...         return np.zeros(1, np.float32), np.array([0.5, -2.0]), True, False, {}
        >>> env = VectorRewardInfo(TwoRewards())
        >>> _ = env.reset()
        >>> _, r, *_, info = env.step(0)
        >>> r, info["vector_reward"].tolist()
        (-1.5, [0.5, -2.0])
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = reward_space(env)
        self.reward_dim = int(space.shape[0]) if space is not None else None

    def step(self, action: Any):
        with warnings.catch_warnings():
            # gym.make's passive checker warns once that the reward is not a float: the
            # vector is what this wrapper exists for, the warning would only confuse
            warnings.filterwarnings("ignore", message=r".*reward returned by `step\(\)` must be")
            obs, reward, terminated, truncated, info = self.env.step(action)
        vector = np.asarray(reward, dtype=np.float64).reshape(-1)
        if self.reward_dim is not None and vector.shape != (self.reward_dim,):
            raise ValueError(
                f"the env declares a reward_space of shape ({self.reward_dim},) but returned a "
                f"reward of shape {np.shape(reward)}"
            )
        info = dict(info)
        info[VECTOR_REWARD] = vector
        return obs, float(vector.sum()), terminated, truncated, info


def with_vector_reward(env: gym.Env) -> gym.Env:
    """``env`` wrapped in :class:`VectorRewardInfo` if its reward is a vector (``reward_space``)
    and no wrapper scalarises it already; else ``env`` itself."""
    if reward_space(env) is None:
        return env
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        if type(wrapper).__name__ in ("LinearReward", "VectorRewardInfo"):
            return env  # already scalar, with info["vector_reward"]
        wrapper = wrapper.env
    return VectorRewardInfo(env)
