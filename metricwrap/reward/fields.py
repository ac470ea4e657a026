"""A step's or a rollout's per-step fields, as per-step expressions read them: ``reward`` (the
env's), ``obs`` (s_t), ``action`` (as the env received it), ``terminated``, ``truncated`` and
``info.<key>`` (the engineered reward and the exact terms both read them)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import RunError

if TYPE_CHECKING:
    from ..agents.rollout import Rollout
    from ..data.runner import StepResult


def step_fields(obs: np.ndarray, actions: np.ndarray, result: StepResult) -> tuple[dict, dict]:
    """One vector step's per-step fields ``(N, ...)`` (what a per-step expression reads) and its
    info fields."""
    fields = {
        "reward": result.reward,
        "obs": obs,
        "action": actions,
        "terminated": result.terminated,
        "truncated": result.truncated,
    }
    return fields, result.info


def rollout_fields(rollout: Rollout) -> tuple[dict, dict]:
    """A rollout's steps as flat ``(T·N, ...)`` per-step fields (actions as the env received
    them, a Discrete one as its index) and info fields."""
    T, N = rollout.num_steps, rollout.num_envs
    discrete = not rollout.actions.is_floating_point()
    actions = rollout.actions if discrete else rollout.env_actions
    fields = {
        "reward": rollout.env_reward.reshape(T * N).numpy(),
        "obs": rollout.obs.reshape(T * N, -1).numpy(),
        "action": actions.reshape(T * N, *actions.shape[2:]).numpy(),
        "terminated": rollout.terminated.reshape(T * N).numpy(),
        "truncated": rollout.truncated.reshape(T * N).numpy(),
    }
    return fields, {k: v.reshape(T * N, *v.shape[2:]).numpy() for k, v in rollout.info.items()}


def with_info(fields: dict, info: dict, keys: frozenset[str], reader: str) -> dict:
    """``fields`` with ``info.<key>`` for each key ``reader`` (a spec field, for the message)
    reads per step; a key the env does not provide stops the run, naming what it gave."""
    for key in keys:
        if key not in info:
            raise RunError(
                f"{reader} reads info.{key}, which the env does not provide "
                f"(info keys it returned: {', '.join(sorted(info)) or 'none'})"
            )
        fields[f"info.{key}"] = np.asarray(info[key], dtype=np.float64)
    return fields
