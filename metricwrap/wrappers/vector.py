"""A ``gymnasium.vector.VectorWrapper`` whose rewards are learned online from the metric.

Rewards are computed here, at the vector level, for all N sub-envs in one batched pass per step
(sub-envs cannot return vectors: SyncVectorEnv stores rewards in a float64 ``(N,)`` array), and
learning is central even when the sub-envs run in AsyncVectorEnv worker processes.

Autoreset (``env.metadata["autoreset_mode"]``):

- NEXT_STEP: the step after an episode ends is a fake transition s_T → s_0 whose action is
  ignored; its learned reward is 0 (``info["_vector_reward"]`` False) and it is not recorded.
- SAME_STEP: the returned observation is already s_0 of the next episode and the true final
  observation is in ``info["final_obs"]``; the step's reward uses s_t, the observation the
  action was taken in, which the wrapper kept from the previous step.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from ..data.trajectory import EpisodeRecorder, Trajectory, autoreset_mode
from ..envs.vector_reward import VECTOR_REWARD
from ..plan import Plan
from ..spec import Spec
from .online import REFIT_BUDGET, OnlineReward, OnlineState


class MetricRewardVector(OnlineState, gym.vector.VectorWrapper):
    """Replaces a vector env's rewards with the rewards learned from ``spec``'s metric.

    ``step`` returns ``(N,)`` float64 rewards w · r_t (``vector=False``) or the ``(N, D)``
    float32 vectors r_t (``vector=True``; then ``single_reward_space`` is Box (D,) and
    ``reward_space`` Box (N, D)): every ν component in ν's order, its exact per-step term where
    it decomposes, else the learned r_ψ(s_t, a_t) (see :class:`~.env.MetricReward`).
    ``info["vector_reward"]`` ``(N, D)`` and ``info["env_reward"]`` ``(N,)`` carry them and
    the env's own rewards. Where sub-envs finish an episode, ``info["metric"]`` holds, as
    Gymnasium's ``RecordEpisodeStatistics`` does, ``(N,)`` arrays masked by
    ``info["_metric"]``: each episode's ν by component name (``"nu"``), the running ρ over the
    n_η·k latest finished episodes (``"rho"``), the refits done and the last fit's statistics
    (``"fit"``).

    Example:
        >>> import gymnasium as gym
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
        ...     "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}")
        >>> envs = MetricRewardVector(gym.make_vec("Pendulum-v1", num_envs=3), spec, vector=True)
        >>> obs, info = envs.reset(seed=0)
        >>> obs, r, terminated, truncated, info = envs.step(envs.action_space.sample())
        >>> r.shape, r.dtype.name, info["env_reward"].shape  # ret: its exact term, the reward
        ((3, 1), 'float32', (3,))
    """

    def __init__(
        self,
        env: VectorEnv,
        spec: Spec | Plan,
        *,
        vector: bool = False,
        refit_every: int | None = None,
        seed: int = 0,
        refit: str = "sync",
        refit_budget: float | None = REFIT_BUDGET,
    ):
        if not isinstance(env, VectorEnv):
            raise TypeError(
                f"env: expected a gymnasium.vector.VectorEnv; got "
                f"{type(env).__name__} (for a single env use MetricReward)"
            )
        super().__init__(env)
        self.online = OnlineReward(
            spec,
            env.single_observation_space,
            env.single_action_space,
            refit_every=refit_every,
            seed=seed,
            refit=refit,
            refit_budget=refit_budget,
        )
        self.vector = vector
        if vector:
            d = self.online.dim
            self.single_reward_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
            self.reward_space = gym.spaces.Box(-np.inf, np.inf, (self.num_envs, d), np.float32)
        self.mode = autoreset_mode(env)
        # MO-Gymnasium's MOSyncVectorEnv returns (N, k) reward vectors and declares the single
        # env's reward_space: they go to info["vector_reward"], where the recorder takes them
        self._env_vector = isinstance(getattr(env, "reward_space", None), gym.spaces.Box)
        self.recorder = EpisodeRecorder(self.num_envs, self.online.info_keys, self.mode)
        self._obs: np.ndarray | None = None
        self._was_done = np.zeros(self.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-env; unfinished episodes are dropped (they have no ν)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.asarray(obs, dtype=np.float32)
        self._was_done[:] = False
        self.recorder.start(self._obs)
        return obs, info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs_t = self._obs
        obs, env_reward, terminated, truncated, info = self.env.step(actions)
        env_own = env_reward
        if self._env_vector:
            env_reward, info = self._vector_reward_info(env_reward, terminated, truncated, info)
        valid = np.ones(self.num_envs, dtype=bool)
        if self.mode == AutoresetMode.NEXT_STEP:
            valid = ~self._was_done  # the fake s_T → s_0 transition earns nothing
        if valid.any():
            # r_t for all N sub-envs in one numpy pass: (N, obs_dim), (N, ...) → (N, D)
            step = (env_reward, terminated, truncated, info)
            vec, scalar = self.online.rewards(obs_t, actions, step)
            vec[~valid] = 0.0
            scalar[~valid] = 0.0
        else:  # every sub-env resets: not even the exact terms' info fields need be there
            vec = np.zeros((self.num_envs, self.online.dim), np.float32)
            scalar = np.zeros(self.num_envs, np.float32)
        self._obs = np.asarray(obs, dtype=np.float32)
        finished = self.recorder.add(actions, self._obs, env_reward, terminated, truncated, info)
        self._was_done = np.logical_or(terminated, truncated)
        out = dict(info)
        if finished:
            rho = self.online.add_episodes(finished)
            out["metric"], out["_metric"] = self._episode_info(finished, rho)
        out["vector_reward"], out["_vector_reward"] = vec, valid
        out["env_reward"] = np.asarray(env_own)
        out["_env_reward"] = np.ones(self.num_envs, dtype=bool)
        reward = vec if self.vector else scalar.astype(np.float64)
        return obs, reward, terminated, truncated, out

    def _vector_reward_info(
        self, rewards: np.ndarray, terminated: Any, truncated: Any, info: dict[str, Any]
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """An MO vector env's ``(N, k)`` rewards as their sums, the vectors in
        ``info["vector_reward"]`` (and in ``final_info`` for the episodes that end, as a
        SAME_STEP recorder reads them there)."""
        rewards = np.asarray(rewards, dtype=np.float64)
        info = dict(info)
        info[VECTOR_REWARD] = rewards
        if "final_info" in info:
            done = np.logical_or(terminated, truncated)
            final = dict(info["final_info"], **{VECTOR_REWARD: rewards, f"_{VECTOR_REWARD}": done})
            info["final_info"] = final
        return rewards.sum(axis=-1), info

    def _episode_info(
        self, finished: list[Trajectory], rho: float
    ) -> tuple[dict[str, Any], np.ndarray]:
        """``info["metric"]``'s ``(N,)`` arrays (0 where no episode ended) and their mask."""
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        mask[[t.env for t in finished]] = True
        out: dict[str, Any] = {}
        for t in finished:
            one = self.online.episode_info(t.nu, rho)
            for key, value in one.items():
                if isinstance(value, dict):
                    part = out.setdefault(key, {})
                    for name, v in value.items():
                        part.setdefault(name, np.zeros(n))[t.env] = v
                else:
                    out.setdefault(key, np.zeros(n, dtype=type(value)))[t.env] = value
        return out, mask

    def close(self, **kwargs: Any) -> Any:
        """Close the envs (and, under ``refit="process"``, stop the reward-fit process)."""
        self.online.close()
        return super().close(**kwargs)
