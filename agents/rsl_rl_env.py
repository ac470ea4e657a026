"""rsl-rl's `VecEnv` over metricwrap's `EnvRunner`, feeding the scalarised learned reward.

rsl-rl 5.5.1 expects an env that resets finished sub-envs inside `step` (same-step autoreset,
exactly what `EnvRunner` does), returns observations as a `TensorDict` of named groups and one
scalar reward per env. This adapter gives it:

- observations: ``TensorDict({"policy": (N, obs_dim)})``; the agent maps the ``actor`` and
  ``critic`` observation sets to that group;
- actions: rsl-rl's unbounded Gaussian samples, clipped to the Box bounds before
  ``runner.step(actions, phase)``: the env and the reward network see the clipped action, and
  every step is counted under the learn call's phase;
- rewards: the reward source's per-step rewards (one batched call over the N sub-envs per
  step), fed as they are when the env's step defines them (the env's own or an engineered
  reward, D = 1), else scalarised by the chain rule,

      r_t = w · r_ψ(s_t, a_t),    w = ∇ρ̂(Ĵ)  (fixed for the whole rollout);
- dones = terminated | truncated, and ``extras["time_outs"]`` = truncated, which makes rsl-rl's
  PPO bootstrap a timeout (it adds γ·V(s_t), its approximation of γ·V(s_{t+1}));
- ``extras["log"]``: the step's mean scalarised reward.

While it steps, the adapter keeps the episodes the runner returns as finished (from which the
agent estimates Ĵ for the next rollout) and the sum of the learned vector rewards (Ĵ's
fallback when no episode finished).

This module imports rsl-rl; `metricwrap.agents.rsl_rl` imports it only when a backend is built.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

#: ``max_episode_length`` when the env declares no time limit (rsl-rl only reads it to
#: randomise initial episode lengths, which this backend never asks for)
UNLIMITED_EPISODE_LENGTH = 1_000_000


class RunnerVecEnv(VecEnv):
    """An rsl-rl `VecEnv` that steps whichever `EnvRunner` is bound to it.

    Bind a runner (and the rollout's reward source, weights and phase) with `bind` before
    rsl-rl steps it, and `unbind` after, so that the adapter never keeps envs alive. Unbound, it
    reports zero observations of the right shape (rsl-rl builds its networks from them).

    Args:
        observation_space: a 1-D Box (one sub-env's).
        action_space: a 1-D Box (one sub-env's); actions are clipped to its bounds.
        reward_dim: D', the number of reward components.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        reward_dim: int,
    ) -> None:
        self.obs_dim = int(observation_space.shape[0])
        self.num_actions = int(action_space.shape[0])
        self.reward_dim = int(reward_dim)
        self.device = "cpu"
        self.cfg: dict = {}
        self.max_episode_length = UNLIMITED_EPISODE_LENGTH
        self._low = action_space.low.astype(np.float32)
        self._high = action_space.high.astype(np.float32)
        self.runner: Any = None
        self.reward: Any = None
        self.weights: np.ndarray | None = None
        self.phase = "train"
        self._resize(1)

    def _resize(self, num_envs: int) -> None:
        self.num_envs = int(num_envs)
        # episode_length_buf is a torch view of a numpy counter, as rsl-rl expects a tensor.
        self._episode_length = np.zeros(self.num_envs, dtype=np.int64)
        self.episode_length_buf = torch.from_numpy(self._episode_length)

    # ---- binding ---------------------------------------------------------------------------

    def bind(self, runner: Any, reward: Any, weights: torch.Tensor | None, phase: str) -> None:
        """Step `runner` from now on, with rewards ``weights · reward.step(...)`` (or the
        reward's own D = 1 values when `weights` is None)."""
        if weights is not None and weights.shape != (self.reward_dim,):
            raise ValueError(f"weights must have shape ({self.reward_dim},)")
        if weights is None and reward.dim != 1:
            raise ValueError(f"a reward of {reward.dim} components needs chain-rule weights")
        if int(runner.num_envs) != self.num_envs:
            self._resize(int(runner.num_envs))
        self._episode_length[np.asarray(runner.episode_start, dtype=bool)] = 0
        self.max_episode_length = _max_episode_length(runner)
        self.runner, self.reward, self.phase = runner, reward, phase
        self.weights = None if weights is None else weights.detach().double().numpy()
        self.episodes: list = []  # finished while bound
        self.reward_sum = np.zeros(self.reward_dim)
        self.reward_count = 0
        self.reward_time = 0.0  # seconds spent computing rewards since bind
        self.scalar_reward_sum = 0.0  # Σ over steps and envs of the rewards fed to rsl-rl

    def unbind(self) -> None:
        """Forget the runner and the reward source."""
        self.runner, self.reward = None, None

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
        self.episodes += result.episodes
        truncated = np.asarray(result.truncated, dtype=bool)
        dones = np.asarray(result.terminated, dtype=bool) | truncated
        t0 = time.perf_counter()
        vector = self.reward.step(obs, env_actions, result)  # (N, D')
        if tuple(vector.shape) != (self.num_envs, self.reward_dim):
            raise ValueError(
                f"the reward source must return shape ({self.num_envs}, {self.reward_dim}) "
                f"for one step; got {tuple(vector.shape)}"
            )
        if self.weights is None:
            rewards = np.asarray(vector[:, 0], dtype=np.float32)
        else:
            self.reward_sum += vector.sum(0)
            self.reward_count += self.num_envs
            rewards = (vector @ self.weights).astype(np.float32)  # r_t = ∇ρ̂(Ĵ) · r_ψ(s_t, a_t)
        self.reward_time += time.perf_counter() - t0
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


def _max_episode_length(runner: Any) -> int:
    """The sub-envs' time limit (``max_episode_steps`` of their spec), if they declare one."""
    envs = getattr(runner, "envs", None)
    try:
        spec = envs.get_attr("spec")[0]
    except (AttributeError, IndexError, TypeError):
        return UNLIMITED_EPISODE_LENGTH
    steps = getattr(spec, "max_episode_steps", None)
    return int(steps) if steps else UNLIMITED_EPISODE_LENGTH
