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

    def state_dict(self) -> dict[str, Any]:
        """Its tensors (episodes are not kept: a checkpoint holds them in 𝔅)."""
        state: dict[str, Any] = {
            f.name: getattr(self, f.name) for f in fields(self) if f.name != "episodes"
        }
        state["info"] = dict(self.info)
        return state

    @staticmethod
    def from_state_dict(state: dict[str, Any]) -> Rollout:
        return Rollout(**{k: (dict(v) if k == "info" else v) for k, v in state.items()})

    @staticmethod
    def concat(parts: list[Rollout]) -> Rollout:
        """Rollouts of one policy on N envs each, one after the other along time.

        Each part but the last ends where its runner stood; an env whose episode was still
        running there is cut as a time-limit truncation, bootstrapped with the part's own
        ``next_value`` (V of the observation it stopped at), so that GAE never carries a return
        across the seam. The next part's first observation is marked an episode start when it
        is one (a fresh reset always is). Episodes are kept in order.

        Example:
            >>> T, N = 2, 1
            >>> z = torch.zeros(T, N)
            >>> values = torch.ones(T, N, 1)
            >>> a = Rollout(z[..., None], z[..., None], z[..., None], z, values, z.bool(),
            ...             z.bool(), z[..., None], torch.full((N, 1), 7.0), z, z.bool())
            >>> both = Rollout.concat([a, a])
            >>> both.num_steps, both.truncated[:, 0].tolist(), both.bootstrap_values[1].item()
            (4, [False, True, False, False], 7.0)
        """
        if len(parts) == 1:
            return parts[0]
        kept = ("next_value", "info", "episodes")
        names = [f.name for f in fields(Rollout) if f.name not in kept]
        columns: dict[str, list[torch.Tensor]] = {name: [] for name in names}
        for k, part in enumerate(parts):
            rows = {name: getattr(part, name) for name in names}
            if k < len(parts) - 1:
                open_end = ~(part.terminated[-1] | part.truncated[-1])
                if open_end.any():
                    truncated = part.truncated.clone()
                    truncated[-1] |= open_end
                    bootstrap = part.bootstrap_values.clone()
                    bootstrap[-1][open_end] = part.next_value[open_end]
                    rows["truncated"], rows["bootstrap_values"] = truncated, bootstrap
            for name in names:
                columns[name].append(rows[name])
        keys = set(parts[0].info).intersection(*(p.info for p in parts[1:]))
        return Rollout(
            **{name: torch.cat(value) for name, value in columns.items()},
            next_value=parts[-1].next_value,
            info={key: torch.cat([p.info[key] for p in parts]) for key in sorted(keys)},
            episodes=[e for p in parts for e in p.episodes],
        )
