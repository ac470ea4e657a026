"""``metricwrap check``: is the metric wired to real fields before hours of training?

Runs a few episodes of a uniformly random policy in the real env and evaluates every ν
component and ρ on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .data.runner import EnvRunner, StepCounter
from .data.trajectory import Trajectory
from .envs import make_vector_env
from .errors import UserError
from .evaluation import RandomPolicy, collect_episodes
from .metrics import Certificate, Metric
from .metrics.metric import ComponentError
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


def resolved_config(spec: Spec) -> dict:
    """The spec as ``check`` prints it: every field with its default, and a catalog metric's
    components, aggregator and parameters as the catalog defines them (what is compiled).

    Example:
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text('env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}')
        >>> resolved_config(spec)["metric"]["components"]
        {'ret': 'discounted_sum(reward, gamma)'}
    """
    import json

    from .metrics.metric import resolve_definition

    data = json.loads(spec.model_dump_json())
    if spec.metric.catalog is not None:
        components, aggregator, params = resolve_definition(spec.metric)
        data["metric"].update(components=components, aggregator=aggregator, params=params)
    return data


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
    src = spec.source
    try:
        nus = np.stack([metric.nu(t.fields) for t in trajs])
    except ComponentError as err:
        if src is None:
            raise
        prefix = f"metric.components.{err.component}: "
        raise src.error(
            ["metric", "components", err.component], str(err).removeprefix(prefix)
        ) from None
    rho = metric.score(nus)
    if not math.isfinite(rho):
        means = ", ".join(f"{n} = {v:.6g}" for n, v in zip(metric.names, nus.mean(0)))
        message = (
            f"ρ = {rho} on the random policy's mean ν ({means}); a metric must be finite "
            f"where a policy can go (guard a log, a division or a root)"
        )
        if src is None:
            raise UserError(f"metric.aggregator: {message}")
        where = ["metric", "aggregator" if spec.metric.aggregator else "catalog"]
        raise src.error(where, message)
    return CheckReport(metric, cert, trajs, nus, rho)
