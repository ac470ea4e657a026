"""Online reward learning: the state both wrappers share.

An agent trained by someone else's code (SB3, a CleanRL loop) steps the env; the wrapper sees
every transition and learns the reward from the declared metric as episodes finish:

1. each finished episode η is recorded whole (the fields ν reads), ν(η) is computed once and
   (η, ν(η)) enters the replay buffer 𝔅 (capacity ``outer.replay_capacity``);
2. every k finished episodes (a *refit point*) the reward network's input statistics take in the
   new episodes and, once 𝔅 holds at least n_η trajectories, r_ψ and ρ̂_ξ are refitted with
   :meth:`RewardLearner.fit` (optimistic sampling, diversity, target soft update);
3. after each refit the chain-rule weights are recomputed,

       w = ∇ρ̂(Ĵ),   Ĵ = mean of R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t) over the n_η·k latest trajectories

   so that the scalar reward w · r_ψ(s, a) has, to first order around Ĵ, the policy gradient of
   ρ̂(J(π)): ∇_θ ρ̂(J) = ∇ρ̂(J) · ∇_θ J.

Before the first refit the rewards are those of the *untrained* network (small, near zero, not
informative) and w = (1/D', …, 1/D'), the gradient of the untrained polynomial ρ̂. The
optimistic policy update of Algorithm 1 is not done here: the policy belongs to the user's code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..errors import RunError
from ..metrics import ComponentError, Metric
from ..replay import TrajectoryBuffer
from ..reward import FitStats, RewardLearner
from ..spec import Spec
from ..trajectory import Trajectory


def _action_dim(space: gym.Space) -> int:
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n)
    if isinstance(space, gym.spaces.Box):
        return int(np.prod(space.shape))
    raise TypeError(
        f"env.action_space: a {type(space).__name__} is not supported; metricwrap "
        "learns rewards for Box or Discrete actions (flatten others with a wrapper)"
    )


def _obs_dim(space: gym.Space) -> int:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise TypeError(
            f"env.observation_space: {space} is not supported; the reward network "
            "takes a 1-D Box (wrap the env in gymnasium.wrappers.FlattenObservation)"
        )
    return int(space.shape[0])


class OnlineReward:
    """r_ψ, ρ̂_ξ, the replay buffer and the refit schedule, fed with finished episodes.

    Args:
        spec: the metric, ``reward``, ``outer`` (replay capacity, n_B, K) and
            ``agent.params.gamma`` (γ of R_ψ, default 0.99) are used; ``env`` is not.
        observation_space: one env's 1-D Box.
        action_space: one env's Box or Discrete (Discrete actions enter r_ψ one-hot).
        refit_every: k, finished episodes between refits (default ``outer.new_trajectories``,
            n_E, the trajectories Algorithm 1 adds between two reward fits).
        seed: seeds r_ψ's initial weights and the sampling of sets.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
        ...     "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}")
        >>> env = gym.make("Pendulum-v1")
        >>> online = OnlineReward(spec, env.observation_space, env.action_space)
        >>> online.vector_rewards(np.zeros((4, 3)), np.zeros((4, 1))).shape
        (4, 1)
        >>> online.weights.tolist()
        [1.0]
    """

    def __init__(
        self,
        spec: Spec,
        observation_space: gym.Space,
        action_space: gym.Space,
        *,
        refit_every: int | None = None,
        seed: int = 0,
    ):
        if not isinstance(spec, Spec):
            raise TypeError(f"spec: expected a metricwrap Spec; got {type(spec).__name__}")
        if refit_every is not None and (not isinstance(refit_every, int) or refit_every < 1):
            raise ValueError(
                f"refit_every: expected a positive int (finished episodes between "
                f"refits); got {refit_every!r}"
            )
        self.spec = spec
        self.metric = Metric(spec.metric)
        self.info_keys = self.metric.info_keys
        self.action_space = action_space
        self.obs_dim, self.act_dim = _obs_dim(observation_space), _action_dim(action_space)
        self.gamma = float(spec.agent.params.get("gamma", 0.99))
        self.refit_every = refit_every or spec.outer.new_trajectories
        self.learner = RewardLearner(
            self.obs_dim, self.act_dim, self.metric, spec.reward, self.gamma, seed=seed
        )
        self.dim = self.learner.dim
        self.buffer = TrajectoryBuffer(spec.outer.replay_capacity)
        self.rng = np.random.default_rng(seed)
        self.episodes = 0  # finished episodes received
        self.pending = 0  # of which since the last refit point
        self.refits = 0  # refits done
        self.weights = np.full(self.dim, 1.0 / self.dim, dtype=np.float32)  # w
        self.j_hat = np.zeros(self.dim, dtype=np.float32)  # Ĵ
        self.last_fit: FitStats | None = None

    # ---- per step ------------------------------------------------------------------------

    def encode_actions(self, actions: Any) -> np.ndarray:
        """Actions as r_ψ's input ``(B, act_dim)`` float32: Box clipped to its bounds (what the
        env applies), Discrete one-hot."""
        if isinstance(self.action_space, gym.spaces.Discrete):
            idx = np.asarray(actions, dtype=np.int64).reshape(-1) - int(self.action_space.start)
            return np.eye(self.act_dim, dtype=np.float32)[idx]
        a = np.asarray(actions, dtype=np.float32).reshape(-1, self.act_dim)
        low = self.action_space.low.reshape(-1)
        high = self.action_space.high.reshape(-1)
        return np.clip(a, low, high).astype(np.float32)

    def vector_rewards(self, obs: np.ndarray, actions: Any) -> np.ndarray:
        """r(s_t, a_t) for a batch in one pass: ``(B, obs_dim)``, ``(B, ...)`` → ``(B, D')``
        float32; the target-smoothed mix mix·r_ψ + (1 − mix)·r_ψ⁻ the agent is trained on."""
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim))
        act_t = torch.from_numpy(self.encode_actions(actions))
        return self.learner.rewards(obs_t, act_t).numpy()

    def scalarize(self, vector_rewards: np.ndarray) -> np.ndarray:
        """w · r: ``(..., D')`` → ``(...)``."""
        return np.asarray(vector_rewards, dtype=np.float32) @ self.weights

    def rho_hat_fn(self):
        """ρ̂ as a differentiable function ``(..., D')`` → ``(...)`` (for a vector critic)."""
        return self.learner.rho_hat_fn()

    # ---- per finished episode ------------------------------------------------------------

    def add_episodes(self, trajectories: list[Trajectory]) -> bool:
        """Store finished episodes with their ν; refit at every k-th. Returns whether the
        reward changed (a refit point was reached)."""
        for traj in trajectories:
            try:
                nu = self.metric.nu(traj.fields)
            except ComponentError as err:
                raise RunError(str(err)) from None
            fields = dict(traj.fields, action=self.encode_actions(traj.action))
            self.buffer.add(
                Trajectory(fields, traj.final_obs, nu=nu, env=traj.env, end_step=traj.end_step)
            )
            self.episodes += 1
            self.pending += 1
        if self.pending < self.refit_every:
            return False
        self._refit_point()
        return True

    def _recent(self, count: int) -> np.ndarray:
        """Buffer positions of the ``count`` most recently added trajectories (the a-th ever
        added sits at a mod capacity)."""
        count = min(count, len(self.buffer))
        return np.array(
            [(self.buffer.added - 1 - j) % self.buffer.capacity for j in range(count)],
            dtype=np.int64,
        )

    def recent_nus(self, count: int) -> np.ndarray:
        """ν of the ``count`` most recently finished episodes still in the buffer, newest
        first, ``(≤ count, D)``: the true metric of the training episodes is
        ``metric.score(recent_nus(n))``."""
        if len(self.buffer) == 0:
            return np.zeros((0, self.metric.dim))
        return self.buffer.nus[self._recent(count)]

    def _refit_point(self) -> None:
        new = self._recent(self.pending)
        self.learner.observe(
            torch.cat([self.buffer.obs[i] for i in new]),
            torch.cat([self.buffer.action[i] for i in new]),
        )
        self.pending = 0
        if len(self.buffer) < self.metric.set_size:
            return
        o = self.spec.outer
        self.last_fit = self.learner.fit(self.buffer, self.rng, o.batch_sets, o.extra_sets)
        self.refits += 1
        self.update_weights()

    def update_weights(self) -> None:
        """Recompute Ĵ = mean R(η) over the n_η·k most recent trajectories and w = ∇ρ̂(Ĵ)
        (by autograd); called after each refit."""
        if len(self.buffer) == 0:
            raise RuntimeError("update_weights() needs finished episodes in the buffer")
        recent = self._recent(self.metric.set_size * self.refit_every)
        batch = self.buffer.gather(recent[None, :], self.gamma)
        rows = self.learner.rewards(batch.obs, batch.action) * batch.discount[:, None]
        returns = rows.new_zeros(len(recent), self.dim).index_add_(0, batch.row_traj, rows)
        j_hat = returns.mean(0)
        point = j_hat.detach().clone().requires_grad_(True)
        with torch.enable_grad():
            (grad,) = torch.autograd.grad(self.learner.rho_hat(point), point, allow_unused=True)
        grad = torch.zeros_like(point) if grad is None else grad
        if not torch.isfinite(grad).all():
            raise RunError(
                f"the gradient of ρ̂ at Ĵ={j_hat.tolist()} is {grad.tolist()}: not "
                "finite (reward.aggregator.family known_form with a ρ undefined at "
                "the learned returns? use family: polynomial)"
            )
        self.j_hat = j_hat.numpy().astype(np.float32)
        self.weights = grad.numpy().astype(np.float32)

    # ---- state ---------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything but the episode in progress; loads with ``torch.load(weights_only=True)``."""
        return {
            "dims": [self.obs_dim, self.act_dim, self.dim],
            "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict(),
            "rng": self.rng.bit_generator.state,
            "episodes": self.episodes,
            "pending": self.pending,
            "refits": self.refits,
            "weights": torch.from_numpy(self.weights.copy()),
            "j_hat": torch.from_numpy(self.j_hat.copy()),
        }

    def load_state_dict(self, state: dict) -> None:
        dims = [self.obs_dim, self.act_dim, self.dim]
        if list(state["dims"]) != dims:
            raise ValueError(
                f"state: saved for (obs_dim, act_dim, D') = {tuple(state['dims'])}, "
                f"this wrapper has {tuple(dims)}; load it into a wrapper of the "
                "same env and spec"
            )
        self.learner.load_state_dict(state["learner"])
        self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = state["rng"]
        self.episodes, self.pending, self.refits = (
            int(state[k]) for k in ("episodes", "pending", "refits")
        )
        self.weights = state["weights"].numpy().copy()
        self.j_hat = state["j_hat"].numpy().copy()

    def save(self, path: str | Path) -> None:
        """``torch.save(self.state_dict(), path)``."""
        torch.save(self.state_dict(), path)

    def load(self, path: str | Path) -> None:
        """Restore what :meth:`save` wrote (``weights_only=True``: no code runs)."""
        self.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))


class OnlineState:
    """What both wrappers expose of their :class:`OnlineReward` (``self.online``): its state,
    to save and load with the learner's own checkpoints."""

    online: OnlineReward

    def state_dict(self) -> dict:
        """The online reward learning state (see :meth:`OnlineReward.state_dict`)."""
        return self.online.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state)

    def save(self, path: str | Path) -> None:
        self.online.save(path)

    def load(self, path: str | Path) -> None:
        self.online.load(path)
