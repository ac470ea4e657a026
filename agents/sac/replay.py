"""SAC's replay of transitions: what a reward source reads, so that rewards are taken at update
time.

A transition keeps the fields a :class:`~metricwrap.reward.source.RewardSource` reads from a
rollout — s_t, the action as the env received it, the env's own reward, ``terminated``,
``truncated`` and the per-step ``info`` fields the runner returns (the source's ``info_keys``)
— plus what the critics need: the policy's action in [−1, 1] and the true s_{t+1}. No reward is
stored: a sampled batch is shown to the source as a rollout of B steps of one env
(:meth:`TransitionReplay.rollout`), so a refit of r_ψ re-labels every stored transition.

Storage is a ring over vector steps, ``(rows, N, ...)`` tensors written through numpy views
(no torch call per step); the flat index of transition (row, env) is ``row · N + env``.

Ĵ needs whole episodes: the replay notes each episode that finished with every one of its steps
recorded here, as (env, rows written when it ended, length), the latest `episodes_kept` of them.
An episode whose steps were partly taken by another agent on the same runner (a candidate) is
not noted.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..rollout import Rollout

if TYPE_CHECKING:
    from ...data.runner import StepResult


class TransitionReplay:
    """A ring of ``capacity`` transitions (rounded up to whole vector steps), allocated at the
    first `add`.

    Example:
        >>> from metricwrap.data.runner import StepResult
        >>> rep = TransitionReplay(capacity=4, episodes_kept=2)
        >>> z, f = np.zeros((1, 2), np.float32), np.zeros(1, bool)
        >>> for t in range(6):
        ...     res = StepResult(z + t + 1, z + t + 1, np.float32([t]), f, f)
        ...     rep.add(z + t, z, z, res, f)
        >>> len(rep), rep.rollout(torch.tensor([0, 3])).env_reward.ravel().tolist()
        (4, [4.0, 3.0])
    """

    def __init__(self, capacity: int, episodes_kept: int):
        self.capacity, self.episodes_kept = int(capacity), int(episodes_kept)
        self._clear()

    def _clear(self) -> None:
        self.num_envs = 0  # set at the first add
        self.rows = 0  # ring length in vector steps
        self.written = 0  # vector steps written since the start
        self.columns: dict[str, torch.Tensor] = {}  # name -> (rows, N, ...)
        self.info_keys: tuple[str, ...] = ()
        self._views: dict[str, np.ndarray] = {}
        self.run_length = np.zeros(0, np.int64)  # steps of each env's open episode held here
        self.episodes = torch.zeros(0, 3, dtype=torch.long)  # (env, written at end, length)

    def __len__(self) -> int:
        """Transitions held."""
        return min(self.written, self.rows) * self.num_envs

    # ---- writing --------------------------------------------------------------------------

    def _allocate(
        self, obs: np.ndarray, action: np.ndarray, env_action: np.ndarray, info: dict
    ) -> None:
        n = obs.shape[0]
        self.num_envs, self.rows = n, max(1, math.ceil(self.capacity / n))
        shapes: dict[str, tuple[tuple[int, ...], torch.dtype]] = {
            "obs": (obs.shape[1:], torch.float32),
            "next_obs": (obs.shape[1:], torch.float32),
            "action": (action.shape[1:], torch.float32),
            "env_action": (env_action.shape[1:], torch.float32),
            "env_reward": ((), torch.float32),
            "terminated": ((), torch.bool),
            "truncated": ((), torch.bool),
        }
        self.info_keys = tuple(sorted(info))
        for key in self.info_keys:
            shapes[f"info.{key}"] = (np.shape(info[key])[1:], torch.float64)
        # torch.empty touches no page: a 10⁶ buffer costs memory only as it fills
        self.columns = {k: torch.empty((self.rows, n, *s), dtype=d) for k, (s, d) in shapes.items()}
        self._views = {k: v.numpy() for k, v in self.columns.items()}
        self.run_length = np.zeros(n, np.int64)

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        env_action: np.ndarray,
        result: StepResult,
        episode_start: np.ndarray,
    ) -> None:
        """One vector step: s_t ``(N, obs_dim)``, the policy's action in [−1, 1] and the env's
        ``(N, A)``, what the runner returned, and which envs began an episode at s_t."""
        if self.rows == 0:
            self._allocate(obs, action, env_action, result.info)
        if obs.shape[0] != self.num_envs:
            raise ValueError(f"the replay holds {self.num_envs} envs a step; got {obs.shape[0]}")
        r, v = self.written % self.rows, self._views
        v["obs"][r] = obs
        v["next_obs"][r] = result.final_obs  # the true s_{t+1}, also where an episode ended
        v["action"][r] = action
        v["env_action"][r] = env_action
        v["env_reward"][r] = result.reward
        v["terminated"][r] = result.terminated
        v["truncated"][r] = result.truncated
        for key in self.info_keys:
            v[f"info.{key}"][r] = result.info[key]
        self.written += 1
        self.run_length[episode_start] = 0
        self.run_length += 1
        whole = [
            (ep.env, self.written, ep.length)
            for ep in result.episodes
            if self.run_length[ep.env] == ep.length  # every step of it recorded here
        ]
        if whole:
            rows = torch.tensor(whole, dtype=torch.long)
            self.episodes = torch.cat([self.episodes, rows])[-self.episodes_kept :]

    # ---- reading --------------------------------------------------------------------------

    def sample(self, batch_size: int, generator: torch.Generator) -> torch.Tensor:
        """``(B,)`` flat indices, uniform with replacement over the transitions held."""
        return torch.randint(len(self), (batch_size,), generator=generator)

    def gather(self, index: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every column at flat indices ``(B,)``: ``(B, ...)`` tensors."""
        return {
            k: col.view(-1, *col.shape[2:]).index_select(0, index)
            for k, col in self.columns.items()
        }

    def rollout(self, index: torch.Tensor, rows: dict[str, torch.Tensor] | None = None) -> Rollout:
        """The transitions at ``index`` ``(B,)`` as a rollout of B steps of one env: what a reward
        source's batched ``rollout`` reads (obs, env_actions, env_reward, terminated,
        truncated, info; the policy's fields are zeros, ``episodes`` empty)."""
        g = self.gather(index) if rows is None else rows
        b = index.shape[0]
        zeros = torch.zeros(b, 1)
        return Rollout(
            obs=g["obs"][:, None],
            actions=g["env_action"][:, None],
            env_actions=g["env_action"][:, None],
            logprobs=zeros,
            values=zeros[..., None],
            terminated=g["terminated"][:, None],
            truncated=g["truncated"][:, None],
            bootstrap_values=zeros[..., None],
            next_value=torch.zeros(1, 1),
            env_reward=g["env_reward"][:, None],
            episode_start=torch.zeros(b, 1, dtype=torch.bool),
            info={k: g[f"info.{k}"][:, None] for k in self.info_keys},
        )

    def recent_episodes(self) -> list[torch.Tensor]:
        """The flat indices ``(T_u,)``, in time order, of each noted episode still held whole."""
        out = []
        for env, end, length in self.episodes.tolist():
            if self.written - end + length > self.rows:
                continue  # its first steps were overwritten
            rows = torch.arange(end - length, end) % self.rows
            out.append(rows * self.num_envs + env)
        return out

    def newest(self, count: int) -> torch.Tensor:
        """Flat indices of the transitions of the newest ``count`` vector steps held."""
        held = min(self.written, self.rows)
        rows = torch.arange(self.written - min(count, held), self.written) % self.rows
        return (rows[:, None] * self.num_envs + torch.arange(self.num_envs)).reshape(-1)

    # ---- checkpoints ----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """The rows held (copies: a slice would save the whole preallocated storage), the ring
        position and the episode notes."""
        held = min(self.written, self.rows)
        return {
            "capacity": self.capacity,
            "num_envs": self.num_envs,
            "written": self.written,
            "info_keys": list(self.info_keys),
            "columns": {k: v[:held].clone() for k, v in self.columns.items()},
            "run_length": torch.from_numpy(self.run_length.copy()),
            "episodes": self.episodes.clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"the checkpoint's replay holds {state['capacity']} transitions; this agent's "
                f"buffer_size is {self.capacity}"
            )
        self._clear()
        n = int(state["num_envs"])
        if n:
            self.num_envs, self.rows = n, max(1, math.ceil(self.capacity / n))
            self.info_keys = tuple(state["info_keys"])
            self.columns = {}
            for k, held in state["columns"].items():
                col = torch.empty((self.rows, *held.shape[1:]), dtype=held.dtype)
                col[: held.shape[0]] = held
                self.columns[k] = col
            self._views = {k: v.numpy() for k, v in self.columns.items()}
        self.written = int(state["written"])
        self.run_length = state["run_length"].numpy().copy()
        self.episodes = state["episodes"].clone()
