"""The env runner: steps a vector env for an agent, records whole episodes, counts every step.

The agent sees **same-step** autoreset semantics (the runner builds on envs made with
``AutoresetMode.SAME_STEP``): after a step, ``runner.obs`` already holds s_0 of the next
episode where one ended, and ``StepResult.final_obs`` the true s_{t+1}. Every env step is
counted under a *phase* (``random``, ``train``, ``candidate``, ``select``, ``eval``) so that
sample efficiency is reported on all the steps the method used.

The runner knows nothing of rewards: each :class:`StepResult` carries the env's own reward, the
per-step info fields a reward source asked for (``step_info_keys``) and the episodes that
finished at that step — whoever steps the runner gets them back in the return value.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from ..errors import RunError
from .trajectory import EpisodeRecorder, Trajectory, autoreset_mode

#: phases whose steps the method itself uses (periodic evaluation is a measurement)
METHOD_PHASES = ("random", "train", "candidate", "select")


class StepCounter(Counter):
    """Env steps by phase."""

    @property
    def method(self) -> int:
        """Every step the method used: random fill, training and candidate rollouts, candidate
        evaluations and new buffer trajectories — the x-axis of every learning curve."""
        return sum(self[p] for p in METHOD_PHASES)

    @property
    def total(self) -> int:
        return sum(self.values())


@dataclass
class StepResult:
    """One vector step, N sub-envs."""

    next_obs: np.ndarray  # (N, obs_dim) == runner.obs after the step
    final_obs: np.ndarray  # (N, obs_dim) the true s_{t+1}
    reward: np.ndarray  # (N,) float32, the env's own reward
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool
    info: dict[str, np.ndarray] = field(default_factory=dict)  # step_info_keys → (N,) float64
    episodes: list[Trajectory] = field(default_factory=list)  # finished at this step


class EnvRunner:
    """Steps ``envs`` (SAME_STEP autoreset) and records whole episodes.

    ``info_keys``: the info fields recorded into episodes (what the metric reads); ``None``
    keeps all. ``step_info_keys``: info fields returned per step in ``StepResult.info`` (what a
    per-step reward reads), the final step's value taken from ``info["final_info"]``.
    """

    def __init__(
        self,
        envs: VectorEnv,
        counter: StepCounter,
        info_keys: set[str] | None,
        step_info_keys: frozenset[str] = frozenset(),
    ):
        if autoreset_mode(envs) != AutoresetMode.SAME_STEP:
            raise ValueError("EnvRunner needs envs built with autoreset_mode=SAME_STEP")
        self.envs, self.counter = envs, counter
        self.step_info_keys = frozenset(step_info_keys)
        keys = None if info_keys is None else set(info_keys) | self.step_info_keys
        self.recorder = EpisodeRecorder(envs.num_envs, keys, AutoresetMode.SAME_STEP)
        self.num_envs = envs.num_envs
        self.single_observation_space = envs.single_observation_space
        self.single_action_space = envs.single_action_space
        self.obs: np.ndarray = np.zeros(0)
        self.episode_start = np.ones(self.num_envs, dtype=bool)  # obs begins an episode
        spec = envs.spec  # for messages: which env, at which step, in which episode
        self.env_id = spec.id if spec is not None else type(envs).__name__
        self.episodes = np.zeros(self.num_envs, dtype=np.int64)  # finished, per sub-env
        self._vector_steps = 0  # vector steps taken by this runner, for messages

    @property
    def steps(self) -> int:
        """Vector steps since the last reset (a finished episode's ``end_step`` counts in
        these)."""
        return self.recorder.steps

    def reset(self, seed: int) -> np.ndarray:
        """Reset every sub-env (partial episodes are discarded) with a derived seed."""
        try:
            obs, _ = self.envs.reset(seed=seed)
        except Exception as err:  # noqa: BLE001 - the env's own code: a user error, located
            raise RunError(f"{self._where()}: reset() raised {type(err).__name__}: {err}") from err
        self.envs.action_space.seed(seed)
        self.obs = self._checked(obs, "reset")
        self.recorder.start(self.obs)
        self.episode_start = np.ones(self.num_envs, dtype=bool)
        return self.obs

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        try:
            next_obs, reward, term, trunc, info = self.envs.step(actions)
        except Exception as err:  # noqa: BLE001 - the env's own code: a user error, located
            raise RunError(f"{self._where()}: step() raised {type(err).__name__}: {err}") from err
        self._vector_steps += 1
        self.counter[phase] += self.num_envs
        next_obs = self._checked(next_obs, "step")
        done = np.logical_or(term, trunc)
        final_obs = next_obs
        if done.any():
            final_obs = next_obs.copy()
            for i in np.flatnonzero(done):
                final_obs[i] = info["final_obs"][i]
            final_obs = self._checked(final_obs, "step (final observation)")
        episodes = self.recorder.add(actions, next_obs, reward, term, trunc, info)
        self.obs = next_obs
        self.episode_start = done
        self.episodes += done
        return StepResult(
            next_obs,
            final_obs,
            np.asarray(reward, dtype=np.float32),
            np.asarray(term, dtype=bool),
            np.asarray(trunc, dtype=bool),
            step_info(info, self.step_info_keys, self.num_envs, done)
            if self.step_info_keys
            else {},
            episodes,
        )

    def _where(self, sub_env: int | None = None) -> str:
        """ "env X, step t, episode k" — the step counted per sub-env, the episode 1-based."""
        if sub_env is None and self.num_envs == 1:
            sub_env = 0
        if sub_env is None:
            episodes = ", ".join(str(e + 1) for e in self.episodes)
            return f"env {self.env_id}, vector step {self._vector_steps + 1}, episodes {episodes}"
        where = f"env {self.env_id}" + (f" (sub-env {sub_env})" if self.num_envs > 1 else "")
        return f"{where}, step {self._vector_steps + 1}, episode {self.episodes[sub_env] + 1}"

    def _checked(self, obs: np.ndarray, where: str) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if not np.isfinite(obs).all():
            bad = np.argwhere(~np.isfinite(obs))
            raise RunError(
                f"{self._where(int(bad[0][0]) if obs.ndim > 1 else None)}: the env returned a "
                f"non-finite observation at {where} (indices {bad[:3].tolist()})"
            )
        return obs


def step_info(
    info: Mapping[str, Any], keys: frozenset[str], rows: int, ended: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The ``keys`` of a step's ``info`` as ``(rows,)`` float64 arrays (``(rows, k)`` for a
    vector, such as a vector reward); where an episode ended (``ended``, by default
    ``info["_final_info"]``)
    under SAME_STEP autoreset, the value in ``info["final_info"]`` (absent keys are left out:
    the exact terms name them).

    Example:
        >>> info = {"a": np.array([1.0, 2.0]), "final_info": {"a": np.array([0.0, 9.0]),
        ...         "_a": np.array([False, True])}, "_final_info": np.array([False, True])}
        >>> step_info(info, frozenset({"a"}), 2)["a"].tolist()
        [1.0, 9.0]
        >>> step_info({"a": 3}, frozenset({"a"}), 1)["a"].tolist()
        [3.0]
    """
    final = info.get("final_info", {})
    if ended is None:
        ended = np.asarray(info.get("_final_info", np.zeros(rows, bool)), bool)
    out = {}
    for key in keys:
        if key not in info and key not in final:
            continue
        ending = np.asarray(final[key], dtype=np.float64) if key in final else None
        given = np.array(info[key], dtype=np.float64) if key in info else None  # a copy
        size = (given if given is not None else ending).size
        shape = (rows,) if size == rows else (rows, -1)  # a number a row, or a vector (a reward)
        value = np.zeros_like(ending.reshape(shape)) if given is None else given.reshape(shape)
        if ending is not None and ended.any():
            value[ended] = ending.reshape(shape)[ended]
        out[key] = value
    return out
