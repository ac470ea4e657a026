"""Scoring policies on the true metric, the one module for it: fresh episodes, ν once per
episode, ρ over sets.

The paper's protocol: the performance of π is the mean over ``sets`` sets of n_η fresh
trajectories of ρ(mean_{η ∈ set} ν(η)). With N parallel envs every env contributes its first
⌈n / N⌉ episodes (taking whichever episodes finish first would favour short ones).

- :func:`collect_episodes` and :func:`evaluate`: the trainer's evaluations, the candidates'
  selection and ``check``'s random episodes;
- :func:`score_policy`: a policy trained anywhere else (SB3, a CleanRL-style loop);
- :func:`evaluate_run`: ``metricwrap eval RUN`` — the saved policy of one of our runs.

Envs are always made by :func:`metricwrap.envs.make_vector_env` from the spec, as in training,
so one spec scores the same episodes everywhere (``env.max_episode_steps`` included).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .data.runner import EnvRunner, StepCounter
from .data.trajectory import Trajectory
from .envs import make_vector_env
from .errors import RunError, UserError
from .metrics import ComponentError, Metric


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
    per_env: list[list[Trajectory]] = [[] for _ in range(runner.num_envs)]
    for _ in range(max_steps):
        for t in runner.step(policy.act(runner.obs), phase).episodes:
            per_env[t.env].append(t)
        if all(len(e) >= quota for e in per_env):
            break
    # round-robin over envs, each in the order its episodes finished
    ordered = [e[k] for k in range(quota) for e in per_env if k < len(e)]
    return ordered[:count]


def collect_steps(
    policy: Any,
    runner: EnvRunner,
    steps: int,
    phase: str,
    seed: int,
    most_episodes: int | None = None,
) -> list[Trajectory]:
    """Whole episodes of ``policy`` from a fresh reset until they hold at least ``steps`` env
    steps, or number ``most_episodes`` (the episodes in progress then are dropped; their steps
    are counted all the same)."""
    runner.reset(seed)
    episodes: list[Trajectory] = []
    held = 0
    while held < steps and (most_episodes is None or len(episodes) < most_episodes):
        for t in runner.step(policy.act(runner.obs), phase).episodes:
            episodes.append(t)
            held += t.length
    return episodes if most_episodes is None else episodes[:most_episodes]


def evaluate(
    policy: Any, runner: EnvRunner, metric: Metric, sets: int, phase: str, seed: int
) -> Evaluation:
    """ρ(mean ν) over ``sets`` sets of n_η fresh episodes of ``policy``, their mean and s.e."""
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


class _SingleObsPolicy:
    """``act(obs) -> action`` of one env as a policy of a one-env vector runner."""

    def __init__(self, act: Callable[[np.ndarray], Any]):
        self._act = act

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self._act(obs[0]))[None]


def score_policy(
    spec: Any, act: Callable[[np.ndarray], Any], episodes: int = 10, seed: int = 1000
) -> float:
    """ρ(mean ν) of ``act(obs) -> action`` over ``episodes`` fresh episodes of the spec's env
    (one env, made as training makes it; episode k is reset with ``seed + k``), recorded and
    scored as metricwrap does.

    Example:
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text('env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}')
        >>> score_policy(spec, lambda obs: 0, episodes=2, seed=0) > 0
        True
    """
    from .plan import Plan

    metric = Plan.of(spec).metric
    runner = EnvRunner(make_vector_env(spec.env, num_envs=1), StepCounter(), metric.info_keys)
    policy = _SingleObsPolicy(act)
    try:
        trajs = [collect_episodes(policy, runner, 1, "eval", seed + k)[0] for k in range(episodes)]
    finally:
        runner.envs.close()
    return metric.score(np.stack([t.nu for t in attach_nu(metric, trajs)]))


def evaluate_run(
    run: str | Path, sets: int = 5, seed: int = 12345, metric_spec: str | Path | None = None
) -> tuple[Any, Evaluation]:
    """Load RUN's spec and final policy (or last checkpoint) and evaluate it on fresh episodes.

    With ``metric_spec``, the policy is scored on that spec's metric instead (ν, ρ and n_η) —
    to compare runs trained on different declarations of one goal; its env must be the run's.

    Returns the plan whose metric scored the policy, and the evaluation.
    """
    from .loader import load_spec
    from .plan import Plan

    run = Path(run)
    spec_file = run / "spec.yaml"
    if not spec_file.exists():
        raise UserError(f"{run}: not a run directory (no spec.yaml)")
    plan = Plan.of(load_spec(spec_file))
    scorer = plan
    if metric_spec is not None:
        scorer = Plan.of(load_spec(Path(metric_spec)))
        mine, theirs = plan.spec.env.model_dump(), scorer.spec.env.model_dump()
        if mine != theirs:
            differ = sorted(k for k in mine if mine[k] != theirs.get(k))
            raise UserError(
                f"{metric_spec}: env differs from the run's ({run / 'spec.yaml'}) in "
                f"{', '.join('env.' + k for k in differ)}; a metric compares policies only on "
                "the env they were trained on"
            )
    runner = EnvRunner(make_vector_env(plan.spec.env), StepCounter(), scorer.metric.info_keys)
    try:
        agent = load_run_agent(
            run, plan, runner.single_observation_space, runner.single_action_space
        )
        return scorer, evaluate(agent, runner, scorer.metric, sets, "eval", seed)
    finally:
        runner.envs.close()


def load_run_agent(run: str | Path, plan: Any, observation_space: Any, action_space: Any) -> Any:
    """RUN's final policy (or its last checkpoint) as an agent of ``plan``'s backend, for the
    given single-env spaces."""
    from .seeding import AGENT, derive_seed
    from .train import checkpoint

    run = Path(run)
    source = run / "policy.pt" if (run / "policy.pt").exists() else run / "checkpoint.pt"
    if not source.exists():
        raise UserError(f"{run}: no policy.pt or checkpoint.pt to evaluate")
    agent = plan.backend.create(
        observation_space,
        action_space,
        plan.reward_dim,
        plan.agent_config,
        derive_seed(plan.spec.train.seed, AGENT),
    )
    agent.load_state_dict(checkpoint.load(source)["agent"])
    return agent
