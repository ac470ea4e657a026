"""A ``gymnasium.Wrapper`` whose reward is learned online from the declared metric."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from ..data.trajectory import StepRecorder
from ..spec import Spec
from .online import OnlineReward, OnlineState


class MetricReward(OnlineState, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Replaces the env's reward with the reward learned from ``spec``'s metric.

    ``step`` returns, for the action a_t taken in s_t (the observation of the previous
    ``reset``/``step``),

        vector=False:  w · r(s_t, a_t)  as a Python float (SB3's check_env rejects np.float32)
        vector=True:   r(s_t, a_t)      a ``(D',)`` float32 array; ``reward_space`` is Box (D',)

    with r the target-smoothed learned reward and w = ∇ρ̂(Ĵ) (see :mod:`.online`). Either way
    ``info["vector_reward"]`` holds r(s_t, a_t) and ``info["env_reward"]`` the env's own reward.
    Finished episodes train the reward online; ``self.online`` holds that state.

    Example:
        >>> import gymnasium as gym
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
        ...     "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}")
        >>> env = MetricReward(gym.make("Pendulum-v1"), spec)
        >>> obs, info = env.reset(seed=0)
        >>> obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        >>> type(r).__name__, sorted(k for k in info if k.endswith("reward"))
        ('float', ['env_reward', 'vector_reward'])
    """

    def __init__(
        self,
        env: gym.Env,
        spec: Spec,
        *,
        vector: bool = False,
        refit_every: int | None = None,
        seed: int = 0,
        refit: str = "sync",
    ):
        if not isinstance(env, gym.Env):
            raise TypeError(
                f"env: expected a gymnasium.Env; got {type(env).__name__} (for a "
                "vector env use MetricRewardVector)"
            )
        gym.utils.RecordConstructorArgs.__init__(
            self, spec=spec, vector=vector, refit_every=refit_every, seed=seed, refit=refit
        )
        gym.Wrapper.__init__(self, env)
        self.online = OnlineReward(
            spec,
            env.observation_space,
            env.action_space,
            refit_every=refit_every,
            seed=seed,
            refit=refit,
        )
        self.vector = vector
        if vector:
            self.reward_space = gym.spaces.Box(-np.inf, np.inf, (self.online.dim,), np.float32)
        # A single env never autoresets: an episode runs from reset() to its end.
        self.recorder = StepRecorder(self.online.info_keys)
        self._obs: np.ndarray | None = None  # s_t, flat float32, as r(s, a) reads it

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env; an unfinished episode is dropped (it has no ν)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.array(obs, dtype=np.float32).reshape(-1)
        self.recorder.start(obs)
        return obs, info

    def step(
        self, action: Any
    ) -> tuple[Any, SupportsFloat | np.ndarray, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs_t = self._obs
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        vec, scalar = self.online.reward_one(obs_t, action)  # numpy, one consistent reward
        obs32 = np.array(obs, dtype=np.float32)  # a copy: the env may reuse its array
        self._obs = obs32 if obs32.ndim == 1 else obs32.reshape(-1)
        finished = self.recorder.add(
            action, obs32, env_reward, terminated, truncated, info, owned=True
        )
        if finished is not None:
            self.online.add_episodes([finished])
        out = dict(info)
        out["vector_reward"] = vec
        out["env_reward"] = env_reward
        return obs, vec if self.vector else scalar, terminated, truncated, out

    def close(self) -> None:
        """Close the env (and, under ``refit="process"``, stop the reward-fit process)."""
        self.online.close()
        super().close()
