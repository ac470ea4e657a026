"""``metricwrap check``: is the metric wired to real fields before hours of training?

Runs a few episodes of a uniformly random policy in the real env and evaluates every ν
component and ρ on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data.runner import EnvRunner, StepCounter
from .data.trajectory import Trajectory
from .envs import make_vector_env
from .evaluation import RandomPolicy, collect_episodes
from .metrics import Certificate, Metric
from .plan import Plan
from .spec import Spec


@dataclass
class CheckReport:
    metric: Metric
    certificate: Certificate
    trajectories: list[Trajectory]
    nus: np.ndarray  # (episodes, D)
    rho: float  # ρ(mean ν) over the episodes

    @property
    def env_steps(self) -> int:
        return sum(t.length for t in self.trajectories)


def random_episodes(
    spec: Spec, metric: Metric, episodes: int, seed: int, max_steps: int = 100_000
) -> list[Trajectory]:
    """``episodes`` whole episodes of a uniformly random policy in one env."""
    runner = EnvRunner(make_vector_env(spec.env, num_envs=1), StepCounter(), metric.info_keys)
    try:
        return collect_episodes(RandomPolicy(runner), runner, episodes, "random", seed, max_steps)
    finally:
        runner.envs.close()


def run_check(spec: Spec, episodes: int = 3, seed: int | None = None) -> CheckReport:
    metric = Plan.of(spec).metric
    cert = metric.certificate()
    trajs = random_episodes(spec, metric, episodes, spec.train.seed if seed is None else seed)
    nus = np.stack([metric.nu(t.fields) for t in trajs])
    return CheckReport(metric, cert, trajs, nus, metric.score(nus))
