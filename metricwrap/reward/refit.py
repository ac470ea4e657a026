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

from ..data.replay import SampledRows, TrajectoryBuffer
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


#: a budgeted fit reads, of each trajectory, one random step in each of this many blocks
ROWS_PER_TRAJECTORY = 16
#: what a gradient step costs besides its rows (set sampling, torch dispatch, Adam), in rows
STEP_ROWS = 600
#: what a fit costs besides its gradient steps (σ over 256 sets, the held-out error, Ĵ and w),
#: in rows
FIT_ROWS = 3000


class RewardRefit:
    """Episodes in → fit → :class:`Fitted` out; :meth:`state_dict` in and out.

    Args:
        plan: the reward side of a plan (the wrappers': :func:`metricwrap.loader.
            wrapper_reward`).
        observation_space, action_space: one env's spaces.
        window: n_η·k, the latest trajectories Ĵ is the mean over.
        seed: seeds r_ψ's initial weights and the sampling of sets.
        budget: the fit's work per env step, in rows of r_ψ's forward and backward passes
            (None: every fit makes ``reward.updates`` gradient steps on whole trajectories,
            as the trainer's). Each finished episode of T steps earns ``budget``·T rows; a
            fit spends what it has earned: it reads ``ROWS_PER_TRAJECTORY`` sampled steps of
            each trajectory (:class:`SampledRows`) and makes as many gradient steps as the
            rows earned and not yet spent pay for (at most ``reward.updates``), each costing
            its expected rows plus ``STEP_ROWS``, the fit ``FIT_ROWS`` besides; a refit point
            that cannot pay for one step fits nothing (its rows stay earned). Counted in
            env steps, not time: the fits are the same on any machine, given the seed.
            Under ``reward.fit_loss: rrd`` a fit reads every step (RRD decomposes each ν
            over subsequences of the whole trajectory), and pays for each.
    """

    def __init__(
        self,
        plan: RewardPlan,
        observation_space: gym.Space,
        action_space: gym.Space,
        *,
        window: int,
        seed: int = 0,
        budget: float | None = None,
    ):
        if budget is not None and not budget > 0:
            raise ValueError(
                f"refit_budget: expected a positive number of rows per env step, or None; "
                f"got {budget!r}"
            )
        self.loop = RewardLoop(
            plan, observation_space, action_space, learner_seed=seed, rng_seed=seed
        )
        self.plan, self.metric, self.window = plan, plan.metric, window
        self.exact, self.learner, self.learns = self.loop.exact, self.loop.learner, self.loop.learns
        self.buffer, self.dim = self.loop.buffer, self.loop.dim
        self.budget = budget
        # rows read of each trajectory: RRD's subsequences are of the whole trajectory
        self.rows = ROWS_PER_TRAJECTORY if plan.settings.fit_loss != "rrd" else 2**62
        self.earned = 0.0  # rows the finished episodes earned (budget · their steps)
        self.spent = 0.0  # rows the fits spent
        self.gradient_steps = 0  # made by this component's fits (a count for benches)

    def add(self, episodes: list[Trajectory]) -> list[Trajectory]:
        """Store finished episodes with their ν (r_ψ's statistics wait for :meth:`observe`)."""
        if self.budget is not None:
            self.earned += self.budget * sum(ep.length for ep in episodes)
        return self.loop.add(episodes, observe=False)

    def observe(self) -> None:
        """Fold the episodes added since the last call into r_ψ's input statistics."""
        self.loop.observe()

    @property
    def ready(self) -> bool:
        """Does 𝔅 hold a set (n_η trajectories) to fit on?"""
        return len(self.buffer) >= self.metric.set_size

    def fit(self, buffer: TrajectoryBuffer | None = None) -> Fitted | None:
        """Refit r_ψ and ρ̂_ξ on 𝔅 (or a frozen copy of it), then Ĵ and w at the new reward;
        None where the budget pays for no gradient step (nothing changed). Under a budget the
        fit and Ĵ's learned returns read sampled rows (:class:`SampledRows`)."""
        b = self.buffer if buffer is None else buffer
        if self.budget is None or self.learner is None:
            stats = self.loop.fit(buffer)
            if self.learner is not None:
                self.gradient_steps += self.plan.settings.updates
            j_hat, weights = self.weights(buffer)
            return Fitted(j_hat, weights, stats)
        step = self.step_rows(b)
        updates = min(self.plan.settings.updates, int((self.available - FIT_ROWS) // step))
        if updates < 1:
            return None
        self.spent += FIT_ROWS + updates * step
        self.gradient_steps += updates
        sampled = SampledRows(b, self.rows, self.loop.rng)
        stats = self.loop.fit(sampled, updates)
        j_hat, weights = self.weights(sampled)
        return Fitted(j_hat, weights, stats)

    @property
    def available(self) -> float:
        """Rows earned and not yet spent."""
        return self.earned - self.spent

    def step_rows(self, buffer: TrajectoryBuffer) -> float:
        """What one budgeted gradient step costs, in rows: ``STEP_ROWS`` plus the rows it is
        expected to read, each trajectory of 𝔅 being in the union of n_B sets of n_η with
        probability 1 − (1 − n_η/n)^n_B, with min(T, ``ROWS_PER_TRAJECTORY``) rows (every
        row under RRD)."""
        n, size = len(buffer), self.metric.set_size
        drawn = 1.0 - (1.0 - min(size, n) / n) ** self.plan.outer.batch_sets
        rows = np.minimum([len(o) for o in buffer.obs], self.rows).sum()
        return STEP_ROWS + drawn * float(rows)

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
        ``buffer``; R̂_ψ(η) where it is a :class:`SampledRows`), in ν's order: ``(D,)``."""
        b = self.buffer if buffer is None else buffer
        idx = np.sort(self.loop.recent(self.window, b))
        if len(idx) == 0:
            raise RuntimeError("j_hat() needs finished episodes in the buffer")
        learned = None
        if isinstance(b, SampledRows):  # R̂_ψ(η) from the sampled rows of each trajectory
            batch = b.gather(idx[None, :], self.plan.gamma)
            rows = self.learner.rewards(batch.obs, batch.action) * batch.discount[:, None]
            returns = rows.new_zeros(len(idx), self.learner.dim).index_add_(0, batch.row_traj, rows)
            learned = chain_rule.returns_j_hat(returns)
        elif self.learner is not None:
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
        kept = {k: state[k] for k in ("reward", "rng") if k in state}
        return {**kept, "spent": self.spent, "gradient_steps": self.gradient_steps}

    def load_fit_state(self, state: dict) -> None:
        if self.learner is not None:
            self.learner.load_state_dict(state["reward"])
        self.loop.rng.bit_generator.state = state["rng"]
        self.spent = float(state["spent"])
        self.gradient_steps = int(state["gradient_steps"])

    def state_dict(self) -> dict:
        """The loop's state — r_ψ and ρ̂_ξ (``reward``, absent where nothing is learned), 𝔅,
        the generator, the count of episodes not yet observed — and the budget's rows earned
        and spent."""
        return {**self.loop.state_dict(), "earned": self.earned, "spent": self.spent}

    def load_state_dict(self, state: dict) -> None:
        self.loop.load_state_dict(state)
        self.earned = float(state.get("earned", 0.0))
        self.spent = float(state.get("spent", 0.0))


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
