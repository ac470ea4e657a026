"""The env runner: steps a vector env for an agent, records whole episodes, counts every step.

The agent sees **same-step** autoreset semantics (the runner builds its envs with
``AutoresetMode.SAME_STEP``): after a step, ``runner.obs`` already holds s_0 of the next
episode where one ended, and ``StepResult.final_obs`` the true s_{t+1}. Every env step is
counted under a *phase* (``random``, ``train``, ``candidate``, ``select``, ``eval``) so that
sample efficiency is reported on all the steps the method used.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from .errors import RunError
from .expr import StepExpr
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
    next_obs: np.ndarray  # (N, obs_dim) == runner.obs after the step
    final_obs: np.ndarray  # (N, obs_dim) the true s_{t+1}
    reward: np.ndarray  # (N,) the env's own reward, or the engineered one
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool


class EnvRunner:
    """Steps ``envs`` (SAME_STEP autoreset), keeping finished episodes in ``finished``.

    ``info_keys``: the info fields the metric (and an engineered reward) read; ``None`` keeps all.
    ``engineered``: a per-step reward expression that replaces the env's own reward in
    ``StepResult.reward`` (the engineered-reward PPO baseline).
    """

    def __init__(
        self,
        envs: VectorEnv,
        counter: StepCounter,
        info_keys: set[str] | None,
        engineered: StepExpr | None = None,
    ):
        if autoreset_mode(envs) != AutoresetMode.SAME_STEP:
            raise ValueError("EnvRunner needs envs built with autoreset_mode=SAME_STEP")
        self.envs, self.counter, self.engineered = envs, counter, engineered
        keys = None if info_keys is None else set(info_keys)
        if engineered is not None and keys is not None:
            keys |= {f.split(".", 1)[1] for f in engineered.fields if f.startswith("info.")}
        self.recorder = EpisodeRecorder(envs.num_envs, keys, AutoresetMode.SAME_STEP)
        self.num_envs = envs.num_envs
        self.single_observation_space = envs.single_observation_space
        self.single_action_space = envs.single_action_space
        self.obs: np.ndarray = np.zeros(0)
        self.finished: list[Trajectory] = []
        self.episode_start = np.ones(self.num_envs, dtype=bool)  # obs begins an episode
        spec = envs.spec  # for messages: which env, at which step, in which episode
        self.env_id = spec.id if spec is not None else type(envs).__name__
        self.episodes = np.zeros(self.num_envs, dtype=np.int64)  # finished, per sub-env
        self.steps = 0  # vector steps taken by this runner

    def reset(self, seed: int) -> np.ndarray:
        """Reset every sub-env (partial episodes are discarded) with a derived seed."""
        try:
            obs, _ = self.envs.reset(seed=seed)
        except Exception as err:  # noqa: BLE001 - the env's own code: a user error, located
            raise RunError(f"{self._where()}: reset() raised {type(err).__name__}: {err}") from err
        self.envs.action_space.seed(seed)
        self.obs = self._checked(obs, "reset")
        self.recorder.start(self.obs)
        self.finished = []
        self.episode_start = np.ones(self.num_envs, dtype=bool)
        return self.obs

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        try:
            next_obs, reward, term, trunc, info = self.envs.step(actions)
        except Exception as err:  # noqa: BLE001 - the env's own code: a user error, located
            raise RunError(f"{self._where()}: step() raised {type(err).__name__}: {err}") from err
        self.steps += 1
        self.counter[phase] += self.num_envs
        next_obs = self._checked(next_obs, "step")
        done = np.logical_or(term, trunc)
        final_obs = next_obs
        if done.any():
            final_obs = next_obs.copy()
            for i in np.flatnonzero(done):
                final_obs[i] = info["final_obs"][i]
            final_obs = self._checked(final_obs, "step (final observation)")
        if self.engineered is not None:
            reward = self._engineered(actions, reward, term, trunc, info, done)
        for traj in self.recorder.add(actions, next_obs, reward, term, trunc, info):
            self.finished.append(traj)
        self.obs = next_obs
        self.episode_start = done
        self.episodes += done
        return StepResult(
            next_obs,
            final_obs,
            np.asarray(reward, dtype=np.float32),
            np.asarray(term, dtype=bool),
            np.asarray(trunc, dtype=bool),
        )

    def pop_finished(self) -> list[Trajectory]:
        out, self.finished = self.finished, []
        return out

    def _engineered(
        self,
        actions: np.ndarray,
        reward: np.ndarray,
        term: np.ndarray,
        trunc: np.ndarray,
        info: dict[str, Any],
        done: np.ndarray,
    ) -> np.ndarray:
        # Per step: r_t = expression over this step's fields; the final step's info of an
        # episode lives in info["final_info"] under SAME_STEP.
        fields: dict[str, Any] = {
            "reward": reward,
            "obs": self.obs,
            "action": actions,
            "terminated": term,
            "truncated": trunc,
        }
        final = info.get("final_info", {})
        for name in self.engineered.fields:
            if not name.startswith("info."):
                continue
            key = name.split(".", 1)[1]
            if key not in info and key not in final:
                raise RunError(
                    f"train.engineered_reward reads info.{key}, which the env does "
                    f"not provide (info keys: {', '.join(sorted(info))})"
                )
            value = np.array(info.get(key, np.zeros(self.num_envs)), dtype=np.float64)
            if done.any() and key in final:
                value[done] = np.asarray(final[key], dtype=np.float64)[done]
            fields[name] = value
        return self.engineered.evaluate(fields)

    def _where(self, sub_env: int | None = None) -> str:
        """ "env X, step t, episode k" — the step counted per sub-env, the episode 1-based."""
        if sub_env is None and self.num_envs == 1:
            sub_env = 0
        if sub_env is None:
            episodes = ", ".join(str(e + 1) for e in self.episodes)
            return f"env {self.env_id}, vector step {self.steps + 1}, episodes {episodes}"
        where = f"env {self.env_id}" + (f" (sub-env {sub_env})" if self.num_envs > 1 else "")
        return f"{where}, step {self.steps + 1}, episode {self.episodes[sub_env] + 1}"

    def _checked(self, obs: np.ndarray, where: str) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if not np.isfinite(obs).all():
            bad = np.argwhere(~np.isfinite(obs))
            raise RunError(
                f"{self._where(int(bad[0][0]) if obs.ndim > 1 else None)}: the env returned a "
                f"non-finite observation at {where} (indices {bad[:3].tolist()})"
            )
        return obs
