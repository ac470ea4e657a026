"""rsl-rl's `VecEnv` over metricwrap's `EnvRunner`, feeding the scalarised learned reward.

rsl-rl 5.5.1 expects an env that resets finished sub-envs inside `step` (same-step autoreset,
exactly what `EnvRunner` does), returns observations as a `TensorDict` of named groups and one
scalar reward per env. This adapter gives it:

- observations: ``TensorDict({"policy": (N, obs_dim)})``; the agent maps the ``actor`` and
  ``critic`` observation sets to that group;
- actions: rsl-rl's unbounded Gaussian samples, clipped to the Box bounds before
  ``runner.step(actions, phase)``: the env and the reward network see the clipped action, and
  every step is counted under the learn call's phase;
- rewards: the env's own reward (``reward_fn=None``, the ``ppo`` baseline) or the chain-rule
  scalarisation of the learned vector reward,

      r_t = w · r_ψ(s_t, a_t),    w = ∇ρ̂(Ĵ)  (fixed for the whole rollout),

  one batched reward-network call over the N sub-envs per step;
- dones = terminated | truncated, and ``extras["time_outs"]`` = truncated, which makes rsl-rl's
  PPO bootstrap a timeout (it adds γ·V(s_t), its approximation of γ·V(s_{t+1}));
- ``extras["log"]``: the step's mean scalarised reward.

While it steps, the adapter accumulates every episode's discounted learned vector return
R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t), from which the agent estimates Ĵ for the next rollout.

This module imports rsl-rl; `metricwrap.agents.rsl_rl` imports it only when a backend is built.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

RewardFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]

#: ``max_episode_length`` when the env declares no time limit (rsl-rl only reads it to
#: randomise initial episode lengths, which this backend never asks for)
UNLIMITED_EPISODE_LENGTH = 1_000_000


class RunnerVecEnv(VecEnv):
    """An rsl-rl `VecEnv` that steps whichever `EnvRunner` is bound to it.

    Bind a runner (and the rollout's reward function, weights and phase) with `bind` before
    rsl-rl steps it, and `unbind` after, so that the adapter never keeps envs alive. Unbound, it
    reports zero observations of the right shape (rsl-rl builds its networks from them).

    Args:
        observation_space: a 1-D Box (one sub-env's).
        action_space: a 1-D Box (one sub-env's); actions are clipped to its bounds.
        reward_dim: D', the number of learned reward components.
        gamma: the discount of the learned returns R_ψ(η) that estimate Ĵ.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        reward_dim: int,
        gamma: float,
    ) -> None:
        self.obs_dim = int(observation_space.shape[0])
        self.num_actions = int(action_space.shape[0])
        self.reward_dim = int(reward_dim)
        self.gamma = float(gamma)
        self.device = "cpu"
        self.cfg: dict = {}
        self.max_episode_length = UNLIMITED_EPISODE_LENGTH
        self._low = action_space.low.astype(np.float32)
        self._high = action_space.high.astype(np.float32)
        self.runner: Any = None
        self.reward_fn: RewardFn | None = None
        self.weights: torch.Tensor | None = None
        self.phase = "train"
        self._resize(1)

    def _resize(self, num_envs: int) -> None:
        self.num_envs = int(num_envs)
        # The per-step bookkeeping is numpy: a torch call on a tiny tensor costs several µs.
        # episode_length_buf is a torch view of the numpy counter, as rsl-rl expects a tensor.
        self._episode_length = np.zeros(self.num_envs, dtype=np.int64)
        self.episode_length_buf = torch.from_numpy(self._episode_length)
        # Per env: R_ψ of the running episode so far, γ^k for its next step, and whether the
        # episode was seen from its first step (only those give an unbiased R_ψ(η)).
        self._return = np.zeros((self.num_envs, self.reward_dim))
        self._discount = np.ones(self.num_envs)
        self._tracked = np.zeros(self.num_envs, dtype=bool)
        self._runner_key: tuple | None = None  # (runner id, its step count) when last unbound

    # ---- binding ---------------------------------------------------------------------------

    def bind(
        self, runner: Any, reward_fn: RewardFn | None, weights: torch.Tensor | None, phase: str
    ) -> None:
        """Step `runner` from now on, with rewards ``weights · reward_fn(s, a)`` (or the env's).

        Episodes running on `runner` keep their accumulated returns only if this adapter was
        the last to step it (same runner, same step count); otherwise only episodes that start
        from now on count towards Ĵ.
        """
        if reward_fn is not None and (weights is None or weights.shape != (self.reward_dim,)):
            raise ValueError(f"weights must have shape ({self.reward_dim},) with a reward_fn")
        if int(runner.num_envs) != self.num_envs:
            self._resize(int(runner.num_envs))
        if self._key(runner) != self._runner_key:
            self._tracked[:] = False
            self._episode_length[:] = 0
        start = getattr(runner, "episode_start", None)
        if start is not None:
            start = np.asarray(start, dtype=bool)
            self._restart(start)
            self._episode_length[start] = 0
        self.max_episode_length = _max_episode_length(runner)
        self.runner, self.reward_fn, self.phase = runner, reward_fn, phase
        self.weights = None if weights is None else weights.detach().double().numpy()
        self.episode_returns: list[np.ndarray] = []
        self.reward_sum = np.zeros(self.reward_dim)
        self.reward_count = 0
        self.reward_time = 0.0  # seconds spent in reward_fn since bind
        self.scalar_reward_sum = 0.0  # Σ over steps and envs of the rewards fed to rsl-rl

    def unbind(self) -> None:
        """Forget the runner and the reward function (remembering where the runner stood)."""
        self._runner_key = self._key(self.runner) if self.runner is not None else None
        self.runner, self.reward_fn = None, None

    @staticmethod
    def _key(runner: Any) -> tuple:
        recorder = getattr(runner, "recorder", None)
        return (id(runner), getattr(recorder, "steps", None) if recorder is not None else object())

    def _restart(self, envs: np.ndarray) -> None:
        self._return[envs] = 0.0
        self._discount[envs] = 1.0
        self._tracked |= envs

    # ---- the VecEnv interface --------------------------------------------------------------

    def get_observations(self) -> TensorDict:
        """``TensorDict({"policy": (N, obs_dim)})``: the runner's current observations."""
        if self.runner is None:
            obs = torch.zeros(self.num_envs, self.obs_dim)
        else:
            obs = torch.from_numpy(np.asarray(self.runner.obs, dtype=np.float32))
        return TensorDict({"policy": obs}, batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Clip, step the runner under the bound phase, and score the step.

        Returns:
            ``(obs, rewards (N,), dones (N,) bool, extras)`` with ``extras["time_outs"]`` (N,)
            bool and ``extras["log"]``; `obs` already holds s_0 where an episode ended.
        """
        if self.runner is None:
            raise RuntimeError("RunnerVecEnv.step: no runner bound (call bind first)")
        env_actions = np.clip(
            actions.detach().cpu().numpy().astype(np.float32, copy=False), self._low, self._high
        )
        obs = np.asarray(self.runner.obs, dtype=np.float32)  # s_t, before the step
        result = self.runner.step(env_actions, self.phase)
        truncated = np.asarray(result.truncated, dtype=bool)
        dones = np.asarray(result.terminated, dtype=bool) | truncated
        if self.reward_fn is None:
            rewards = np.asarray(result.reward, dtype=np.float32)
        else:
            rewards = self._learned_reward(obs, env_actions, dones)
        mean_reward = float(rewards.mean())
        self.scalar_reward_sum += mean_reward * self.num_envs
        self._episode_length += 1
        self._episode_length[dones] = 0
        next_obs = torch.from_numpy(np.asarray(result.next_obs, dtype=np.float32))
        extras = {
            "time_outs": torch.from_numpy(truncated),
            "log": {"/reward/scalarised": mean_reward},
        }
        return (
            TensorDict({"policy": next_obs}, batch_size=[self.num_envs]),
            torch.from_numpy(rewards),
            torch.from_numpy(dones),
            extras,
        )

    def _learned_reward(
        self, obs: np.ndarray, env_actions: np.ndarray, dones: np.ndarray
    ) -> np.ndarray:
        t0 = time.perf_counter()
        vector = self.reward_fn(torch.from_numpy(obs)[None], torch.from_numpy(env_actions)[None])
        self.reward_time += time.perf_counter() - t0
        if tuple(vector.shape) != (1, self.num_envs, self.reward_dim):
            raise ValueError(
                f"reward_fn must return shape (1, {self.num_envs}, "
                f"{self.reward_dim}) for one step; got {tuple(vector.shape)}"
            )
        vector = vector[0].detach().double().numpy()
        # R_ψ(η) += γ^k r_ψ(s_k, a_k), per env; an episode that ended is complete.
        self._return += self._discount[:, None] * vector
        self._discount *= self.gamma
        self.reward_sum += vector.sum(0)
        self.reward_count += self.num_envs
        if dones.any():
            complete = dones & self._tracked
            if complete.any():
                self.episode_returns.append(self._return[complete].copy())
            self._restart(dones)
        return (vector @ self.weights).astype(np.float32)  # r_t = ∇ρ̂(Ĵ) · r_ψ(s_t, a_t)

    # ---- what the rollout says about J ------------------------------------------------------

    def j_hat(self) -> torch.Tensor | None:
        """Ĵ ``(D',)`` from the steps since `bind`: the mean R_ψ(η) of the episodes seen whole;
        without one, the stationary approximation mean_t r_ψ / (1 − γ). ``None`` if nothing
        was scored."""
        if self.episode_returns:
            j = np.concatenate(self.episode_returns).mean(0)
        elif self.reward_count == 0:
            return None
        else:
            j = self.reward_sum / self.reward_count / (1.0 - self.gamma)
        return torch.from_numpy(j).float()

    def carry_state(self) -> dict:
        """The running episodes' bookkeeping, for an agent's copy (see `load_carry_state`)."""
        return {
            "num_envs": self.num_envs,
            "return": self._return.copy(),
            "discount": self._discount.copy(),
            "tracked": self._tracked.copy(),
            "episode_length": self._episode_length.copy(),
            "key": self._runner_key,
        }

    def load_carry_state(self, state: dict) -> None:
        self._resize(state["num_envs"])
        self._return, self._discount = state["return"].copy(), state["discount"].copy()
        self._tracked = state["tracked"].copy()
        self._episode_length[:] = state["episode_length"]
        self._runner_key = state["key"]


def _max_episode_length(runner: Any) -> int:
    """The sub-envs' time limit (``max_episode_steps`` of their spec), if they declare one."""
    envs = getattr(runner, "envs", None)
    try:
        spec = envs.get_attr("spec")[0]
    except (AttributeError, IndexError, TypeError):
        return UNLIMITED_EPISODE_LENGTH
    steps = getattr(spec, "max_episode_steps", None)
    return int(steps) if steps else UNLIMITED_EPISODE_LENGTH
