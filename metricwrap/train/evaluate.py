"""Policy evaluation on the true metric with fresh trajectories.

The paper's protocol: the performance of π is the mean over ``sets`` sets of n_η fresh
trajectories of ρ(mean_{η ∈ set} ν(η)). With N parallel envs every env contributes its first
⌈n / N⌉ episodes (taking whichever episodes finish first would favour short ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RunError
from ..metrics import ComponentError, Metric
from ..runner import EnvRunner
from ..trajectory import Trajectory


@dataclass
class Evaluation:
    score: float  # mean over sets of ρ(mean ν)
    stderr: float  # standard error over sets
    nu_mean: np.ndarray  # (D,) mean ν over all trajectories
    trajectories: list[Trajectory]


def attach_nu(metric: Metric, trajectories: list[Trajectory]) -> list[Trajectory]:
    """Evaluate ν(η) once per finished episode; a NaN component stops the run."""
    for t in trajectories:
        if t.nu is None:
            try:
                t.nu = metric.nu(t.fields)
            except ComponentError as err:
                raise RunError(str(err)) from None
    return trajectories


def collect_episodes(
    policy: Any, runner: EnvRunner, count: int, phase: str, seed: int, max_steps: int = 10_000_000
) -> list[Trajectory]:
    """``count`` whole episodes of ``policy`` (an object with ``act(obs)``) from a fresh reset."""
    if count <= 0:
        return []
    runner.reset(seed)
    quota = math.ceil(count / runner.num_envs)
    per_env: list[list[Trajectory]] = [[] for _ in range(runner.num_envs)]
    for _ in range(max_steps):
        runner.step(policy.act(runner.obs), phase)
        for t in runner.pop_finished():
            per_env[t.env].append(t)
        if all(len(e) >= quota for e in per_env):
            break
    # round-robin over envs, each in the order its episodes finished
    ordered = [e[k] for k in range(quota) for e in per_env if k < len(e)]
    return ordered[:count]


def evaluate(
    policy: Any, runner: EnvRunner, metric: Metric, sets: int, phase: str, seed: int
) -> Evaluation:
    trajs = attach_nu(metric, collect_episodes(policy, runner, sets * metric.set_size, phase, seed))
    nus = np.stack([t.nu for t in trajs]).reshape(sets, metric.set_size, -1)
    scores = metric.rho(nus.mean(axis=1))
    if not np.isfinite(scores).all():
        raise RunError(
            f"the metric ρ gave {scores.tolist()} on fresh trajectories "
            f"(mean ν = {nus.mean(axis=(0, 1)).tolist()})"
        )
    stderr = float(scores.std(ddof=1) / math.sqrt(sets)) if sets > 1 else 0.0
    return Evaluation(float(scores.mean()), stderr, nus.reshape(-1, nus.shape[-1]).mean(0), trajs)


class RandomPolicy:
    """Uniformly random actions from the runner's action space (seeded by the runner's reset)."""

    def __init__(self, runner: EnvRunner):
        self.space = runner.envs.action_space

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.space.sample()
