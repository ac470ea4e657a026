"""``metricwrap check``: is the metric wired to real fields before hours of training?

Runs a few episodes of a uniformly random policy in the real env and evaluates every ν
component and ρ on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .envs import make_vector_env
from .metrics import Certificate, Metric
from .spec import Spec
from .trajectory import EpisodeRecorder, Trajectory, autoreset_mode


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


def info_keys(metric: Metric) -> set[str] | None:
    """The info keys a metric reads (None: all, when user code may read any)."""
    fields = metric.fields
    if "*" in fields:
        return None
    return {f.split(".", 1)[1] for f in fields if f.startswith("info.")}


def random_episodes(
    spec: Spec, metric: Metric, episodes: int, seed: int, max_steps: int = 100_000
) -> list[Trajectory]:
    """``episodes`` whole episodes of a uniformly random policy in one env."""
    envs = make_vector_env(spec.env, num_envs=1)
    try:
        rec = EpisodeRecorder(1, info_keys(metric), autoreset_mode(envs))
        obs, _ = envs.reset(seed=seed)
        envs.action_space.seed(seed)
        rec.start(obs)
        done: list[Trajectory] = []
        for _ in range(max_steps):
            act = envs.action_space.sample()
            nxt, r, term, trunc, info = envs.step(act)
            done += rec.add(act, nxt, r, term, trunc, info)
            if len(done) >= episodes:
                break
        return done
    finally:
        envs.close()


def run_check(spec: Spec, episodes: int = 3, seed: int | None = None) -> CheckReport:
    metric = Metric(spec.metric)
    cert = metric.certificate()
    trajs = random_episodes(spec, metric, episodes, spec.train.seed if seed is None else seed)
    nus = np.stack([metric.nu(t.fields) for t in trajs])
    return CheckReport(metric, cert, trajs, nus, metric.score(nus))
