"""Scoring policies trained anywhere on the true metric, on fresh episodes collected and scored
as training does (:mod:`metricwrap.data.collection`):

- :func:`score_policy`: a policy trained anywhere else (SB3, a CleanRL-style loop);
- :func:`evaluate_run`: ``metricwrap eval RUN`` — the saved policy of one of our runs.

Envs are always made by :func:`metricwrap.envs.make_vector_env` from the spec, as in training,
so one spec scores the same episodes everywhere (``env.max_episode_steps`` included).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .data.collection import Evaluation, attach_nu, collect_episodes, evaluate
from .data.runner import EnvRunner, StepCounter
from .envs import make_vector_env
from .errors import UserError
from .loader import load_plan, resolve
from .plan import Plan
from .seeding import AGENT, derive_seed
from .spec import Spec
from .train import checkpoint


class _SingleObsPolicy:
    """``act(obs) -> action`` of one env as a policy of a one-env vector runner."""

    def __init__(self, act: Callable[[np.ndarray], Any]):
        self._act = act

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self._act(obs[0]))[None]


def score_policy(
    spec: Spec | Plan | str | Path,
    act: Callable[[np.ndarray], Any],
    episodes: int = 10,
    seed: int = 1000,
) -> float:
    """ρ(mean ν) of ``act(obs) -> action`` over ``episodes`` fresh episodes of the spec's env
    (one env, made as training makes it; episode k is reset with ``seed + k``), recorded and
    scored as metricwrap does. ``spec``: a spec file, a loaded spec or its plan.

    Example:
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text('env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}')
        >>> score_policy(spec, lambda obs: 0, episodes=2, seed=0) > 0
        True
    """
    plan = _plan_of(spec)
    metric = plan.metric
    env = make_vector_env(plan.spec.env, num_envs=1)
    runner = EnvRunner(env, StepCounter(), metric.info_keys)
    policy = _SingleObsPolicy(act)
    try:
        trajs = [collect_episodes(policy, runner, 1, "eval", seed + k)[0] for k in range(episodes)]
    finally:
        runner.envs.close()
    return metric.score(np.stack([t.nu for t in attach_nu(metric, trajs)]))


def evaluate_run(
    run: str | Path,
    sets: int = 5,
    seed: int = 12345,
    metric_spec: str | Path | None = None,
    best: bool = False,
    env_id: str | None = None,
    env_overrides: dict[str, Any] | None = None,
) -> tuple[Any, Evaluation]:
    """Load RUN's spec and final policy (or last checkpoint) and evaluate it on fresh episodes;
    with ``best``, the policy of its best evaluation (best.pt) instead.

    With ``metric_spec``, the policy is scored on that spec's metric instead (ν, ρ and n_η) —
    to compare runs trained on different declarations of one goal; its env must be the run's.

    With ``env_id`` and ``env_overrides`` (dotted ``env.…`` keys), the policy is scored on
    another env: the run's spec with ``env.id`` and those keys replaced, loaded and resolved
    by the loader like any spec — sim-to-real (``metricwrap/IrokoEmu-v0`` for a run trained on
    ``metricwrap/Iroko-v0``), or traffic it was not trained on (``env.kwargs.traffic``). The
    env's observation and action spaces must be the run's (a located ``UserError`` otherwise).

    Returns the plan whose metric scored the policy, and the evaluation.
    """
    run = Path(run)
    spec_file = run / "spec.yaml"
    if not spec_file.exists():
        raise UserError(f"{run}: not a run directory (no spec.yaml)")
    plan = load_plan(spec_file)
    changes = _env_changes(env_id, env_overrides)
    target = load_plan(spec_file, changes) if changes else plan
    scorer = target
    if metric_spec is not None:
        scorer = load_plan(Path(metric_spec))
        mine, theirs = plan.spec.env.model_dump(), scorer.spec.env.model_dump()
        if mine != theirs:
            differ = sorted(k for k in mine if mine[k] != theirs.get(k))
            raise UserError(
                f"{metric_spec}: env differs from the run's ({run / 'spec.yaml'}) in "
                f"{', '.join('env.' + k for k in differ)}; a metric compares policies only on "
                "the env they were trained on"
            )
    spaces = _run_spaces(plan) if changes else None
    runner = EnvRunner(make_vector_env(target.spec.env), StepCounter(), scorer.metric.info_keys)
    try:
        observation_space, action_space = (
            runner.single_observation_space,
            runner.single_action_space,
        )
        if spaces is not None:
            _check_spaces(target, changes, spaces, (observation_space, action_space))
        agent = load_run_agent(run, plan, observation_space, action_space, best)
        return scorer, evaluate(agent, runner, scorer.metric, sets, "eval", seed)
    finally:
        runner.envs.close()


def _env_changes(env_id: str | None, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """The run's spec keys an evaluation on another env replaces; only ``env.…`` keys."""
    changes = dict(overrides or {})
    for key in changes:
        if key.split(".")[0] != "env":
            raise UserError(
                f"--set {key}: eval replaces only the run's env settings (env.id, env.kwargs.…, "
                "env.max_episode_steps, …); the policy and the metric are the run's "
                "(another metric: --metric SPEC)"
            )
    if env_id is not None:
        changes["env.id"] = env_id
    return changes


