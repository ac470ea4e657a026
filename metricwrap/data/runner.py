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

    @property
    def steps(self) -> int:
        """Vector steps since the last reset (a finished episode's ``end_step`` counts in
        these)."""
        return self.recorder.steps

    def reset(self, seed: int) -> np.ndarray:
        """Reset every sub-env (partial episodes are discarded) with a derived seed."""
        obs, _ = self.envs.reset(seed=seed)
        self.envs.action_space.seed(seed)
        self.obs = self._checked(obs, "reset")
        self.recorder.start(self.obs)
        self.episode_start = np.ones(self.num_envs, dtype=bool)
        return self.obs

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        next_obs, reward, term, trunc, info = self.envs.step(actions)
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
        return StepResult(
            next_obs,
            final_obs,
            np.asarray(reward, dtype=np.float32),
            np.asarray(term, dtype=bool),
            np.asarray(trunc, dtype=bool),
            self._step_info(info, done) if self.step_info_keys else {},
            episodes,
        )

    def _step_info(self, info: dict[str, Any], done: np.ndarray) -> dict[str, np.ndarray]:
        # Under SAME_STEP the final step of an episode has its info in info["final_info"].
        final = info.get("final_info", {})
        out = {}
        for key in self.step_info_keys:
            if key not in info and key not in final:
                continue  # absent: the reward that reads it says so, naming the env's keys
            value = np.array(info.get(key, np.zeros(self.num_envs)), dtype=np.float64)
            if done.any() and key in final:
                value[done] = np.asarray(final[key], dtype=np.float64)[done]
            out[key] = value
        return out

    @staticmethod
    def _checked(obs: np.ndarray, where: str) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if not np.isfinite(obs).all():
            raise RunError(
                f"the env returned a non-finite observation at {where} "
                f"(indices {np.argwhere(~np.isfinite(obs))[:3].tolist()})"
            )
        return obs
