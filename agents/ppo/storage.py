"""The rollout's buffers while it is collected: numpy, preallocated ``(T, N, ...)``."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ..rollout import Rollout


class RolloutStorage:
    """The per-step record of one rollout, T steps of N envs, filled one step at a time.

    The policy writes ``obs[t]``, ``episode_start[t]``, ``actions[t]`` and (Box)
    ``env_actions[t]`` before it steps the env; `record` keeps what the step returned.

    Args:
        num_steps: T, the most steps the rollout may take.
        num_envs: N.
        obs_dim: observation features.
        act_dim: Box action dimensions (ignored for a Discrete action).
        discrete: actions are int64 indices ``(T, N)``, which the env receives as they are.

    Example:
        >>> storage = RolloutStorage(4, 2, obs_dim=3, act_dim=1, discrete=False)
        >>> storage.obs.shape, storage.actions.shape
        ((4, 2, 3), (4, 2, 1))
        >>> storage.trim(2)
        >>> storage.num_steps, storage.terminated.shape
        (2, (2, 2))
    """

    def __init__(
        self, num_steps: int, num_envs: int, obs_dim: int, act_dim: int, discrete: bool
    ) -> None:
        T, N = num_steps, num_envs
        self.discrete = discrete
        self.obs = np.empty((T, N, obs_dim), np.float32)
        self.final_obs = np.zeros((T, N, obs_dim), np.float32)  # where truncated
        shape = (T, N) if discrete else (T, N, act_dim)
        self.actions = np.empty(shape, np.int64 if discrete else np.float32)
        self.env_actions = self.actions if discrete else np.empty_like(self.actions)
        self.env_reward = np.empty((T, N), np.float32)
        self.terminated, self.truncated, self.episode_start = (
            np.empty((T, N), bool) for _ in range(3)
        )
        self.info: dict[str, np.ndarray] = {}  # each (T, N) or (T, N, k) float64
        self.episodes: list = []

    @property
    def num_steps(self) -> int:
        return self.obs.shape[0]

    def record(self, t: int, step: Any) -> np.ndarray:
        """Keep step ``t``'s `~metricwrap.data.runner.EnvRunner` result; the envs whose
        episode ended there (terminated or truncated) ``(N,)``, which begin one next."""
        self.episodes += step.episodes
        for key, value in step.info.items():
            # (T, N), or (T, N, k) for a per-env vector such as a vector reward
            shape = self.terminated.shape + np.shape(value)[1:]
            self.info.setdefault(key, np.zeros(shape))[t] = value
        self.env_reward[t] = step.reward
        self.terminated[t] = step.terminated
        self.truncated[t] = step.truncated
        if self.truncated[t].any():
            self.final_obs[t][self.truncated[t]] = step.final_obs[self.truncated[t]]
        return self.terminated[t] | self.truncated[t]

    def trim(self, steps: int) -> None:
        """Keep the first `steps` steps (a rollout that stopped at an episode count)."""
        if steps >= self.num_steps:
            return
        for name in ("obs", "final_obs", "actions", "env_reward"):
            setattr(self, name, getattr(self, name)[:steps])
        self.env_actions = self.actions if self.discrete else self.env_actions[:steps]
        for name in ("terminated", "truncated", "episode_start"):
            setattr(self, name, getattr(self, name)[:steps])
        self.info = {key: value[:steps] for key, value in self.info.items()}

    def rollout(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        env_actions: torch.Tensor,
        truncated: torch.Tensor,
        logprobs: torch.Tensor,
        values: torch.Tensor,
        bootstrap_values: torch.Tensor,
    ) -> Rollout:
        """The `Rollout` of these buffers (`obs`, `actions`, `truncated`: their tensors) with
        what the networks computed from them: ``values`` ``(T + 1, N, D)`` (the last row: after
        the last step), the behaviour `logprobs` ``(T, N)`` and `bootstrap_values`."""
        T = self.num_steps
        return Rollout(
            obs=obs,
            actions=actions,
            env_actions=env_actions,
            logprobs=logprobs,
            values=values[:T],
            terminated=torch.from_numpy(self.terminated),
            truncated=truncated,
            bootstrap_values=bootstrap_values,
            next_value=values[T],
            env_reward=torch.from_numpy(self.env_reward),
            episode_start=torch.from_numpy(self.episode_start),
            info={key: torch.from_numpy(value) for key, value in self.info.items()},
            episodes=self.episodes,
        )