def _run_spaces(plan: Plan) -> tuple[Any, Any]:
    """The single-env observation and action spaces of the env RUN was trained on."""
    envs = make_vector_env(plan.spec.env, num_envs=1)
    try:
        return envs.single_observation_space, envs.single_action_space
    finally:
        envs.close()


def _check_spaces(
    target: Plan, changes: dict[str, Any], run_spaces: tuple[Any, Any], spaces: tuple[Any, Any]
) -> None:
    """Refuse, located at the spec's ``env``, an env whose spaces are not the run's."""
    differ = []
    for what, theirs, mine in zip(("observation", "action"), run_spaces, spaces):
        if mine == theirs:
            continue
        new, old = _describe(mine), _describe(theirs)
        differ.append(
            f"{what} space {new} with other bounds than the run's"
            if new == old
            else f"{what} space {new} where the run's policy has {old}"
        )
    if differ:
        given = " ".join(
            f"--env {v}" if k == "env.id" else f"--set {k}={v}" for k, v in changes.items()
        )
        raise target.source.error(
            ["env"],
            f"{given} gives {target.spec.env.id} an {' and an '.join(differ)}; a policy is "
            "evaluated only on an env with the observation and action spaces it was trained on",
        )


def _describe(space: gym.Space) -> str:
    """A space in one short phrase: a Box as its shape and dtype (bounds elided)."""
    if isinstance(space, gym.spaces.Box):
        return f"Box{space.shape} {space.dtype}"
    return repr(space)


def load_run_agent(
    run: str | Path, plan: Plan, observation_space: Any, action_space: Any, best: bool = False
) -> Any:
    """RUN's final policy (or its last checkpoint; with ``best``, the policy of its best
    evaluation) as an agent of ``plan``'s backend, for the given single-env spaces."""
    run = Path(run)
    source = run / "policy.pt" if (run / "policy.pt").exists() else run / "checkpoint.pt"
    if best:
        source = run / "best.pt"
    if not source.exists():
        what = "best.pt (the run has not evaluated yet)" if best else "policy.pt or checkpoint.pt"
        raise UserError(f"{run}: no {what} to evaluate")
    state = checkpoint.load(source)
    agent = plan.training.backend.create(
        observation_space,
        action_space,
        state.get("agent_dim", plan.reward.dim),  # LR4GPM's shaping term adds one
        plan.training.agent_config,
        derive_seed(plan.spec.train.seed, AGENT),
    )
    agent.load_state_dict(state["agent"])
    return agent


def _plan_of(spec: Spec | Plan | str | Path) -> Plan:
    if isinstance(spec, Plan):
        return spec
    if isinstance(spec, Spec):
        return resolve(spec)
    return load_plan(spec)
