"""Recording whole episodes from a Gymnasium vector env, under every autoreset mode.

Per step and per sub-env the recorder keeps what ν can reduce: ``obs`` (s_t, the observation
the action was taken in), ``next_obs`` (s_{t+1}, the observation the step returned; its last
row is the true final observation s_T under either autoreset mode), ``action``, ``reward`` (the
env's own: ``(T,)``, or ``(T, k)`` for a vector-reward env — see
:mod:`metricwrap.envs.vector_reward`), ``terminated``, ``truncated`` and the ``info.<key>``
fields the metric reads.

The recorder writes each vector step as one row of preallocated ``(rows, N, ...)`` arrays (one
array write per field, whatever N) and slices an episode out when it ends: no per-env, per-field
Python work per step.

Autoreset (Gymnasium 1.x, ``env.metadata["autoreset_mode"]``):

- NEXT_STEP (the default): the step *after* an episode ends is a fake transition s_T → s_0
  with reward 0 and the action ignored — masked out using the previous step's done flags.
- SAME_STEP: the returned observation is already s_0 of the next episode; the true final
  observation is ``info["final_obs"][i]`` and the final step's info is ``info["final_info"]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ..envs.vector_reward import VECTOR_REWARD


@dataclass
class Trajectory:
    """One finished episode. ``fields`` maps field names to ``(T, ...)`` arrays."""

    fields: dict[str, np.ndarray]
    final_obs: np.ndarray
    nu: np.ndarray | None = None  # ν(η), shape (D,), set once the metric evaluated it
    env: int = -1  # the sub-env that played it
    end_step: int = -1  # the recorder's step count at its last step

    @property
    def length(self) -> int:
        return len(self.fields["reward"])

    @property
    def obs(self) -> np.ndarray:
        return self.fields["obs"]

    @property
    def next_obs(self) -> np.ndarray:
        return self.fields["next_obs"]

    @property
    def action(self) -> np.ndarray:
        return self.fields["action"]


def autoreset_mode(env: Any) -> AutoresetMode:
    """The autoreset mode of a vector env (NEXT_STEP when it does not say)."""
    mode = getattr(env, "metadata", {}).get("autoreset_mode", AutoresetMode.NEXT_STEP)
    return AutoresetMode(mode) if not isinstance(mode, AutoresetMode) else mode


class EpisodeRecorder:
    """Cuts a vector env's stream of steps into whole :class:`Trajectory` objects.

    ``info_keys``: the info fields to keep (``None``: every numeric one). An info field that is
    absent (or not numeric) at some step of an episode is left out of that episode, so that a
    component reading it reports it missing.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> envs = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2)
        >>> rec = EpisodeRecorder(2, info_keys=set(), mode=autoreset_mode(envs))
        >>> obs, _ = envs.reset(seed=0); rec.start(obs)
        >>> done = []
        >>> while not done:
        ...     act = envs.action_space.sample()
        ...     nxt, r, term, trunc, info = envs.step(act)
        ...     done += rec.add(act, nxt, r, term, trunc, info)
        >>> done[0].length == len(done[0].obs) > 0
        True
    """

    def __init__(self, num_envs: int, info_keys: set[str] | None, mode: AutoresetMode):
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset mode DISABLED is not supported: use NEXT_STEP or SAME_STEP")
        self.num_envs, self.info_keys, self.mode = num_envs, info_keys, mode
        # where an episode that ends now lets the next one start: the next row (SAME_STEP), or
        # the one after the fake reset transition (NEXT_STEP)
        self._restart_offset = 1 if mode == AutoresetMode.SAME_STEP else 2
        self._rows = 0  # capacity in rows; buffers are allocated at the first step
        self.steps = 0  # vector steps recorded since start()

    def start(self, obs: np.ndarray) -> None:
        """Begin recording after ``envs.reset()``; partial episodes are discarded."""
        obs = np.asarray(obs, dtype=np.float32)
        if self._rows == 0 or self._obs.shape[2:] != obs.shape[1:]:
            self._obs = np.empty((64, *obs.shape), np.float32)
            self._rows = 0  # the other buffers follow the first step's shapes
        self._obs[0] = obs
        self._row = 0  # the row the next step writes
        self._begin = np.zeros(self.num_envs, dtype=np.int64)  # each open episode's first row
        self.steps = 0

    def _allocate(self, actions: np.ndarray, keys: list[str], reward_dim: int | None) -> None:
        rows, n = self._obs.shape[0], self.num_envs
        self._action = np.empty((rows, *actions.shape), np.float32)
        # a vector reward (info["vector_reward"], see metricwrap.envs.vector_reward): (rows, N, k)
        shape = (rows, n) if reward_dim is None else (rows, n, reward_dim)
        self._reward = np.empty(shape, np.float64)
        self._terminated = np.empty((rows, n), np.float64)
        self._truncated = np.empty((rows, n), np.float64)
        self._info = {k: np.empty((rows, n), np.float64) for k in keys}
        self._valid = {k: np.zeros((rows, n), bool) for k in keys}
        self._rows = rows

    def _make_room(self) -> None:
        """Before writing row r and s_{t+1} at r + 1: drop the rows no open episode needs,
        then grow if an episode still fills the buffer."""
        first = int(self._begin.min())
        if first > 0:
            keep = slice(first, self._row + 1)
            for buf in self._buffers():
                buf[: self._row + 1 - first] = buf[keep]
            self._row -= first
            self._begin -= first
        if self._row + 1 >= self._obs.shape[0]:
            for name, buf in self._named_buffers():
                grown = np.empty((2 * buf.shape[0], *buf.shape[1:]), buf.dtype)
                grown[: buf.shape[0]] = buf
                self._set_buffer(name, grown)
            self._rows = self._obs.shape[0]

    def _named_buffers(self) -> list[tuple[str, np.ndarray]]:
        out = [("obs", self._obs)]
        if self._rows:
            out += [("action", self._action), ("reward", self._reward)]
            out += [("terminated", self._terminated), ("truncated", self._truncated)]
            out += [(f"info.{k}", v) for k, v in self._info.items()]
            out += [(f"valid.{k}", v) for k, v in self._valid.items()]
        return out

    def _buffers(self) -> list[np.ndarray]:
        return [buf for _, buf in self._named_buffers()]

    def _set_buffer(self, name: str, buf: np.ndarray) -> None:
        kind, _, key = name.partition(".")
        if kind == "info":
            self._info[key] = buf
        elif kind == "valid":
            self._valid[key] = buf
        else:
            setattr(self, f"_{name}", buf)

    def _keys(self, infos: Mapping[str, Any]) -> list[str]:
        if self.info_keys is not None:
            return sorted(self.info_keys)
        skip = ("final_obs", "final_info", VECTOR_REWARD, "reward_weights")
        return [k for k in infos if not k.startswith("_") and k not in skip]

    def _reward_row(self, rewards: np.ndarray, infos: Mapping[str, Any], done: np.ndarray):
        """The row of the reward field: the env's rewards, or its reward vectors ``(N, k)``
        from ``info["vector_reward"]`` (under SAME_STEP a final step's from ``final_info``; a
        sub-env without one — NEXT_STEP's fake reset transition — gets zeros)."""
        if self._reward.ndim == 2:
            return rewards
        row = np.zeros(self._reward.shape[1:], np.float64)
        final = infos.get("final_info", {}) if self.mode == AutoresetMode.SAME_STEP else {}
        for source, rows in ((infos, ~done if final else None), (final, done)):
            if VECTOR_REWARD not in source:
                continue
            present = np.asarray(source.get(f"_{VECTOR_REWARD}", np.ones(self.num_envs, bool)))
            if rows is not None:
                present = present & rows
            values = np.asarray(source[VECTOR_REWARD], dtype=np.float64)
            row[present] = values.reshape(self.num_envs, -1)[present]
        return row

    def add(
        self,
        actions: np.ndarray,
        next_obs: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        infos: Mapping[str, Any],
    ) -> list[Trajectory]:
        """Record one vector step; return the episodes that finished at it."""
        actions = np.asarray(actions)
        if self._rows == 0:
            # under SAME_STEP an episode that ends at its first step leaves its step's info
            # (the reward vector included) in final_info only
            final = infos.get("final_info", {}) if self.mode == AutoresetMode.SAME_STEP else {}
            vector = infos.get(VECTOR_REWARD, final.get(VECTOR_REWARD))
            dim = None if vector is None else int(np.shape(vector)[-1])
            self._allocate(actions, self._keys({**final, **infos}), dim)
        elif self.info_keys is None:
            for key in self._keys(infos):
                if key not in self._info:  # a key seen for the first time: absent before
                    self._info[key] = np.empty((self._rows, self.num_envs), np.float64)
                    self._valid[key] = np.zeros((self._rows, self.num_envs), bool)
        if self._row + 1 >= self._rows:
            self._make_room()
        r = self._row
        self._action[r] = actions
        done = np.logical_or(terminated, truncated) & (self._begin <= r)
        self._reward[r] = self._reward_row(rewards, infos, done)
        self._terminated[r] = terminated
        self._truncated[r] = truncated
        final_info = infos.get("final_info", {}) if self.mode == AutoresetMode.SAME_STEP else {}
        for key, column in self._info.items():
            self._record_info(key, column, self._valid[key], r, infos, final_info, done)
        self._obs[r + 1] = next_obs
        finished: list[Trajectory] = []
        if done.any():
            final_obs = infos.get("final_obs") if self.mode == AutoresetMode.SAME_STEP else None
            for i in np.flatnonzero(done):
                last = final_obs[i] if final_obs is not None else next_obs[i]
                traj = self._close(i, int(self._begin[i]), r, np.asarray(last))
                traj.env, traj.end_step = int(i), self.steps
                finished.append(traj)
            self._begin[done] = r + self._restart_offset
        self._row = r + 1
        self.steps += 1
        return finished

    def _record_info(
        self,
        key: str,
        column: np.ndarray,
        valid: np.ndarray,
        r: int,
        infos: Mapping[str, Any],
        final_info: Mapping[str, Any],
        done: np.ndarray,
    ) -> None:
        """Row r of one info field: this step's value where present and numeric; under
        SAME_STEP the final step of an episode reads ``info["final_info"]``."""
        valid[r] = False
        for source, rows in ((infos, ~done if final_info else None), (final_info, done)):
            if key not in source or (rows is not None and not rows.any()):
                continue
            try:
                value = np.asarray(source[key], dtype=np.float64)
            except (TypeError, ValueError):
                continue  # non-numeric info (strings, objects) cannot be reduced
            if value.shape != (self.num_envs,):
                continue  # per-env vectors, dicts: not a scalar field
            mask = source.get(f"_{key}")
            present = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
            if rows is not None:
                present = present & rows
            column[r, present] = value[present]
            valid[r] |= present

    def _close(self, i: int, first: int, last: int, final_obs: np.ndarray) -> Trajectory:
        span = slice(first, last + 1)
        # s_{t+1} for t = first..last: the obs rows one further on, whose last one is s_T under
        # NEXT_STEP but already s_0 of the next episode under SAME_STEP — the true s_T replaces it
        next_obs = self._obs[first + 1 : last + 2, i].copy()
        next_obs[-1] = final_obs
        fields = {
            "obs": self._obs[span, i].copy(),
            "next_obs": next_obs,
            "action": self._action[span, i].copy(),
            "reward": self._reward[span, i].copy(),
            "terminated": self._terminated[span, i].copy(),
            "truncated": self._truncated[span, i].copy(),
        }
        for key, column in self._info.items():
            if self._valid[key][span, i].all():  # absent at some step: left out
                fields[f"info.{key}"] = column[span, i].copy()
        return Trajectory(fields, final_obs.astype(np.float32))


_MISSING = object()  # an info field a step did not report


class StepRecorder:
    """Records one env's episodes, step by step, for the single-env wrapper: per step a few
    list appends (copies of the observation and action, the env's reward and flags, the info
    fields ν reads), stacked into arrays once, when the episode ends. The episode it returns
    is field for field what :class:`EpisodeRecorder` gives for one env under NEXT_STEP, at a
    fraction of its per-step cost (no per-field array writes).

    An episode begins at :meth:`start` (after ``env.reset()``). A step taken after an
    episode's end without a reset is read as NEXT_STEP's reset transition (not recorded, its
    observation the next episode's s_0), as :class:`EpisodeRecorder` reads it.

    Example:
        >>> import gymnasium as gym
        >>> env = gym.make("CartPole-v1")
        >>> rec = StepRecorder(info_keys=set())
        >>> obs, _ = env.reset(seed=0); rec.start(obs)
        >>> done = None
        >>> while done is None:
        ...     obs, r, term, trunc, info = env.step(env.action_space.sample())
        ...     done = rec.add(0, obs, r, term, trunc, info)
        >>> done.length == len(done.obs) == len(done.next_obs) > 0
        True
    """

    def __init__(self, info_keys: set[str] | None):
        self.info_keys = None if info_keys is None else sorted(info_keys)
        self._vector = None  # is the reward field info["vector_reward"]? (set at the first step)
        self._open = False

    def start(self, obs: np.ndarray) -> None:
        """Begin an episode at s_0 = ``obs`` (a partial episode in progress is dropped)."""
        self.steps = 0  # steps since start() (a finished episode's end_step counts in them)
        self._begin(obs)

    def _begin(self, obs: np.ndarray) -> None:
        self._obs = [np.array(obs, dtype=np.float32)]
        self._action: list[np.ndarray] = []
        self._reward: list[Any] = []
        self._terminated: list[bool] = []
        self._truncated: list[bool] = []
        self._info: list[Any] = []  # per step: a tuple of the keys' values, or the info dict
        self._open: bool | None = True  # None: an episode ended, no reset since

    def add(
        self,
        action: Any,
        next_obs: np.ndarray,
        reward: float,
        terminated: bool,
        truncated: bool,
        info: Mapping[str, Any],
        owned: bool = False,
    ) -> Trajectory | None:
        """Record one step; return the episode if it finished at it. ``owned``: ``next_obs``
        is a float32 array of the caller's that nothing will change, kept as it is (else
        copied)."""
        if not self._open:
            if self._open is None:  # the step after an end: NEXT_STEP's reset transition
                self._begin(next_obs)
                self.steps += 1
            return None
        self.steps += 1
        if self._vector is None:
            vector = info.get(VECTOR_REWARD)
            self._vector = vector is not None
            self._reward_dim = None if vector is None else int(np.shape(vector)[-1])
        self._action.append(np.array(action, dtype=np.float32))
        self._obs.append(next_obs if owned else np.array(next_obs, dtype=np.float32))
        self._reward.append(info.get(VECTOR_REWARD) if self._vector else reward)
        self._terminated.append(terminated)
        self._truncated.append(truncated)
        keys = self.info_keys
        if keys is None:
            self._info.append(dict(info))
        else:
            self._info.append(tuple([info.get(k, _MISSING) for k in keys]))
        if not (terminated or truncated):
            return None
        self._open = None
        return self._close()

    def _close(self) -> Trajectory:
        fields = {
            "obs": np.stack(self._obs[:-1]),
            "next_obs": np.stack(self._obs[1:]),
            "action": np.stack(self._action),
            "reward": self._rewards(),
            "terminated": np.asarray(self._terminated, np.float64),
            "truncated": np.asarray(self._truncated, np.float64),
        }
        for key, values in self._columns():
            if any(v is _MISSING for v in values):
                continue  # absent at some step: left out
            try:
                column = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError):
                continue  # non-numeric info (strings, objects) cannot be reduced
            if column.shape == (len(values),):  # per-step vectors, dicts: not a scalar field
                fields[f"info.{key}"] = column
        return Trajectory(fields, self._obs[-1].copy(), env=0, end_step=self.steps - 1)

    def _rewards(self) -> np.ndarray:
        """The env's rewards ``(T,)``, or its reward vectors ``(T, k)`` (zeros at a step
        without one)."""
        if not self._vector:
            return np.asarray(self._reward, np.float64)
        zero = np.zeros(self._reward_dim, np.float64)
        rows = [zero if v is None else np.asarray(v, np.float64).reshape(-1) for v in self._reward]
        return np.stack(rows)

    def _columns(self) -> list[tuple[str, list[Any]]]:
        if self.info_keys is not None:
            return [(k, [step[i] for step in self._info]) for i, k in enumerate(self.info_keys)]
        skip = ("final_obs", "final_info", VECTOR_REWARD, "reward_weights")
        keys = sorted({k for step in self._info for k in step})
        keys = [k for k in keys if not k.startswith("_") and k not in skip]
        return [(k, [step.get(k, _MISSING) for step in self._info]) for k in keys]
