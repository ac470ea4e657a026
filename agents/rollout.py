"""The rollout: one batch of on-policy experience, time-major, and windows of it."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import torch


@dataclass
class Rollout:
    """One rollout, time-major: T steps of N envs. Observations are raw (un-normalised).

    Attributes:
        obs: ``(T, N, obs_dim)`` float32, s_t.
        actions: ``(T, N, act_dim)`` float32 unclipped samples (Discrete: ``(T, N)`` int64).
        env_actions: ``(T, N, act_dim)`` float32 actions the env received, clipped to the bounds
            (Discrete: one-hot ``(T, N, n)``) — the reward network's input.
        logprobs: ``(T, N)`` log π(a_t | s_t) of the behaviour policy.
        values: ``(T, N, D)`` critic outputs V(s_t).
        terminated: ``(T, N)`` bool.
        truncated: ``(T, N)`` bool.
        bootstrap_values: ``(T, N, D)`` V(final_obs_t) where truncated, else 0.
        next_value: ``(N, D)`` V of the observation after the last step.
        env_reward: ``(T, N)`` float32, the env's own reward.
        episode_start: ``(T, N)`` bool, obs_t is the first observation of an episode.
        info: per-step info fields a reward reads, each ``(T, N)`` float64.
        episodes: the episodes (:class:`~metricwrap.data.Trajectory`) that finished in the
            rollout (a window keeps none).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    env_actions: torch.Tensor
    logprobs: torch.Tensor
    values: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    bootstrap_values: torch.Tensor
    next_value: torch.Tensor
    env_reward: torch.Tensor
    episode_start: torch.Tensor
    info: dict[str, torch.Tensor] = field(default_factory=dict)
    episodes: list[Any] = field(default_factory=list)

    @property
    def num_steps(self) -> int:
        return self.logprobs.shape[0]

    @property
    def num_envs(self) -> int:
        return self.logprobs.shape[1]

    def window(self, start: int, length: int) -> Rollout:
        """Rows ``[start, start + length)``, bootstrapped at the window's end with V(s_end).

        Example:
            >>> T, N = 4, 1
            >>> z = torch.zeros(T, N)
            >>> values = torch.arange(T, dtype=torch.float32).reshape(T, N, 1)
            >>> ro = Rollout(z[..., None], z[..., None], z[..., None], z, values, z.bool(),
            ...              z.bool(), z[..., None], torch.full((N, 1), 9.0), z, z.bool())
            >>> part = ro.window(1, 2)
            >>> part.num_steps, part.next_value.item()
            (2, 3.0)
        """
        end = start + length
        rows = {
            f.name: getattr(self, f.name)[start:end]
            for f in fields(self)
            if f.name not in ("next_value", "info", "episodes")
        }
        next_value = self.values[end] if end < self.num_steps else self.next_value
        info = {key: value[start:end] for key, value in self.info.items()}
        return Rollout(**rows, next_value=next_value, info=info)
