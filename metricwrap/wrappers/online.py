"""Online reward learning: the state both wrappers share.

An agent trained by someone else's code (SB3, a CleanRL loop) steps the env; the wrapper sees
every transition and learns the reward from the declared metric as episodes finish, through
the same :class:`~metricwrap.reward.loop.RewardLoop` as the trainer:

1. each finished episode η is recorded whole (the fields ν reads) and enters the loop: ν(η)
   is computed once and (η, ν(η)) enters the replay buffer 𝔅 (capacity
   ``outer.replay_capacity``);
2. every k finished episodes (a *refit point*) the reward network's input statistics take in the
   new episodes and, once 𝔅 holds at least n_η trajectories, r_ψ and ρ̂_ξ are refitted;
3. after each refit the chain-rule weights are recomputed (:mod:`metricwrap.reward.chain_rule`),

       w = ∇ρ̂(Ĵ),   Ĵ = mean of R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t) over the n_η·k latest trajectories

   so that the scalar reward w · r_ψ(s, a) has, to first order around Ĵ, the policy gradient of
   ρ̂(J(π)): ∇_θ ρ̂(J) = ∇ρ̂(J) · ∇_θ J. γ is the spec's ``reward.gamma`` (default: the agent's
   ``agent.params.gamma``, else 0.99).

Before the first refit the rewards are those of the *untrained* network (small, near zero, not
informative) and w = (1/D', …, 1/D'), the gradient of the untrained polynomial ρ̂. The
optimistic policy update of Algorithm 1 is not done here: the policy belongs to the user's code.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, NamedTuple

import gymnasium as gym
import numpy as np
import torch

from ..data.trajectory import Trajectory
from ..errors import RunError
from ..plan import Plan
from ..reward import FitStats
from ..reward.chain_rule import rho_gradient
from ..reward.loop import RewardLoop
from ..reward.network import NumpyReward
from ..spec import Spec
from .worker import FitWorker, as_torch

Refit = Literal["sync", "background", "process"]
REFITS = ("sync", "background", "process")
POLL_EVERY = 32  # process mode: steps between two looks at the child's pipe (and at episode ends)


class _Current(NamedTuple):
    """What the per-step path reads, replaced as one object (never half-updated)."""

    reward: NumpyReward  # r(s, a) in numpy, a batch
    one: Callable[[np.ndarray, np.ndarray], np.ndarray]  # the same for one (s, a)
    weights: np.ndarray  # w = ∇ρ̂(Ĵ), (D',)
    j_hat: np.ndarray  # Ĵ, (D',)


class OnlineReward:
    """The wrappers' reward loop and refit schedule, fed with finished episodes.

    Args:
        spec: the metric, ``reward``, ``outer`` (replay capacity, n_B, K) and the learned
            returns' γ (``reward.gamma``) are used; ``env`` is not.
        observation_space: one env's 1-D Box.
        action_space: one env's Box or Discrete (Discrete actions enter r_ψ one-hot).
        refit_every: k, finished episodes between refits (default ``outer.new_trajectories``,
            n_E, the trajectories Algorithm 1 adds between two reward fits).
        seed: seeds r_ψ's initial weights and the sampling of sets.
        refit: ``"sync"`` (default): the refit runs inside the ``step`` that finishes the k-th
            episode — deterministic given the seed. ``"background"``: it runs in a thread (its
            torch kernels release the GIL, so on a second core) on a frozen copy of 𝔅 while
            the caller keeps stepping with the previous reward, which is replaced as one
            object when the fit is done; a refit point reached while a fit runs waits for the
            first episode to finish after it. Which step sees the new reward then depends on
            timing: not deterministic. ``"process"``: the same, the fit in a child process
            (:mod:`.worker`: spawned, one torch thread, its own copy of 𝔅 fed with the new
            episodes at each refit point), so that its Python work does not hold this
            process's GIL; the new reward is looked for at episode ends and every
            ``POLL_EVERY`` steps, and a failed or killed child raises RunError there.
            :meth:`wait` blocks until a fit in progress is back; :meth:`close` (the wrappers'
            ``env.close()``) stops the child. Given the same refit points (e.g. ``wait()``
            after each), rewards, weights and state are the synchronous mode's exactly.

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
        refit: Refit = "sync",
    ):
        if refit not in REFITS:
            raise ValueError(f"refit: expected 'sync', 'background' or 'process'; got {refit!r}")
        if not isinstance(spec, Spec):
            raise TypeError(f"spec: expected a metricwrap Spec; got {type(spec).__name__}")
        if refit_every is not None and (not isinstance(refit_every, int) or refit_every < 1):
            raise ValueError(
                f"refit_every: expected a positive int (finished episodes between "
                f"refits); got {refit_every!r}"
            )
        plan = Plan.of(spec)
        self.spec, self.metric = spec, plan.metric
        self.info_keys = self.metric.info_keys
        self.loop = RewardLoop(
            _wrapper_plan(plan), observation_space, action_space, learner_seed=seed, rng_seed=seed
        )
        self.learner, self.buffer, self.dim = self.loop.learner, self.loop.buffer, self.loop.dim
        self.obs_dim, self.act_dim = self.loop.obs_dim, self.loop.encoder.dim
        self.gamma = plan.gamma
        self.refit_every = refit_every or spec.outer.new_trajectories
        self.episodes = 0  # finished episodes received
        self.pending = 0  # of which since the last refit point
        self.refits = 0  # refits done
        self.refit = refit
        self.last_fit: FitStats | None = None
        self._fit_thread: threading.Thread | None = None
        self._fit_error: BaseException | None = None
        encoder = self.loop.encoder
        # a Box action's clip goes into the one-pair path's normaliser; Discrete is encoded
        self._bounds = encoder.bounds
        self._encode_one = encoder.encode if encoder.discrete else None
        self._flat_action = not encoder.discrete and len(action_space.shape) != 1
        self._publish(
            np.full(self.dim, 1.0 / self.dim, dtype=np.float32),
            np.zeros(self.dim, dtype=np.float32),
        )
        self._worker: FitWorker | None = None
        self._unsent: list[Trajectory] = []  # process mode: episodes the child has not got
        self._countdown = POLL_EVERY
        if refit == "process":
            self._worker = FitWorker(spec, observation_space, action_space, self.refit_every, seed)

    @property
    def weights(self) -> np.ndarray:
        """w = ∇ρ̂(Ĵ), the chain-rule weights of the scalar reward ``(D',)``."""
        return self._current.weights

    @property
    def j_hat(self) -> np.ndarray:
        """Ĵ, the estimate of the expected learned return the weights were taken at."""
        return self._current.j_hat

    # ---- per step ------------------------------------------------------------------------

    def vector_rewards(self, obs: np.ndarray, actions: Any) -> np.ndarray:
        """r(s_t, a_t) for a batch in one pass: ``(B, obs_dim)``, ``(B, ...)`` → ``(B, D')``
        float32; the target-smoothed mix mix·r_ψ + (1 − mix)·r_ψ⁻ the agent is trained on, in
        numpy on weights copied after each refit (no torch call per step)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        act = self.loop.encoder.encode(actions).reshape(len(obs), -1)
        return self._current.reward(obs, act)

    def rewards(self, obs: np.ndarray, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(vector rewards (B, D'), scalar rewards w · r (B,))`` from one consistent reward
        (the per-step path of the wrappers)."""
        if self._worker is not None:
            self._tick()
        current = self._current  # read once: a background refit replaces it as a whole
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        vec = current.reward(obs, self.loop.encoder.encode(actions).reshape(len(obs), -1))
        return vec, vec @ current.weights

    def reward_one(self, obs: np.ndarray, action: Any) -> tuple[np.ndarray, float]:
        """``(r(s, a) (D',), w · r(s, a))`` of one pair, ``obs`` a flat ``(obs_dim,)`` array and
        ``action`` one action of the space: the single-env wrapper's per-step path, the
        numbers of :meth:`rewards` at batch 1 (to float32 precision) in about a third of its
        time (:meth:`NumpyReward.one`)."""
        if self._worker is not None:
            self._tick()
        current = self._current  # read once: a background refit replaces it as a whole
        if self._encode_one is not None:
            action = self._encode_one(action)
        elif self._flat_action:
            action = np.asarray(action).reshape(-1)
        vec = current.one(obs, action)
        return vec, float(vec.dot(current.weights))

    def _tick(self) -> None:
        """Process mode, per step: look at the child's pipe every ``POLL_EVERY`` steps."""
        self._countdown -= 1
        if self._countdown <= 0:
            self._poll()

    def _publish(self, weights: np.ndarray, j_hat: np.ndarray) -> None:
        """Replace what the per-step path reads (the numpy reward, w, Ĵ) as one object."""
        reward = self.learner.numpy_rewards()
        self._current = _Current(reward, reward.one(*self._bounds), weights, j_hat)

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
        self.loop.add(trajectories, observe=False)
        self.episodes += len(trajectories)
        self.pending += len(trajectories)
        if self._worker is not None:
            self._unsent += trajectories
            self._poll()
        if self.pending < self.refit_every:
            return False
        self._refit_point()
        return True

    def recent_nus(self, count: int) -> np.ndarray:
        """ν of the ``count`` most recently finished episodes still in the buffer, newest
        first, ``(≤ count, D)``: the true metric of the training episodes is
        ``metric.score(recent_nus(n))``."""
        if len(self.buffer) == 0:
            return np.zeros((0, self.metric.dim))
        return self.buffer.nus[self.loop.recent(count)]

    def _refit_point(self) -> None:
        if self._fitting():
            return  # a background fit still runs: this refit point waits for an episode
        self.wait()
        self.loop.observe()
        self.pending = 0
        fit = len(self.buffer) >= self.metric.set_size
        if self._worker is not None:  # the child takes the episodes in as this loop did
            self._worker.refit(self._unsent, fit)
            self._unsent = []
            return
        if not fit:
            return
        if self.refit == "sync":
            self._fit(self.buffer)
            return
        frozen = self.buffer.copy()  # the caller keeps adding episodes to the live buffer
        self._fit_thread = threading.Thread(target=self._background_fit, args=(frozen,))
        self._fit_thread.daemon = True
        self._fit_thread.start()

    def _fit(self, buffer: Any) -> None:
        """Refit, then publish the new reward, Ĵ and w as one object."""
        self.last_fit = self.loop.fit(buffer)
        j_hat, weights = self._weights(buffer)
        self._publish(weights, j_hat)
        self.refits += 1

    def _fitting(self) -> bool:
        """Whether a background fit (thread or process) is still running."""
        if self._worker is not None:
            self._poll()
            return self._worker.pending
        return self._fit_thread is not None and self._fit_thread.is_alive()

    def _poll(self) -> None:
        """Process mode: take a finished fit in, if its answer is there (never waits)."""
        self._countdown = POLL_EVERY
        answer = self._worker.poll()
        if answer is not None:
            self._take(answer)

    def _take(self, answer: tuple) -> None:
        """Mirror the child's fit (learner, set-sampling rng), then publish its reward, Ĵ and w
        as one object."""
        learner, rng, j_hat, weights, stats = answer
        self.learner.load_state_dict(as_torch(learner))
        self.loop.rng.bit_generator.state = rng
        self.last_fit = stats
        self._publish(weights, j_hat)
        self.refits += 1

    def _background_fit(self, buffer: Any) -> None:
        try:
            self._fit(buffer)
        except BaseException as err:  # re-raised in the caller's thread by wait()
            self._fit_error = err

    def wait(self) -> None:
        """Wait for a background refit to finish (and raise its error, if it failed)."""
        if self._worker is not None:
            answer = self._worker.wait()
            if answer is not None:
                self._take(answer)
            return
        if self._fit_thread is not None:
            self._fit_thread.join()
            self._fit_thread = None
        if self._fit_error is not None:
            err, self._fit_error = self._fit_error, None
            raise err

    def refresh(self) -> None:
        """Copy the reward nets into the per-step numpy path again (after changing
        ``learner.net`` or ``learner.target`` by hand; refits and loads do it themselves)."""
        self.wait()
        self.learner._numpy = None
        self._publish(self._current.weights, self._current.j_hat)
        self._push()

    def close(self) -> None:
        """Process mode: stop the child (a fit in progress is dropped; later refits raise
        RunError). The other modes have nothing to stop."""
        if self._worker is not None:
            self._worker.close()

    def _push(self) -> None:
        """Process mode: make the child's loop this one's (after a load or a change by hand).
        The episodes not yet sent are in the state's 𝔅: the child gets them there."""
        if self._worker is not None:
            self._worker.load(self.state_dict())
            self._unsent = []

    def update_weights(self) -> None:
        """Recompute Ĵ = mean R(η) over the n_η·k most recent trajectories and w = ∇ρ̂(Ĵ)
        (by autograd)."""
        if len(self.buffer) == 0:
            raise RuntimeError("update_weights() needs finished episodes in the buffer")
        j_hat, weights = self._weights(self.buffer)
        self._publish(weights, j_hat)

    def _weights(self, buffer: Any) -> tuple[np.ndarray, np.ndarray]:
        j_hat = self.loop.j_hat(self.metric.set_size * self.refit_every, buffer)
        try:
            grad = rho_gradient(self.learner.rho_hat, j_hat)
        except ValueError as err:
            raise RunError(str(err)) from None
        return j_hat.numpy().astype(np.float32), grad.numpy().astype(np.float32)

    # ---- state ---------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything but the episode in progress; loads with ``torch.load(weights_only=True)``.
        A background refit in progress is waited for."""
        self.wait()
        loop = self.loop.state_dict()
        return {
            "dims": [self.obs_dim, self.act_dim, self.dim],
            "learner": loop["reward"],
            "buffer": loop["buffer"],
            "rng": loop["rng"],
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
                f"state: saved for (obs_dim, act_dim, D') = {tuple(state['dims'])}, "
                f"this wrapper has {tuple(dims)}; load it into a wrapper of the "
                "same env and spec"
            )
        self.loop.load_state_dict(
            {
                "reward": state["learner"],
                "buffer": state["buffer"],
                "rng": state["rng"],
                "unobserved": state["pending"],  # added since the last refit point
            }
        )
        self.episodes, self.pending, self.refits = (
            int(state[k]) for k in ("episodes", "pending", "refits")
        )
        self._publish(state["weights"].numpy().copy(), state["j_hat"].numpy().copy())
        self._push()

    def save(self, path: str | Path) -> None:
        """``torch.save(self.state_dict(), path)``."""
        torch.save(self.state_dict(), path)

    def load(self, path: str | Path) -> None:
        """Restore what :meth:`save` wrote (``weights_only=True``: no code runs)."""
        self.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))


def _wrapper_plan(plan: Plan) -> Plan:
    """The wrappers learn the spec's own D′ (``reward.dim``, default D) whatever
    ``train.method`` says: the method belongs to the user's code."""
    from dataclasses import replace

    dim = plan.spec.reward.dim or plan.metric.dim
    return replace(plan, reward_dim=dim, reward=plan.spec.reward)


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
