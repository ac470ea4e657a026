"""Collecting episodes and scoring a policy on the true metric: fresh episodes, ν once per
episode, ρ over sets.

The paper's protocol: the performance of π is the mean over ``sets`` sets of n_η fresh
trajectories of ρ(mean_{η ∈ set} ν(η)). With N parallel envs every env contributes its first
⌈n / N⌉ episodes (taking whichever episodes finish first would favour short ones).

- :func:`collect_episodes`, :func:`collect_steps`: whole episodes from a fresh reset (the
  trainer's evaluations, the candidates' selection, the random fill, ``check``'s episodes);
- :func:`attach_nu`: ν(η) once per episode;
- :func:`evaluate`: ρ(mean ν) over sets, its mean and standard error.

Scoring a policy trained elsewhere, or a saved run, is :mod:`metricwrap.evaluation`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RunError
from ..metrics import ComponentError, Metric
from .runner import EnvRunner
from .trajectory import Trajectory


@dataclass
class Evaluation:
    score: float  # mean over sets of ρ(mean ν)
    stderr: float  # standard error over sets
    nu_mean: np.ndarray  # (D,) mean ν over all trajectories
    trajectories: list[Trajectory]


def attach_nu(metric: Metric, trajectories: list[Trajectory]) -> list[Trajectory]:
    """Evaluate ν(η) once per finished episode (in place); a NaN component stops the run."""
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
    finished: list[Trajectory] = []
    per_env = [0] * runner.num_envs
    for _ in range(max_steps):
        for t in runner.step(policy.act(runner.obs), phase).episodes:
            finished.append(t)
            per_env[t.env] += 1
        if min(per_env) >= quota:
            break
    return round_robin(finished, runner.num_envs, count)


def round_robin(episodes: list[Trajectory], num_envs: int, count: int) -> list[Trajectory]:
    """The first ``count`` of ``episodes`` taken round-robin over the envs, each env's in the
    order they finished: every env gives its first ⌈count / N⌉ (whichever finish first would
    favour short ones).

    Example:
        >>> from types import SimpleNamespace as E
        >>> eps = [E(env=0, k=0), E(env=0, k=1), E(env=1, k=2), E(env=0, k=3)]
        >>> [e.k for e in round_robin(eps, num_envs=2, count=3)]
        [0, 2, 1]
    """
    quota = math.ceil(count / num_envs)
    per_env: list[list[Trajectory]] = [[] for _ in range(num_envs)]
    for e in episodes:
        per_env[e.env].append(e)
    return [e[k] for k in range(quota) for e in per_env if k < len(e)][:count]


def collect_steps(
    policy: Any,
    runner: EnvRunner,
    steps: int,
    phase: str,
    seed: int,
    most_episodes: int | None = None,
    least_episodes: int = 0,
    most_steps: int | None = None,
    give_up: int | None = None,
) -> list[Trajectory]:
    """Whole episodes of ``policy`` from a fresh reset until they hold at least ``steps`` env
    steps and number at least ``least_episodes``, or number ``most_episodes``, or the env steps
    taken reach ``most_steps`` once one episode has ended (the episodes in progress then are
    dropped; their steps are counted all the same). ν needs whole episodes, so the first one is
    always taken whole, past ``most_steps`` if it is longer; where none has ended within
    ``give_up`` env steps, a :class:`RunError` says what to change."""
    runner.reset(seed)
    episodes: list[Trajectory] = []
    held, taken = 0, 0
    while held < steps or len(episodes) < least_episodes:
        if most_episodes is not None and len(episodes) >= most_episodes:
            break
        if most_steps is not None and taken >= most_steps and episodes:
            break
        if give_up is not None and taken >= give_up and not episodes:
            raise RunError(
                f"the random fill: no episode ended within {give_up:,} env steps "
                "(train.total_steps); ν is scored on whole episodes — set "
                "env.max_episode_steps below train.total_steps, or raise train.total_steps"
            )
        for t in runner.step(policy.act(runner.obs), phase).episodes:
            episodes.append(t)
            held += t.length
        taken += runner.num_envs
    return episodes if most_episodes is None else episodes[:most_episodes]


def evaluate(
    policy: Any,
    runner: EnvRunner,
    metric: Metric,
    sets: int,
    phase: str,
    seed: int,
    max_steps: int = 10_000_000,
) -> Evaluation:
    """ρ(mean ν) over ``sets`` sets of n_η fresh episodes of ``policy``, their mean and s.e."""
    count = sets * metric.set_size
    trajs = attach_nu(metric, collect_episodes(policy, runner, count, phase, seed, max_steps))
    if len(trajs) < count:
        raise RunError(
            f"only {len(trajs)} of {count} evaluation episodes ended within {max_steps:,} "
            "steps of each env: set env.max_episode_steps so that episodes end"
        )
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
