"""Recording whole episodes from a Gymnasium vector env, under every autoreset mode.

Per step and per sub-env the recorder keeps what ν can reduce: ``obs`` (s_t, the observation
the action was taken in), ``action``, ``reward`` (the env's own), ``terminated``,
``truncated`` and the ``info.<key>`` fields the metric reads.

Autoreset (Gymnasium 1.x, ``env.metadata["autoreset_mode"]``):

- NEXT_STEP (the default): the step *after* an episode ends is a fake transition s_T → s_0
  with reward 0 and the action ignored — masked out using the previous step's done flags.
- SAME_STEP: the returned observation is already s_0 of the next episode; the true final
  observation is ``info["final_obs"][i]`` and the final step's info is ``info["final_info"]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode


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
    def action(self) -> np.ndarray:
        return self.fields["action"]


def _scalarize(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return float(value)
    return value


@dataclass
class _Open:
    obs: list = field(default_factory=list)
    action: list = field(default_factory=list)
    reward: list = field(default_factory=list)
    terminated: list = field(default_factory=list)
    truncated: list = field(default_factory=list)
    info: dict[str, list] = field(default_factory=dict)


def autoreset_mode(env: Any) -> AutoresetMode:
    """The autoreset mode of a vector env (NEXT_STEP when it does not say)."""
    mode = getattr(env, "metadata", {}).get("autoreset_mode", AutoresetMode.NEXT_STEP)
    return AutoresetMode(mode) if not isinstance(mode, AutoresetMode) else mode


class EpisodeRecorder:
    """Cuts a vector env's stream of steps into whole :class:`Trajectory` objects.

    ``info_keys``: the info fields to keep (``None``: every numeric one).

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
        self._open = [_Open() for _ in range(num_envs)]
        self._obs: np.ndarray | None = None
        self._was_done = np.zeros(num_envs, dtype=bool)
        self.steps = 0  # vector steps recorded since start()

    def start(self, obs: np.ndarray) -> None:
        """Begin recording after ``envs.reset()``; partial episodes are discarded."""
        self._obs = np.array(obs, copy=True)
        self._open = [_Open() for _ in range(self.num_envs)]
        self._was_done[:] = False
        self.steps = 0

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
        assert self._obs is not None, "call start(obs) after reset first"
        finished: list[Trajectory] = []
        final_obs = infos.get("final_obs") if self.mode == AutoresetMode.SAME_STEP else None
        final_info = infos.get("final_info", {}) if self.mode == AutoresetMode.SAME_STEP else {}
        for i in range(self.num_envs):
            if self.mode == AutoresetMode.NEXT_STEP and self._was_done[i]:
                continue  # the fake s_T → s_0 reset transition
            done = bool(terminated[i] or truncated[i])
            ep = self._open[i]
            ep.obs.append(self._obs[i])
            ep.action.append(np.asarray(actions[i]))
            ep.reward.append(float(rewards[i]))
            ep.terminated.append(float(terminated[i]))
            ep.truncated.append(float(truncated[i]))
            step_info = final_info if (done and self.mode == AutoresetMode.SAME_STEP) else infos
            self._record_info(ep, step_info, i)
            if done:
                last = final_obs[i] if final_obs is not None else next_obs[i]
                traj = self._close(ep, np.asarray(last))
                traj.env, traj.end_step = i, self.steps
                finished.append(traj)
                self._open[i] = _Open()
        self.steps += 1
        self._was_done = np.logical_or(terminated, truncated)
        self._obs = np.array(next_obs, copy=True)
        return finished

    def _record_info(self, ep: _Open, infos: Mapping[str, Any], i: int) -> None:
        keys = (
            self.info_keys
            if self.info_keys is not None
            else [
                k for k in infos if not k.startswith("_") and k not in ("final_obs", "final_info")
            ]
        )
        for key in keys:
            if key not in infos:
                ep.info.setdefault(key, []).append(None)
                continue
            mask = infos.get(f"_{key}")
            value = infos[key][i] if (mask is None or mask[i]) else None
            if isinstance(value, dict) or (isinstance(value, np.ndarray) and value.dtype == object):
                continue
            ep.info.setdefault(key, []).append(_scalarize(value))

    @staticmethod
    def _close(ep: _Open, final_obs: np.ndarray) -> Trajectory:
        fields = {
            "obs": np.asarray(ep.obs, dtype=np.float32),
            "action": np.asarray(ep.action, dtype=np.float32),
            "reward": np.asarray(ep.reward, dtype=np.float64),
            "terminated": np.asarray(ep.terminated, dtype=np.float64),
            "truncated": np.asarray(ep.truncated, dtype=np.float64),
        }
        for key, values in ep.info.items():
            if any(v is None for v in values):
                continue  # absent at some step: a component reading it reports it missing
            try:
                fields[f"info.{key}"] = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError):
                continue  # non-numeric info (strings, objects) cannot be reduced
        return Trajectory(fields, final_obs.astype(np.float32))
