"""Learned metric rewards inside existing training code: ``wrap(env, spec)``.

Example:
    >>> import gymnasium as gym
    >>> from metricwrap.loader import load_spec_text
    >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
    ...     "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}")
    >>> type(wrap(gym.make("Pendulum-v1"), spec)).__name__
    'MetricReward'
    >>> type(wrap(gym.make_vec("Pendulum-v1", num_envs=2), spec)).__name__
    'MetricRewardVector'
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from ..loader import load_plan, resolve
from ..plan import Plan
from ..spec import Spec
from .env import MetricReward
from .online import REFIT_BUDGET, OnlineReward
from .vector import MetricRewardVector


def wrap(
    env: gym.Env | gym.vector.VectorEnv,
    spec: Spec | Plan | str | Path,
    *,
    vector: bool = False,
    refit_every: int | None = None,
    seed: int = 0,
    refit: str = "sync",
    refit_budget: float | None = REFIT_BUDGET,
) -> MetricReward | MetricRewardVector:
    """Wrap ``env`` so that its reward is learned online from ``spec``'s metric.

    Args:
        env: a ``gymnasium.Env`` (gives a :class:`MetricReward`) or a
            ``gymnasium.vector.VectorEnv`` (gives a :class:`MetricRewardVector`).
        spec: a loaded :class:`~metricwrap.Spec` (or its Plan) or the path of a YAML spec.
            Its ``metric``, ``reward``, ``outer`` and ``agent.params.gamma`` are used; of
            ``env`` only ``max_episode_steps`` (the fixed length an exact ``mean`` needs): the
            env is the one given.
        vector: return the ``(D,)`` reward vector of every ν component (MO-Gymnasium style,
            with ``reward_space``; exact terms where ν decomposes, learned elsewhere) instead of
            the scalar w · r.
        refit_every: k, finished episodes between reward refits (default
            ``spec.outer.new_trajectories``).
        seed: seeds the reward network's initial weights and the sampling of sets.
        refit: ``"sync"`` (deterministic; the refit runs inside the step that finishes the
            k-th episode), ``"background"`` (a thread fits on a frozen copy of the buffer
            while the caller keeps stepping with the previous reward) or ``"process"`` (the
            same in a child process, off this process's GIL; ``env.close()`` stops it); see
            :class:`OnlineReward`.
        refit_budget: the refits' work per env step, in rows of the reward network's forward
            and backward passes (about a microsecond each): each fit makes as many gradient
            steps, on sampled steps of the buffer's trajectories, as the env steps since pay
            for (:class:`~metricwrap.reward.refit.RewardRefit`). Counted in env steps, so the
            refits are deterministic given the seed. None: every refit makes the spec's
            ``reward.updates`` steps on whole trajectories, as ``metricwrap train`` does.
    """
    if isinstance(spec, (str, Path)):
        if not Path(spec).is_file():
            raise FileNotFoundError(
                f"spec: no spec file at {str(spec)!r}; give a loaded Spec "
                "(metricwrap.load_spec) or the path of a YAML spec"
            )
        plan = load_plan(spec)
    elif isinstance(spec, Spec):
        plan = resolve(spec)  # once: the wrapper and its reward take the plan
    elif isinstance(spec, Plan):
        plan = spec
    else:
        raise TypeError(
            f"spec: expected a metricwrap Spec or the path of a YAML spec; got "
            f"{type(spec).__name__}"
        )
    options = dict(
        vector=vector, refit_every=refit_every, seed=seed, refit=refit, refit_budget=refit_budget
    )
    if isinstance(env, gym.vector.VectorEnv):
        return MetricRewardVector(env, plan, **options)
    if isinstance(env, gym.Env):
        return MetricReward(env, plan, **options)
    raise TypeError(
        f"env: expected a gymnasium.Env or gymnasium.vector.VectorEnv; got "
        f"{type(env).__name__} (an SB3 VecEnv? wrap each env before vectorising it)"
    )


__all__ = ["MetricReward", "MetricRewardVector", "OnlineReward", "wrap"]
