"""A ``gymnasium.Wrapper`` whose reward is learned online from the declared metric."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from ..data.trajectory import EpisodeRecorder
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
        keys = self.online.info_keys
        self._info_keys = None if keys is None else sorted(keys)
        self.vector = vector
        if vector:
            self.reward_space = gym.spaces.Box(-np.inf, np.inf, (self.online.dim,), np.float32)
        # A single env never autoresets: with NEXT_STEP bookkeeping every step is recorded.
        self.recorder = EpisodeRecorder(1, self.online.info_keys, AutoresetMode.NEXT_STEP)
        self._obs: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env; an unfinished episode is dropped (it has no ν)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.asarray(obs, dtype=np.float32)
        self.recorder.start(self._obs[None])
        return obs, info

    def step(
        self, action: Any
    ) -> tuple[Any, SupportsFloat | np.ndarray, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs_t = self._obs
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        batch = np.asarray(action)[None]
        vec, scalar = self.online.rewards(obs_t[None], batch)  # numpy, one consistent reward
        self._obs = np.asarray(obs, dtype=np.float32)
        finished = self.recorder.add(
            batch, self._obs[None], (env_reward,), (terminated,), (truncated,), self._batched(info)
        )
        if finished:
            self.online.add_episodes(finished)
        out = dict(info)
        out["vector_reward"] = vec[0]
        out["env_reward"] = env_reward
        reward = vec[0] if self.vector else float(scalar[0])
        return obs, reward, terminated, truncated, out

    def _batched(self, info: dict[str, Any]) -> dict[str, tuple]:
        """The info fields ν reads, shaped as a one-env vector info."""
        keys = info if self._info_keys is None else self._info_keys
        return {k: (info[k],) for k in keys if k in info}

    def close(self) -> None:
        """Close the env (and, under ``refit="process"``, stop the reward-fit process)."""
        self.online.close()
        super().close()
