"""What the Iroko policy sees: observation wrappers for the probes of
bench/results/iroko_exact_probe.md (named in a run's spec with `PYTHONPATH=bench`)."""

import gymnasium as gym
import numpy as np


class DropRates(gym.ObservationWrapper):
    """Drop the last H entries (the rates in force)."""

    def __init__(self, env):
        super().__init__(env)
        h = env.unwrapped.num_hosts
        space = env.observation_space
        self._n = space.shape[0] - h
        low, high = space.low[: self._n], space.high[: self._n]
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def observation(self, obs):
        return obs[: self._n]


class Blind(gym.ObservationWrapper):
    """One constant feature: a state-independent policy."""

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,), dtype=np.float32)

    def observation(self, obs):
        return np.zeros(1, dtype=np.float32)
