"""Reward sources: what a backend trains on, as one object per kind of reward.

A backend asks its reward source for the rewards of a whole rollout in one batched call
(:meth:`RewardSource.rollout`, the built-in PPO) or of one vector step (:meth:`RewardSource.step`,
backends that run their own loop, e.g. rsl-rl). Three sources:

- :class:`EnvReward`: the env's own reward, D = 1 (the ``ppo`` baseline);
- :class:`EngineeredReward`: a per-step expression over the step's fields, D = 1 (the
  engineered-reward baseline); it names the per-step ``info`` fields it reads (``info_keys``)
  so that the runner returns them;
- :class:`LearnedReward`: the target-smoothed learned reward r = mix·r_ψ + (1 − mix)·r_ψ⁻,
  D = D′; its ``flat`` function scores episodes for Ĵ (:mod:`.chain_rule`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import torch

from ..data.actions import ActionEncoder
from ..errors import RunError
from ..expr import StepExpr

if TYPE_CHECKING:
    from ..agents.rollout import Rollout
    from ..data.runner import StepResult
    from .learner import RewardLearner


@runtime_checkable
class RewardSource(Protocol):
    """Rewards for a backend. Shapes: T steps, N envs, D components."""

    dim: int
    #: info fields read per step (the runner returns them in ``StepResult.info``)
    info_keys: frozenset[str]
    #: ``(R, obs_dim), (R, act_dim) -> (R, D)`` for learned rewards (Ĵ from episodes); None
    #: for rewards the env's step defines
    flat: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        """``(T, N, D)`` float32 rewards of a whole rollout."""
        ...

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        """``(N, D)`` float32 rewards of one vector step: s_t ``(N, obs_dim)``, the actions the
        env received, and what it returned."""
        ...


class EnvReward:
    """The env's own reward (D = 1)."""

    dim, info_keys, flat = 1, frozenset(), None

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        return rollout.env_reward.unsqueeze(-1)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        return np.asarray(result.reward, dtype=np.float32)[:, None]


class EngineeredReward:
    """``r_t`` = a per-step expression over this step's fields (D = 1), e.g.
    ``info.progress_delta - 5 * info.crashed``: the fields are ``reward`` (the env's), ``obs``
    (s_t), ``action`` (as the env received it), ``terminated``, ``truncated``, ``info.<key>``.

    Example:
        >>> import numpy as np
        >>> from metricwrap.data.runner import StepResult
        >>> src = EngineeredReward(StepExpr("info.progress - 2 * terminated"))
        >>> z = np.zeros((2, 1), np.float32)
        >>> res = StepResult(z, z, np.zeros(2, np.float32), np.array([False, True]),
        ...                  np.zeros(2, bool), info={"progress": np.array([1.0, 3.0])})
        >>> src.step(z, z, res).ravel().tolist()
        [1.0, 1.0]
    """

    dim, flat = 1, None

    def __init__(self, expr: StepExpr):
        self.expr = expr
        self.info_keys = frozenset(f[5:] for f in expr.fields if f.startswith("info."))

    def _evaluate(self, fields: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        with_info(fields, info, self.info_keys, "train.engineered_reward")
        return self.expr.evaluate(fields).astype(np.float32)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        return self._evaluate(*step_fields(obs, actions, result))[:, None]

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        # One evaluation over the T·N flattened steps.
        values = self._evaluate(*rollout_fields(rollout))
        return torch.from_numpy(values).reshape(rollout.num_steps, rollout.num_envs, 1)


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
    return fields, {k: v.reshape(T * N).numpy() for k, v in rollout.info.items()}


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


class LearnedReward:
    """The target-smoothed learned reward of a :class:`~.learner.RewardLearner` (D = D′)."""

    info_keys = frozenset()

    def __init__(self, learner: RewardLearner, encoder: ActionEncoder):
        self.learner, self.encoder, self.dim = learner, encoder, learner.dim
        self.flat = learner.rewards
        self.gamma = learner.gamma  # the discount of the learned returns R_ψ(η)

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        return self.learner.rewards(rollout.obs, rollout.env_actions)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        # numpy on weights copied once per fit: no torch call per vector step
        obs = np.asarray(obs, dtype=np.float32)
        return self.learner.numpy_rewards()(obs, self.encoder.encode(actions))
