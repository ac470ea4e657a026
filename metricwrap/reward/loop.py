"""The online reward loop — episodes → ν → 𝔅 → refit — shared by the trainer and the wrappers.

Both LR4GPM's outer loop and :func:`metricwrap.wrap` feed finished episodes here:

1. :meth:`RewardLoop.add`: ν(η) is computed once per episode (a NaN component stops the run
   with a message), the action is encoded as r_ψ sees it (:class:`~metricwrap.data.ActionEncoder`)
   and (η, ν(η)) enters the replay buffer 𝔅;
2. :meth:`RewardLoop.observe`: the episodes added since the last call are folded into the
   reward network's input statistics (the trainer observes as it adds; the wrappers at each
   refit point, so the reward stays fixed between refits);
3. :meth:`RewardLoop.fit`: r_ψ and ρ̂_ξ are refitted on 𝔅 (optimistic sampling, diversity,
   target soft update — :class:`~.learner.RewardLearner`).

With ``exact`` (``reward.decompose: auto``, :mod:`.exact`) the decomposed ν components get
their exact per-step rewards and r_ψ learns the rest; when every component decomposes there is
no learner: ``fit`` does nothing and ρ̂ is ρ.

The loop owns the learner, the buffer and the random generator of set sampling; its
:meth:`state_dict` is theirs.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from ..data.actions import ActionEncoder
from ..data.collection import attach_nu
from ..data.replay import TrajectoryBuffer
from ..data.trajectory import Trajectory
from ..plan import RewardPlan
from .learner import FitStats, RewardLearner
from .source import ExactReward, HybridReward, LearnedReward, RewardSource


class _NoFit:
    """The reward fit's statistics when nothing is learned: none."""

    def as_dict(self) -> dict[str, float]:
        return {}


NO_FIT = _NoFit()


def obs_dim_of(space: gym.Space) -> int:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise TypeError(
            f"env.observation_space: {space} is not supported; the reward network "
            "takes a 1-D Box (wrap the env in gymnasium.wrappers.FlattenObservation)"
        )
    return int(space.shape[0])


class RewardLoop:
    """r_ψ, ρ̂_ξ and 𝔅, fed with finished episodes.

    Args:
        plan: the reward side of the plan (metric, reward settings, γ, D′, ``outer`` sizes,
            the exact terms under ``reward.decompose: auto``).
        observation_space, action_space: one env's spaces.
        learner_seed: seeds r_ψ's initial weights; rng_seed: the sampling of sets.

    Example:
        >>> import gymnasium as gym
        >>> from metricwrap.loader import load_plan_text
        >>> plan = load_plan_text("env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}\\n"
        ...                       "reward: {decompose: learned}")
        >>> env = gym.make("CartPole-v1")
        >>> loop = RewardLoop(plan.reward, env.observation_space, env.action_space)
        >>> loop.learner.dim, loop.encoder.dim, len(loop.buffer)
        (1, 2, 0)
    """

    def __init__(
        self,
        plan: RewardPlan,
        observation_space: gym.Space,
        action_space: gym.Space,
        *,
        learner_seed: int = 0,
        rng_seed: int = 0,
    ):
        self.plan, self.metric, exact = plan, plan.metric, plan.exact
        self.encoder = ActionEncoder(action_space)
        self.obs_dim = obs_dim_of(observation_space)
        self.exact = exact
        #: is anything learned? (reward.decompose: auto with every ν component exact: no)
        self.learns = exact is None or exact.learns
        self.learner: RewardLearner | None = None
        if self.learns:
            self.learner = RewardLearner(
                self.obs_dim,
                self.encoder.dim,
                self.metric,
                plan.settings,
                plan.gamma,
                dim=plan.learned_dim,
                seed=learner_seed,
                exact=exact,
            )
        self.dim = plan.dim if exact is not None else self.learner.dim
        self.buffer = TrajectoryBuffer(plan.outer.replay_capacity)
        self.rng = np.random.default_rng(rng_seed)
        self.reward: RewardSource
        if exact is None:
            self.reward = LearnedReward(self.learner, self.encoder)
        elif self.learner is None:
            self.reward = ExactReward(exact)
        else:
            self.reward = HybridReward(exact, self.learner, self.encoder)
        self._unobserved: list[tuple[torch.Tensor, torch.Tensor]] = []

    def add(self, trajectories: list[Trajectory], observe: bool = True) -> list[Trajectory]:
        """Store finished episodes with their ν (computed here if not yet); returns them."""
        attach_nu(self.metric, trajectories)
        for t in trajectories:
            fields = dict(t.fields, action=self.encoder.encode(t.action))
            stored = Trajectory(fields, t.final_obs, nu=t.nu, env=t.env, end_step=t.end_step)
            self.buffer.add(stored)
            self._unobserved.append(
                (torch.as_tensor(stored.obs), torch.as_tensor(fields["action"]))
            )
        if observe:
            self.observe()
        return trajectories

    def observe(self) -> None:
        """Fold the episodes added since the last call into r_ψ's input statistics."""
        if self.learner is None:
            self._unobserved = []  # nothing learned: no statistics to keep
        if self._unobserved:
            obs, act = zip(*self._unobserved)
            self.learner.observe(torch.cat(obs), torch.cat(act))
            self._unobserved = []

    def fit(self, buffer: TrajectoryBuffer | None = None, updates: int | None = None) -> FitStats:
        """Refit r_ψ and ρ̂_ξ on 𝔅 (or a frozen copy of it, or a view of it: ``buffer``) with
        ``outer.batch_sets`` n_B and ``outer.extra_sets`` K, in ``updates`` gradient steps
        (default ``reward.updates``)."""
        o = self.plan.outer
        if self.learner is None:
            return NO_FIT
        return self.learner.fit(
            self.buffer if buffer is None else buffer,
            self.rng,
            o.batch_sets,
            o.extra_sets,
            updates,
        )

    def rho_hat_fn(self):
        """ρ̂ for the agent's advantages: the learned ρ̂_ξ, or ρ itself when nothing is learned
        (the metric's differentiable torch ρ)."""
        return self.metric.rho_torch if self.learner is None else self.learner.rho_hat_fn()

    def recent(self, count: int, buffer: TrajectoryBuffer | None = None) -> np.ndarray:
        """Buffer positions of the ``count`` most recently added trajectories, newest first."""
        b = self.buffer if buffer is None else buffer
        count = min(count, len(b))
        return np.array([(b.added - 1 - j) % b.capacity for j in range(count)], dtype=np.int64)

    def state_dict(self) -> dict:
        learned = {} if self.learner is None else {"reward": self.learner.state_dict()}
        return {
            **learned,
            "buffer": self.buffer.state_dict(),
            "rng": self.rng.bit_generator.state,
            "unobserved": len(self._unobserved),
        }

    def load_state_dict(self, state: dict) -> None:
        if self.learner is not None:
            self.learner.load_state_dict(state["reward"])
        self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = state["rng"]
        # the episodes added but not yet observed are the most recent of 𝔅, oldest first
        idx = self.recent(int(state.get("unobserved", 0)))[::-1]
        self._unobserved = [(self.buffer.obs[i], self.buffer.action[i]) for i in idx]
