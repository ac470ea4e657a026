"""The reward refit: episodes in → fit → Ĵ and w = ∇ρ̂(Ĵ) out, its state in and out.

:class:`RewardRefit` is the one component the wrappers refit their reward with, wherever the
fit runs. It owns a :class:`~.loop.RewardLoop` (r_ψ, ρ̂_ξ, 𝔅, the set-sampling generator):

1. :meth:`RewardRefit.add` stores finished episodes with their ν (computed once);
2. :meth:`RewardRefit.observe` folds them into r_ψ's input statistics (at a refit point, so
   that the reward stays fixed between two of them);
3. :meth:`RewardRefit.fit` refits r_ψ and ρ̂_ξ on 𝔅 and returns what the per-step path needs,
   a :class:`Fitted`: Ĵ, the weights of the chain-rule scalar and the fit's statistics,

       w = ∇ρ̂(Ĵ),   Ĵ = mean over the n_η·k latest trajectories of [ν_exact ; R_ψ(η)]

   in ν's order, R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t) the learned returns and ν_exact the exact
   components' own ν (what ρ̂ reads for them, :mod:`.exact`). With every component exact
   nothing is fitted and ρ̂ is ρ: w = ∇ρ(mean ν), the exact chain rule.

Three servers run the fit, one chosen once per wrapper: :class:`InlineRefit` in the caller's
step (deterministic given the seed), :class:`ThreadRefit` in a thread on a frozen copy of 𝔅,
and the child process of :mod:`metricwrap.wrappers.worker`, which runs a component of its own.
A server answers at a refit point (:meth:`InlineRefit.start`) and hands the fit back when it is
done (:meth:`~InlineRefit.collect`, never waits; :meth:`~InlineRefit.wait`).

Example:
    >>> import gymnasium as gym
    >>> from metricwrap.loader import load_plan_text, wrapper_reward
    >>> plan = load_plan_text("env: {id: CartPole-v1}\\nmetric: {components: "
    ...     "{ret: 'sum(reward)', top: 'max(obs[0])'}, aggregator: ret + top}")
    >>> env = gym.make("CartPole-v1")
    >>> refit = RewardRefit(wrapper_reward(plan), env.observation_space, env.action_space,
    ...                     window=10)
    >>> refit.dim, refit.exact.index, refit.learner.dim, len(refit.buffer)
    (2, [0], 1, 0)
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..data.replay import TrajectoryBuffer
from ..data.trajectory import Trajectory
from ..errors import RunError
from ..plan import RewardPlan
from . import chain_rule
from .learner import FitStats
from .loop import RewardLoop


@dataclass(frozen=True)
class Fitted:
    """What a refit publishes: Ĵ and w = ∇ρ̂(Ĵ), ``(D,)`` float32 each, and the fit's
    statistics (empty where nothing is learned)."""

    j_hat: np.ndarray
    weights: np.ndarray
    stats: FitStats | Any


class RewardRefit:
    """Episodes in → fit → :class:`Fitted` out; :meth:`state_dict` in and out.

    Args:
        plan: the reward side of a plan (the wrappers': :func:`metricwrap.loader.
            wrapper_reward`).
        observation_space, action_space: one env's spaces.
        window: n_η·k, the latest trajectories Ĵ is the mean over.
        seed: seeds r_ψ's initial weights and the sampling of sets.
    """

    def __init__(
        self,
        plan: RewardPlan,
        observation_space: gym.Space,
        action_space: gym.Space,
        *,
        window: int,
        seed: int = 0,
    ):
        self.loop = RewardLoop(
            plan, observation_space, action_space, learner_seed=seed, rng_seed=seed
        )
        self.plan, self.metric, self.window = plan, plan.metric, window
        self.exact, self.learner, self.learns = self.loop.exact, self.loop.learner, self.loop.learns
        self.buffer, self.dim = self.loop.buffer, self.loop.dim

    def add(self, episodes: list[Trajectory]) -> list[Trajectory]:
        """Store finished episodes with their ν (r_ψ's statistics wait for :meth:`observe`)."""
        return self.loop.add(episodes, observe=False)

    def observe(self) -> None:
        """Fold the episodes added since the last call into r_ψ's input statistics."""
        self.loop.observe()

    @property
    def ready(self) -> bool:
        """Does 𝔅 hold a set (n_η trajectories) to fit on?"""
        return len(self.buffer) >= self.metric.set_size

    def fit(self, buffer: TrajectoryBuffer | None = None) -> Fitted:
        """Refit r_ψ and ρ̂_ξ on 𝔅 (or a frozen copy of it), then Ĵ and w at the new reward."""
        stats = self.loop.fit(buffer)
        j_hat, weights = self.weights(buffer)
        return Fitted(j_hat, weights, stats)

    def weights(self, buffer: TrajectoryBuffer | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Ĵ, w = ∇ρ̂(Ĵ)), float32 ``(D,)`` each; raises RunError where ρ̂ has no finite
        gradient at Ĵ."""
        j_hat = self.j_hat(buffer)
        try:
            grad = chain_rule.rho_gradient(self.loop.rho_hat_fn(), j_hat)
        except ValueError as err:
            raise RunError(str(err)) from None
        return j_hat.numpy().astype(np.float32), grad.numpy().astype(np.float32)

    def j_hat(self, buffer: TrajectoryBuffer | None = None) -> torch.Tensor:
        """Ĵ = mean of [ν_exact ; R_ψ(η)] over the ``window`` latest trajectories of 𝔅 (or
        ``buffer``), in ν's order: ``(D,)``."""
        b = self.buffer if buffer is None else buffer
        idx = np.sort(self.loop.recent(self.window, b))
        if len(idx) == 0:
            raise RuntimeError("j_hat() needs finished episodes in the buffer")
        learned = None
        if self.learner is not None:
            returns = chain_rule.episode_returns(
                self.learner.rewards,
                [b.obs[i] for i in idx],
                [b.action[i] for i in idx],
                self.plan.gamma,
                self.learner.dim,
            )
            learned = chain_rule.returns_j_hat(returns)
        if self.exact is None:
            return learned
        nu = torch.as_tensor(b.nus[idx][:, self.exact.index].mean(axis=0), dtype=torch.float32)
        return self.exact.merge(nu, learned)

    def recent_nus(self, count: int) -> np.ndarray:
        """ν of the ``count`` latest trajectories of 𝔅, newest first: ``(≤ count, D)``."""
        if len(self.buffer) == 0:
            return np.zeros((0, self.metric.dim))
        return self.buffer.nus[self.loop.recent(count)]

    # ---- state ---------------------------------------------------------------------------

    def fit_state(self) -> dict:
        """What a fit changes (r_ψ, ρ̂_ξ and their optimiser; the set-sampling generator): a
        component elsewhere hands it to its mirror (:meth:`load_fit_state`)."""
        state = self.loop.state_dict()
        return {k: state[k] for k in ("reward", "rng") if k in state}

    def load_fit_state(self, state: dict) -> None:
        if self.learner is not None:
            self.learner.load_state_dict(state["reward"])
        self.loop.rng.bit_generator.state = state["rng"]

    def state_dict(self) -> dict:
        """The loop's state: r_ψ and ρ̂_ξ (``reward``, absent where nothing is learned), 𝔅,
        the generator, the count of episodes not yet observed."""
        return self.loop.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.loop.load_state_dict(state)


class InlineRefit:
    """``refit="sync"``: the fit runs inside the call that reaches the refit point."""

    #: steps between two looks for a fit done elsewhere (None: never, the fit is done inline)
    poll_every: int | None = None

    def __init__(self, refit: RewardRefit):
        self.refit = refit
        self._done: Fitted | None = None

    @property
    def busy(self) -> bool:
        """Is a fit in progress? (never, inline)"""
        return False

    def start(self, episodes: list[Trajectory], fit: bool) -> None:
        """A refit point: the component has taken ``episodes`` in and observed them; ``fit``:
        𝔅 holds a set to fit on."""
        if fit:
            self._done = self.refit.fit()

    def collect(self) -> Fitted | None:
        """The fit done since the last call, if any (never waits)."""
        done, self._done = self._done, None
        return done

    def wait(self) -> Fitted | None:
        return self.collect()

    def load(self, state: dict) -> None:
        """The component was loaded with ``state``: nothing elsewhere to bring in line."""

    def close(self) -> None:
        """Nothing to stop."""


class ThreadRefit(InlineRefit):
    """``refit="background"``: the fit runs in a thread (its torch kernels release the GIL) on
    a frozen copy of 𝔅 while the caller keeps stepping with the previous reward. The thread
    changes the component's torch nets only; the per-step path reads the numpy copies taken
    when the fit is collected."""

    def __init__(self, refit: RewardRefit, poll_every: int):
        super().__init__(refit)
        self.poll_every = poll_every
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, episodes: list[Trajectory], fit: bool) -> None:
        if not fit:
            return
        frozen = self.refit.buffer.copy()  # the caller keeps adding episodes to the live 𝔅
        self._thread = threading.Thread(target=self._run, args=(frozen,), daemon=True)
        self._thread.start()

    def _run(self, buffer: TrajectoryBuffer) -> None:
        try:
            self._done = self.refit.fit(buffer)
        except BaseException as err:  # re-raised in the caller's thread by collect()
            self._error = err

    def collect(self) -> Fitted | None:
        if self.busy:
            return None
        return self.wait()

    def wait(self) -> Fitted | None:
        """Wait for a fit in progress; raise its error if it failed."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return super().collect()
