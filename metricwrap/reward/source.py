"""Reward sources: what a backend trains on, as one object per kind of reward.

A backend asks its reward source for the rewards of a whole rollout in one batched call
(:meth:`RewardSource.rollout`, the built-in PPO) or of one vector step (:meth:`RewardSource.step`,
backends that run their own loop, e.g. rsl-rl). Three sources:

- :class:`EnvReward`: the env's own reward, D = 1 (the ``ppo`` baseline);
- :class:`EngineeredReward`: a per-step expression over the step's fields, D = 1 (the
  engineered-reward baseline); it names the per-step ``info`` fields it reads (``info_keys``)
  so that the runner returns them;
- :class:`LearnedReward`: the target-smoothed learned reward r = mix·r_ψ + (1 − mix)·r_ψ⁻,
  D = D′; its ``flat`` function scores episodes for Ĵ (:mod:`.chain_rule`);
- :class:`ExactReward` and :class:`HybridReward`: every ν component's exact per-step reward, or
  the exact ones beside r_ψ's for the rest (``reward.decompose: auto``, :mod:`.exact`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import torch

from ..data.actions import ActionEncoder
from ..expr import StepExpr
from .exact import ExactTerms
from .fields import rollout_fields, step_fields, with_info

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

    def __init__(self, expr: StepExpr, field: str = "train.engineered_reward"):
        self.expr, self.field = expr, field  # the spec field it comes from, for messages
        self.info_keys = frozenset(f[5:] for f in expr.fields if f.startswith("info."))

    def _evaluate(self, fields: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        with_info(fields, info, self.info_keys, self.field)
        return self.expr.evaluate(fields).astype(np.float32)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        return self._evaluate(*step_fields(obs, actions, result))[:, None]

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        # One evaluation over the T·N flattened steps.
        values = self._evaluate(*rollout_fields(rollout))
        return torch.from_numpy(values).reshape(rollout.num_steps, rollout.num_envs, 1)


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


class ExactReward:
    """Every ν component's exact reward (D = ``metric.dim``): nothing is learned."""

    flat = None  # the env's step defines it

    def __init__(self, exact: ExactTerms):
        self.exact, self.dim, self.info_keys = exact, exact.dim, exact.info_keys

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        self.exact.check_lengths(rollout.episodes)
        T, N = rollout.num_steps, rollout.num_envs
        return torch.from_numpy(self.exact.rewards(self.exact.rollout_fields(rollout))).reshape(
            T, N, self.dim
        )

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        self.exact.check_lengths(result.episodes)
        return self.exact.rewards(self.exact.step_fields(obs, actions, result))


class HybridReward:
    """Exact rewards for the decomposed components, r = mix·r_ψ + (1 − mix)·r_ψ⁻ for the rest,
    in ν's order (D = ``metric.dim``)."""

    flat = None  # the exact part needs the step's fields, not only (s, a)

    def __init__(self, exact: ExactTerms, learner: RewardLearner, encoder: Any):
        self.exact, self.learner, self.encoder = exact, learner, encoder
        self.dim, self.info_keys = exact.dim + exact.learned_dim, exact.info_keys
        self.gamma = learner.gamma

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        self.exact.check_lengths(rollout.episodes)
        T, N = rollout.num_steps, rollout.num_envs
        exact = torch.from_numpy(self.exact.rewards(self.exact.rollout_fields(rollout)))
        learned = self.learner.rewards(rollout.obs, rollout.env_actions)
        return self.exact.merge(exact.reshape(T, N, -1), learned)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        self.exact.check_lengths(result.episodes)
        exact = torch.from_numpy(self.exact.rewards(self.exact.step_fields(obs, actions, result)))
        obs = np.asarray(obs, dtype=np.float32)
        learned = self.learner.numpy_rewards()(obs, self.encoder.encode(actions))
        return self.exact.merge(exact, torch.from_numpy(np.asarray(learned))).numpy()
