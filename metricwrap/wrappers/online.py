"""Online reward learning: the schedule and the publishing of the reward both wrappers share.

An agent trained by someone else's code (SB3, a CleanRL loop) steps the env; the wrapper sees
every transition and learns the reward from the declared metric as episodes finish, through
the refit component :class:`~metricwrap.reward.refit.RewardRefit`:

1. each finished episode η is recorded whole (the fields ν reads) and stored with ν(η) in the
   replay buffer 𝔅 (capacity ``outer.replay_capacity``);
2. every k finished episodes (a *refit point*) r_ψ's input statistics take in the new episodes
   and, once 𝔅 holds at least n_η trajectories, r_ψ and ρ̂_ξ are refitted, in as many gradient
   steps as the refit budget (rows per env step, counted in env steps) pays for;
3. each refit gives Ĵ and the chain-rule weights w = ∇ρ̂(Ĵ) (:mod:`metricwrap.reward.chain_rule`),
   published with the new reward as one object, so that the scalar reward w · r(s, a) has, to
   first order around Ĵ, the policy gradient of ρ̂(J(π)): ∇_θ ρ̂(J) = ∇ρ̂(J) · ∇_θ J. γ is the
   spec's ``reward.gamma`` (default: the agent's ``agent.params.gamma``, else 0.99).

Every ν component reaches the user, D′ = D, in ν's order: under ``reward.decompose: auto`` the
components that decompose are their exact per-step terms r_t = e_t (:mod:`.step`), read from
the step the wrapper sees; r_ψ learns the rest (:func:`metricwrap.loader.wrapper_reward`).
With every component exact nothing is learned, and w = ∇ρ(mean ν) over the latest episodes.

Before the first refit the learned rewards are those of the *untrained* network (small, near
zero, not informative) and w = (1/D, …, 1/D), the gradient of the untrained polynomial ρ̂. The
optimistic policy update of Algorithm 1 is not done here: the policy belongs to the user's code.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, NamedTuple

import gymnasium as gym
import numpy as np
import torch

from ..data.trajectory import Trajectory
from ..loader import resolve, wrapper_reward
from ..plan import Plan
from ..reward import FitStats
from ..reward.network import NumpyReward
from ..reward.refit import Fitted, InlineRefit, RewardRefit, ThreadRefit
from ..spec import Spec
from .step import Step, exact_rewards, merge, one_step_fields
from .worker import ProcessRefit

Refit = Literal["sync", "background", "process"]
POLL_EVERY = 32  # asynchronous refits: steps between two looks for a finished fit
#: the refits' default work per env step, in rows of r_ψ's forward and backward passes (about
#: a microsecond each on one core): a fifth of a 40–50 µs env step (Reacher, Acrobot)
REFIT_BUDGET = 8.0

#: the refit servers by name: (the component, the spec, its spaces, seed) → server
SERVERS: dict[str, Callable[..., Any]] = {
    "sync": lambda refit, spec, obs_space, act_space, seed: InlineRefit(refit),
    "background": lambda refit, spec, obs_space, act_space, seed: ThreadRefit(refit, POLL_EVERY),
    "process": lambda refit, spec, obs_space, act_space, seed: ProcessRefit(
        refit, spec, obs_space, act_space, seed, POLL_EVERY
    ),
}


class _Current(NamedTuple):
    """What the per-step path reads, replaced as one object (never half-updated)."""

    reward: NumpyReward | None  # r_ψ(s, a) in numpy, a batch (None: nothing is learned)
    one: Callable[[np.ndarray, np.ndarray], np.ndarray] | None  # the same for one (s, a)
    weights: np.ndarray  # w = ∇ρ̂(Ĵ), (D,)
    j_hat: np.ndarray  # Ĵ, (D,)


class OnlineReward:
    """The wrappers' refit schedule and published reward, fed with finished episodes.

    Args:
        spec: a Spec (or its resolved Plan): the metric, ``reward``, ``outer`` (replay
            capacity, n_B, K) and the learned returns' γ (``reward.gamma``) are used; ``env``
            only for ``env.max_episode_steps``, the fixed length an exact ``mean`` needs.
        observation_space: one env's 1-D Box.
        action_space: one env's Box or Discrete (Discrete actions enter r_ψ one-hot).
        refit_every: k, finished episodes between refits (default ``outer.new_trajectories``,
            n_E, the trajectories Algorithm 1 adds between two reward fits).
        seed: seeds r_ψ's initial weights and the sampling of sets.
        refit: the refit server, picked once. ``"sync"`` (default): the refit runs inside the
            ``step`` that finishes the k-th episode — deterministic given the seed.
            ``"background"``: it runs in a thread (its torch kernels release the GIL, so on a
            second core) on a frozen copy of 𝔅 while the caller keeps stepping with the
            previous reward; ``"process"``: the same in a child process (:mod:`.worker`), off
            this process's GIL. Either way the new reward is looked for at episode ends and
            every ``POLL_EVERY`` steps and replaces the old one as one object; a refit point
            reached while a fit runs waits for the first episode to finish after it. Which
            step sees the new reward then depends on timing: not deterministic. Given the same
            refit points (e.g. :meth:`wait` after each step), rewards, weights and state are
            the synchronous mode's exactly. :meth:`close` (the wrappers' ``env.close()``)
            stops a child; a failed or killed one raises RunError at the next look.
        refit_budget: the refits' work per env step, in rows of r_ψ's forward and backward
            passes (:class:`~metricwrap.reward.refit.RewardRefit`); None: every refit makes
            ``reward.updates`` gradient steps on whole trajectories, as the trainer does.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
        ...     "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}\\n"
        ...     "reward: {decompose: learned}")
        >>> env = gym.make("Pendulum-v1")
        >>> online = OnlineReward(spec, env.observation_space, env.action_space)
        >>> online.vector_rewards(np.zeros((4, 3)), np.zeros((4, 1))).shape
        (4, 1)
        >>> online.weights.tolist()
        [1.0]
    """

    def __init__(
        self,
        spec: Spec | Plan,
        observation_space: gym.Space,
        action_space: gym.Space,
        *,
        refit_every: int | None = None,
        seed: int = 0,
        refit: Refit = "sync",
        refit_budget: float | None = REFIT_BUDGET,
    ):
        if refit not in SERVERS:
            raise ValueError(f"refit: expected 'sync', 'background' or 'process'; got {refit!r}")
        if not isinstance(spec, (Spec, Plan)):
            raise TypeError(f"spec: expected a metricwrap Spec; got {type(spec).__name__}")
        if refit_every is not None and (not isinstance(refit_every, int) or refit_every < 1):
            raise ValueError(
                f"refit_every: expected a positive int (finished episodes between "
                f"refits); got {refit_every!r}"
            )
        plan = spec if isinstance(spec, Plan) else resolve(spec)
        self.spec, self.metric = plan.spec, plan.metric
        self.info_keys = self.metric.info_keys
        self.refit_every = refit_every or plan.spec.outer.new_trajectories
        self.window = self.metric.set_size * self.refit_every  # n_η·k: Ĵ's and ρ's episodes
        self.component = RewardRefit(
            wrapper_reward(plan),
            observation_space,
            action_space,
            window=self.window,
            seed=seed,
            budget=refit_budget,
        )
        loop = self.component.loop
        self.learner, self.buffer, self.dim = loop.learner, loop.buffer, loop.dim
        self.exact = loop.exact
        self.obs_dim, self.act_dim, self.encoder = loop.obs_dim, loop.encoder.dim, loop.encoder
        self.gamma = plan.reward.gamma
        self.episodes = 0  # finished episodes received
        self.pending = 0  # of which since the last refit point
        self.refits = 0  # refits done
        self.refit = refit
        self.last_fit: FitStats | None = None
        # a Box action's clip goes into the one-pair path's normaliser; a Discrete action's
        # one-hot row is looked up in the encoder's own rows, made once (not an eye per step)
        self._bounds = self.encoder.bounds
        self._one_hot = None
        if self.encoder.discrete:
            self._start = int(action_space.start)
            self._one_hot = self.encoder.encode(np.arange(action_space.n) + self._start)
        self._flat_action = not self.encoder.discrete and len(action_space.shape) != 1
        if self.exact is not None:  # one step's exact and learned rewards, merged in ν's order
            self._merged = np.empty(self.dim, np.float32)
            self._exact_index = np.array(self.exact.index)
            self._learned_index = np.array(self.exact.learned)
        self._publish(
            np.full(self.dim, 1.0 / self.dim, dtype=np.float32),
            np.zeros(self.dim, dtype=np.float32),
        )
        self._new: list[Trajectory] = []  # finished since the last refit point
        # ν of the latest finished episodes that are still in 𝔅, newest last: the running ρ
        self._latest: deque[np.ndarray] = deque(maxlen=min(self.window, self.buffer.capacity))
        self.server = SERVERS[refit](
            self.component, self.spec, observation_space, action_space, seed
        )
        self._countdown = POLL_EVERY
        if self.server.poll_every is not None:
            # the serving strategy is picked here, once: a fit done elsewhere is looked for
            # every poll_every steps (and at every episode end); inline fits need no look
            self.rewards = self._polled(self.rewards)
            self.reward_one = self._polled(self.reward_one)

    @property
    def weights(self) -> np.ndarray:
        """w = ∇ρ̂(Ĵ), the chain-rule weights of the scalar reward ``(D,)``."""
        return self._current.weights

    @property
    def j_hat(self) -> np.ndarray:
        """Ĵ, the estimate of the expected return the weights were taken at ``(D,)``."""
        return self._current.j_hat

    # ---- per step ------------------------------------------------------------------------

    def vector_rewards(self, obs: np.ndarray, actions: Any) -> np.ndarray:
        """The learned rewards r(s_t, a_t) for a batch in one pass: ``(B, obs_dim)``,
        ``(B, ...)`` → ``(B, D − k)`` float32 (k exact components); the target-smoothed mix
        mix·r_ψ + (1 − mix)·r_ψ⁻ the agent is trained on, in numpy on weights copied after
        each refit (no torch call per step)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        current = self._current
        if current.reward is None:
            return np.zeros((len(obs), 0), np.float32)
        return current.reward(obs, self.encoder.encode(actions).reshape(len(obs), -1))

    def rewards(
        self, obs: np.ndarray, actions: Any, step: Step | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(vector rewards (B, D), scalar rewards w · r (B,))`` from one consistent reward
        (the vector wrapper's per-step path); ``step``: what the env's step returned, which
        the exact terms read (needed where there are any)."""
        current = self._current  # read once: an asynchronous refit replaces it as a whole
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        vec = None
        if current.reward is not None:
            vec = current.reward(obs, self.encoder.encode(actions).reshape(len(obs), -1))
        if self.exact is not None:
            vec = merge(self.exact, exact_rewards(self.exact, obs, actions, step), vec)
        return vec, vec @ current.weights

    def reward_one(
        self, obs: np.ndarray, action: Any, step: Step | None = None
    ) -> tuple[np.ndarray, float]:
        """``(r(s, a) (D,), w · r(s, a))`` of one step, ``obs`` a flat ``(obs_dim,)`` array and
        ``action`` one action of the space: the single-env wrapper's per-step path, the
        numbers of :meth:`rewards` at batch 1 (to float32 precision); the learned part in
        about a third of its time (:meth:`NumpyReward.one`), the exact terms from their
        per-step expressions compiled once (:meth:`ExactTerms.rewards_one`)."""
        current = self._current  # read once: an asynchronous refit replaces it as a whole
        vec = None
        if current.one is not None:
            encoded = action
            if self._one_hot is not None:
                try:
                    encoded = self._one_hot[action - self._start]
                except (IndexError, TypeError):  # not an integer index: as the encoder takes it
                    encoded = self.encoder.encode(action)
            elif self._flat_action:
                encoded = np.asarray(action).reshape(-1)
            vec = current.one(obs, encoded)
        if self.exact is not None:
            values = self.exact.rewards_one(one_step_fields(self.exact, obs, action, step))
            if values is None:  # left to the walker, or an error it words
                values = exact_rewards(self.exact, obs[None], np.asarray(action)[None], step)[0]
            if vec is None:
                vec = values
            else:
                out = self._merged
                out[self._exact_index] = values
                out[self._learned_index] = vec
                vec = out.copy()
        return vec, float(vec.dot(current.weights))

    def _polled(self, per_step: Callable) -> Callable:
        """``per_step`` that first counts down to the next look for a finished fit."""

        def polled(*args: Any) -> Any:
            self._countdown -= 1
            if self._countdown <= 0:
                self._collect()
            return per_step(*args)

        return polled

    def _publish(self, weights: np.ndarray, j_hat: np.ndarray) -> None:
        """Replace what the per-step path reads (the numpy reward, w, Ĵ) as one object."""
        if self.learner is None:
            self._current = _Current(None, None, weights, j_hat)
            return
        reward = self.learner.numpy_rewards()
        self._current = _Current(reward, reward.one(*self._bounds), weights, j_hat)

    def scalarize(self, vector_rewards: np.ndarray) -> np.ndarray:
        """w · r: ``(..., D)`` → ``(...)``."""
        return np.asarray(vector_rewards, dtype=np.float32) @ self.weights

    def rho_hat_fn(self):
        """ρ̂ as a differentiable function ``(..., D)`` → ``(...)`` (for a vector critic)."""
        return self.component.loop.rho_hat_fn()

    # ---- per finished episode: the schedule ----------------------------------------------

    def add_episodes(self, trajectories: list[Trajectory]) -> float:
        """Store finished episodes with their ν; refit at every k-th. Returns the running
        true metric ρ(mean ν) over the n_η·k latest finished episodes, these included."""
        if self.exact is not None:
            self.exact.check_lengths(trajectories)
        self.component.add(trajectories)
        self.episodes += len(trajectories)
        self.pending += len(trajectories)
        self._new += trajectories
        self._latest.extend(t.nu for t in trajectories)
        self._collect()
        if self.pending >= self.refit_every:
            self._refit_point()
        return float(self.metric.score(np.array(self._latest)))

    def recent_nus(self, count: int) -> np.ndarray:
        """ν of the ``count`` most recently finished episodes still in the buffer, newest
        first, ``(≤ count, D)``: the true metric of the training episodes is
        ``metric.score(recent_nus(n))``."""
        return self.component.recent_nus(count)

    def episode_info(self, nu: np.ndarray, rho: float) -> dict[str, Any]:
        """What an episode's last step adds to ``info["metric"]``: its ν by component name,
        the running ρ over the n_η·k latest episodes, the refits done and the last fit's
        statistics."""
        fit = {} if self.last_fit is None else self.last_fit.as_dict()
        return {
            "nu": {name: float(v) for name, v in zip(self.metric.names, nu)},
            "rho": rho,
            "refits": self.refits,
            "fit": fit,
        }

    def _refit_point(self) -> None:
        if self.server.busy:
            return  # a fit still runs: this refit point waits for an episode
        self.wait()
        self.component.observe()
        self.pending = 0
        new, self._new = self._new, []
        self.server.start(new, self.component.ready)
        self._collect()

    def _collect(self) -> None:
        """Take a finished fit in, if there is one (never waits)."""
        self._countdown = POLL_EVERY
        self._take(self.server.collect())

    def _take(self, fitted: Fitted | None) -> None:
        """Publish a fit's reward, Ĵ and w as one object."""
        if fitted is None:
            return
        self.last_fit = fitted.stats if self.learner is not None else None
        self._publish(fitted.weights, fitted.j_hat)
        self.refits += 1

    def wait(self) -> None:
        """Wait for a refit in progress to finish (and raise its error, if it failed)."""
        self._take(self.server.wait())

    def refresh(self) -> None:
        """Copy the reward nets into the per-step numpy path again (after changing
        ``learner.net`` or ``learner.target`` by hand; refits and loads do it themselves)."""
        self.wait()
        if self.learner is not None:
            self.learner._numpy = None
        self._publish(self._current.weights, self._current.j_hat)
        self.server.load(self.component.state_dict())

    def close(self) -> None:
        """Stop a refit process (a fit in progress is dropped; later refits raise RunError).
        The other servers have nothing to stop."""
        self.server.close()

    def update_weights(self) -> None:
        """Recompute Ĵ over the n_η·k most recent trajectories and w = ∇ρ̂(Ĵ) (by autograd)."""
        if len(self.buffer) == 0:
            raise RuntimeError("update_weights() needs finished episodes in the buffer")
        j_hat, weights = self.component.weights()
        self._publish(weights, j_hat)

    # ---- state ---------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything but the episode in progress; loads with ``torch.load(weights_only=True)``.
        A refit in progress is waited for."""
        self.wait()
        loop = self.component.state_dict()
        learned = {"learner": loop["reward"]} if "reward" in loop else {}
        return {
            "dims": [self.obs_dim, self.act_dim, self.dim],
            **learned,
            "buffer": loop["buffer"],
            "rng": loop["rng"],
            "budget": torch.tensor([loop["earned"], loop["spent"]], dtype=torch.float64),
            "episodes": self.episodes,
            "pending": self.pending,
            "refits": self.refits,
            "weights": torch.from_numpy(self.weights.copy()),
            "j_hat": torch.from_numpy(self.j_hat.copy()),
        }

    def load_state_dict(self, state: dict) -> None:
        self.wait()
        dims = [self.obs_dim, self.act_dim, self.dim]
        if list(state["dims"]) != dims:
            raise ValueError(
                f"state: saved for (obs_dim, act_dim, D) = {tuple(state['dims'])}, "
                f"this wrapper has {tuple(dims)}; load it into a wrapper of the "
                "same env and spec"
            )
        loop = {"buffer": state["buffer"], "rng": state["rng"], "unobserved": state["pending"]}
        if "budget" in state:
            loop["earned"], loop["spent"] = state["budget"].tolist()
        if "learner" in state:
            loop["reward"] = state["learner"]
        self.component.load_state_dict(loop)
        self.episodes, self.pending, self.refits = (
            int(state[k]) for k in ("episodes", "pending", "refits")
        )
        self._publish(state["weights"].numpy().copy(), state["j_hat"].numpy().copy())
        # the episodes not yet sent to a refit process are in the state's 𝔅: it gets them there
        self._new = []
        self._latest.clear()
        self._latest.extend(self.recent_nus(self._latest.maxlen)[::-1])
        self.server.load(self.component.state_dict())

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
