"""The PPO agent with a vector critic and a metric-aware advantage (the inner loop of LR4GPM).

Read top to bottom: `act` (one batch of env-ready actions), `collect` (a rollout from an env
runner, into a `RolloutStorage`), `update` (advantages and returns, then the clipped surrogate
on the actor and per-component L2 on the critic — on tensors, in `.update`), `clone` and the
checkpoint.

The objective is ρ̂(J(π)) with J the D-vector of expected learned returns, so the critic has D
outputs and the scalar advantage comes from ρ̂ (``advantage: paper`` or ``chain_rule``).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ...data.actions import ActionEncoder
from ..networks import MLP, NumpyActor
from ..normalizer import RunningNormalizer
from ..protocol import AgentConfigError, Learned, RhoHat
from ..rollout import Rollout
from ..schedule import Schedule
from . import stacked
from .bounds import read_action_space
from .config import PPOConfig
from .per_agent import agent_advantages, agent_rewards, factorised_log_prob_entropy
from .storage import RolloutStorage
from .update import Batch, minibatch_epochs, ppo_advantages, reinforce_step, update_stats


class PPOAgent:
    """PPO agent: Gaussian (state-independent log-std) or categorical actor, D-output critic.

    Args:
        observation_space: a 1-D `gymnasium.spaces.Box`.
        action_space: a 1-D `Box` or a `Discrete`.
        reward_dim: D, the number of reward components the critic predicts.
        config: the hyperparameters.
        seed: seeds every random draw (initial weights, action noise, minibatch order).

    Example:
        >>> import numpy as np
        >>> from gymnasium.spaces import Box
        >>> agent = PPOAgent(Box(-1, 1, (3,)), Box(-1, 1, (2,)), reward_dim=2,
        ...                  config=PPOConfig(hidden_sizes=[16]), seed=0)
        >>> obs = np.zeros((4, 3), dtype=np.float32)
        >>> agent.act(obs).shape
        (4, 2)
        >>> agent.act(obs, deterministic=True)[0].tolist()
        [0.0, 0.0]
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        reward_dim: int,
        config: PPOConfig,
        seed: int,
    ) -> None:
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"PPOAgent needs a 1-D Box observation space; got {observation_space}")
        self.discrete, self.act_dim, self.distribution, self.bounds = read_action_space(
            action_space, config.distribution, config.rescale_actions
        )
        if reward_dim < 1:
            raise ValueError(f"reward_dim must be at least 1; got {reward_dim}")
        if config.per_agent and self.discrete:
            raise AgentConfigError(
                "agent.params.per_agent makes each dimension of a Box action an agent; a "
                "Discrete action has one dimension — remove per_agent"
            )
        self.observation_space = observation_space
        self.action_space = action_space
        self.obs_dim = observation_space.shape[0]
        self.reward_dim = reward_dim
        self.config = config
        self.generator = torch.Generator().manual_seed(seed)

        hidden, activation = list(config.hidden_sizes), config.activation
        box = {} if self.bounds is None else self.bounds.actor_kwargs()
        self.actor = config.actor.build(
            self.obs_dim, action_space, hidden, activation, float(config.init_log_std),
            self.generator, **box,
        )  # fmt: skip
        if config.actor.init_action is not None:
            self._set_initial_action(config.actor.init_action)
        # per agent: V_i,d(s) of every agent i and component d, laid out (A, D) row-major
        self.value_dim = reward_dim * (self.act_dim if config.per_agent else 1)
        self.critic = MLP(self.obs_dim, hidden, self.value_dim, activation, 1.0, self.generator)
        self.trained_steps = 0  # transitions updated on: the clock of the schedules
        self.log_std_schedule = self._log_std_schedule()
        self.lr_schedule: Schedule | None = (
            None if config.lr_anneal is None else config.lr_anneal.schedule(1.0)
        )
        # Two optimisers for the paper's two learning rates (l_a, l_c); fused Adam takes about
        # an eighth off an update of small MLPs on CPU.
        lr = config.learning_rate
        groups = config.actor.param_groups(self.actor, lr)
        self.actor_optimizer = torch.optim.Adam(groups, lr=lr, eps=1e-5, fused=True)
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_learning_rate, eps=1e-5, fused=True
        )
        self.obs_normalizer = RunningNormalizer((self.obs_dim,))
        self._snapshot: NumpyActor | None = None
        self._encoder = ActionEncoder(action_space)

    def _log_std_schedule(self) -> Schedule | None:
        """log σ's schedule (σ then not learned), or None where σ is learned."""
        anneal = self.config.log_std_anneal
        if anneal is None:
            return None
        if self.actor.log_std is None:
            raise AgentConfigError(
                "agent.params.log_std_anneal schedules a Gaussian's σ; this policy has none "
                f"(a {'Discrete action space' if self.discrete else 'beta policy'}) — "
                "remove log_std_anneal"
            )
        self.actor.log_std.requires_grad_(False)  # Adam skips a parameter without grad
        return anneal.schedule(float(self.config.init_log_std))

    # ---- acting ---------------------------------------------------------------------------

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Env-ready actions for observations ``(N, obs_dim)`` (or one ``(obs_dim,)``).

        Box actions are clipped to the bounds (float32 ``(N, act_dim)``); Discrete actions are
        int64 ``(N,)``. Sampling draws from the agent's generator.
        """
        obs = np.asarray(obs, dtype=np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}); got {obs.shape}")
        policy, x = self._numpy_actor(), self._normalize_numpy(batch)
        if deterministic:
            actions = policy.mode(x)
        else:
            actions = policy.sample(x, self._draws((batch.shape[0],)))
        if not self.discrete:
            actions = self.bounds.to_env(actions)
        return actions[0] if obs.ndim == 1 else actions

    def _numpy_actor(self) -> NumpyActor:
        # Copied once per parameter change, not once per step.
        if self._snapshot is None:
            self._snapshot = self.actor.snapshot()
        return self._snapshot

    def _draws(self, shape: tuple[int, ...]) -> np.ndarray | np.random.Generator:
        """Random draws for `NumpyActor.sample`: uniforms (categorical), normals (Gaussian) or,
        for a Beta (no fixed number of draws per sample), a numpy Generator seeded from the
        agent's torch generator."""
        if self.discrete:
            return torch.rand(shape, generator=self.generator).numpy()
        if self.distribution == "beta":
            seed = torch.randint(2**62, (1,), generator=self.generator).item()
            return np.random.default_rng(seed)
        return torch.randn((*shape, self.act_dim), generator=self.generator).numpy()

    def _normalize_numpy(self, obs: np.ndarray) -> np.ndarray:
        return self.obs_normalizer.normalize_numpy(obs) if self.config.norm_obs else obs

    def _normalize(self, obs: torch.Tensor) -> torch.Tensor:
        return self.obs_normalizer.normalize(obs) if self.config.norm_obs else obs

    # ---- collecting -----------------------------------------------------------------------

    def collect(
        self,
        runner: Any,
        num_steps: int | None = None,
        phase: str = "train",
        episodes: int | None = None,
    ) -> Rollout:
        """Step `runner` (same-step autoreset) `num_steps` times with the current policy.

        With ``episodes``, stop early at the first step where every env has finished its share
        (⌈episodes / N⌉) of episodes — ``num_steps`` is then the most it may take — so that a
        rollout can serve both as a candidate's evaluation and as its next training batch.

        Per step only the actor runs, in numpy on weights copied once; the random draws for the
        whole rollout come from one call. Critic values, bootstrap values and log-probabilities
        are computed after the rollout in batched torch passes. The runner says which envs
        begin an episode (``runner.episode_start``); the rollout keeps the per-step info fields
        the runner returns and the episodes that finished in it.
        """
        T = self.config.num_steps if num_steps is None else int(num_steps)
        N = int(runner.num_envs)
        if T < 1:
            raise ValueError(f"num_steps must be positive; got {T}")
        obs = np.asarray(runner.obs, dtype=np.float32)
        if obs.shape != (N, self.obs_dim):
            raise ValueError(
                f"runner.obs has shape {obs.shape}; the agent expects ({N}, {self.obs_dim})"
            )
        policy = self._numpy_actor()
        # noise for the whole rollout in one call; stopping at an episode count, in chunks
        chunk = T if episodes is None else min(T, 512)
        quota = None if episodes is None else np.full(N, -(-int(episodes) // N))
        buf = RolloutStorage(T, N, self.obs_dim, self.act_dim, self.discrete)
        start = np.array(runner.episode_start, dtype=bool)
        for t in range(T):
            if t % chunk == 0:
                draws = self._draws((min(chunk, T - t), N))
                per_step = isinstance(draws, np.ndarray)  # a Beta's Generator serves every step
            buf.obs[t] = obs
            buf.episode_start[t] = start
            noise = draws[t % chunk] if per_step else draws
            buf.actions[t] = policy.sample(self._normalize_numpy(obs), noise)
            if not self.discrete:
                self.bounds.to_env(buf.actions[t], out=buf.env_actions[t])
            step = runner.step(buf.env_actions[t], phase)
            start = buf.record(t, step)
            obs = np.asarray(step.next_obs, dtype=np.float32)
            if quota is not None:
                quota -= start
                if (quota <= 0).all():
                    buf.trim(t + 1)  # stopped at the episode count: keep the steps taken
                    break
        return self._rollout(buf, obs)

    def _rollout(self, buf: RolloutStorage, last_obs: np.ndarray) -> Rollout:
        """The collected steps as tensors, with the critic's values, the bootstrap values where
        an episode was truncated and the behaviour policy's log-probabilities, each from one
        batched pass."""
        T, N = buf.num_steps, last_obs.shape[0]
        obs_t, actions, truncated = map(torch.from_numpy, (buf.obs, buf.actions, buf.truncated))
        if self.discrete:
            env_actions = torch.from_numpy(self._encoder.encode(buf.actions))
        else:
            env_actions = torch.from_numpy(buf.env_actions)
        # no_grad, not inference_mode: these tensors feed the update's autograd graph, which
        # inference tensors cannot.
        with torch.no_grad():
            flat_obs = self._normalize(obs_t.reshape(T * N, self.obs_dim))
            last = self._normalize(torch.from_numpy(last_obs))
            values = self.critic(torch.cat([flat_obs, last])).reshape(T + 1, N, -1)
            flat_actions = actions.reshape(T * N, *actions.shape[2:])
            logprobs = self._log_prob(flat_obs, flat_actions)[0]  # (T·N,), per agent (T·N, A)
            logprobs = logprobs.reshape(T, N, *logprobs.shape[1:])
            bootstrap = torch.zeros(T, N, self.value_dim)
            if buf.truncated.any():
                final_obs = self._normalize(torch.from_numpy(buf.final_obs[buf.truncated]))
                bootstrap[truncated] = self.critic(final_obs)
        return buf.rollout(obs_t, actions, env_actions, truncated, logprobs, values, bootstrap)

    def learn(
        self,
        runner: Any,
        reward: Any,
        rho_hat: RhoHat,
        phase: str = "train",
        reuse: Rollout | None = None,
    ) -> Learned:
        """collect → ``reward.rollout`` for the whole rollout in one batched pass → update.

        ``reuse``: steps this policy already took with its current parameters (its selection
        episodes, kept with their log-probabilities and values); the batch is those steps
        followed by a fresh collection of what remains of ``num_steps`` (none if they fill it).
        """
        t0 = time.perf_counter()
        fresh = self.config.num_steps - (0 if reuse is None else reuse.num_steps)
        if reuse is None:
            rollout = self.collect(runner, phase=phase)
        elif fresh > 0:
            rollout = Rollout.concat([reuse, self.collect(runner, fresh, phase=phase)])
        else:
            rollout = reuse
        t1 = time.perf_counter()
        rewards = reward.rollout(rollout)
        per_agent = agent_rewards(reward, rollout, self.act_dim) if self.config.per_agent else None
        t2 = time.perf_counter()
        stats = self.update(rollout, rewards if per_agent is None else per_agent, rho_hat)
        t3 = time.perf_counter()
        stats.update(
            {
                "time/rollout": t1 - t0,
                "time/reward_inference": t2 - t1,
                "time/ppo_update": t3 - t2,
                "reward/learned_mean": float(rewards.mean()),
            }
        )
        return Learned(stats, rollout.episodes, rollout)

    # ---- updating -------------------------------------------------------------------------

    def update(
        self,
        rollout: Rollout,
        rewards: torch.Tensor,
        rho_hat: RhoHat,
    ) -> dict[str, float]:
        """`update_epochs` passes of minibatch PPO on `rollout` with learned `rewards`.

        Args:
            rollout: from `collect` with the current parameters.
            rewards: ``(T, N, D)`` learned vector rewards (``env_reward.unsqueeze(-1)`` for plain
                PPO); with ``per_agent``, each agent's ``(T, N, A, D)`` (`agent_rewards`).
            rho_hat: ``(..., D) -> (...)``, differentiable (the chain-rule estimator needs ∇ρ̂).

        The observation normaliser stays frozen during the update — the networks see exactly the
        inputs the behaviour policy saw, so the ratios start at 1 — and merges the rollout's
        observations afterwards.
        """
        batch, rho_of_j = self.batch(rollout, rewards, rho_hat)
        optimizers = (self.actor_optimizer, self.critic_optimizer)
        stats = minibatch_epochs(
            batch, self.actor, self.critic, optimizers, self.config, self.generator, self._log_prob
        )
        return self.after_update(rollout, batch, stats, rho_of_j)

    @classmethod
    def update_each(
        cls,
        agents: list[PPOAgent],
        rollouts: list[Rollout],
        rewards: list[torch.Tensor],
        rho_hat: RhoHat,
    ) -> list[dict[str, float]]:
        """Each agent's `update` on its rollout and rewards, the minibatch steps of all taken
        together where they can be (:mod:`.stacked`: the candidates of LR4GPM's optimistic
        update, clones of one policy on windows of one size); each update's diagnostics."""
        return stacked.update_each(agents, rollouts, rewards, rho_hat)

    def batch(
        self, rollout: Rollout, rewards: torch.Tensor, rho_hat: RhoHat
    ) -> tuple[Batch, float]:
        """`update`'s flat batch of `rollout` (advantages and λ-returns of `rewards`, the
        observations normalised by the frozen normaliser) and ρ̂(Ĵ)."""
        cfg = self.config
        T, N = rollout.num_steps, rollout.num_envs
        shape = (T, N, *((self.act_dim,) if cfg.per_agent else ()), self.reward_dim)
        if tuple(rewards.shape) != shape:
            raise ValueError(
                f"rewards must have shape {shape}; got {tuple(rewards.shape)}"
                + (
                    " (agent.params.per_agent takes each agent's rewards: with "
                    "outer.candidate_data: rollout a candidate is given their sum — use "
                    "outer.candidate_data: fresh)"
                    if cfg.per_agent
                    else ""
                )
            )
        advantage_of = agent_advantages if cfg.per_agent else ppo_advantages
        advantages, returns, rho_of_j = advantage_of(rollout, rewards, rho_hat, cfg)
        B = T * N
        batch = Batch(
            obs=self._normalize(rollout.obs.reshape(B, self.obs_dim)),
            actions=rollout.actions.reshape(B, *rollout.actions.shape[2:]),
            logprobs=rollout.logprobs.reshape(B, *rollout.logprobs.shape[2:]),
            advantages=advantages.reshape(B, *advantages.shape[2:]),
            returns=returns.reshape(B, self.value_dim),
        )
        return batch, rho_of_j

    def after_update(
        self, rollout: Rollout, batch: Batch, stats: list[torch.Tensor], rho_of_j: float
    ) -> dict[str, float]:
        """What follows the minibatch steps on `batch`: the schedules' clock, the normaliser
        merging the rollout's observations, and the update's diagnostics."""
        B = batch.obs.shape[0]
        self.trained_steps += B
        self._follow_schedules()
        self._after_parameter_change(rollout.obs.reshape(B, self.obs_dim))
        return update_stats(stats, rollout.values, batch.returns, rho_of_j, self.config, self.actor)

    def policy_gradient_update(
        self, obs: torch.Tensor, actions: torch.Tensor, weights: torch.Tensor
    ) -> dict[str, float]:
        """One REINFORCE step on the actor: loss = −mean(w · log π(a | s)).

        Args:
            obs: ``(B, obs_dim)`` raw observations (normalised here, then merged into the
                normaliser, as `update` does).
            actions: ``(B, act_dim)`` unclipped samples (Discrete: ``(B,)`` int64).
            weights: ``(B,)`` per-sample weights (e.g. the metric of the sample's batch, minus a
                baseline).
        """
        obs = obs.reshape(-1, self.obs_dim).float()
        if weights.shape != obs.shape[:1]:
            raise ValueError(
                f"weights must have shape ({obs.shape[0]},); got {tuple(weights.shape)}"
            )
        stats = reinforce_step(
            self.actor, self.actor_optimizer, self._normalize(obs), actions, weights, self.config
        )
        self.trained_steps += obs.shape[0]
        self._follow_schedules()
        self._after_parameter_change(obs)
        return stats

    def _log_prob(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """log π(a | s) ``(B,)`` and the entropy; per agent, log π_i(a_i | s) ``(B, A)``."""
        if self.config.per_agent:
            return factorised_log_prob_entropy(self.actor, obs, actions)
        return self.actor.log_prob_entropy(obs, actions)

    def _set_initial_action(self, value: float | list[float]) -> None:
        """The mean head's bias b with mode(b) = ``value`` (``actor.init_action``)."""
        field = "agent.params.actor.init_action"
        if self.discrete or self.distribution == "beta":
            what = "a Discrete action space" if self.discrete else "a beta policy"
            raise AgentConfigError(f"{field} sets a Gaussian's mean; {what} has none — remove it")
        self.config.actor.set_initial_mean(self.actor, self.bounds.sample_of(value, field))

    def _follow_schedules(self) -> None:
        """log σ_k and every learning rate lr_k = lr · s(k) after k trained transitions, for
        the next rollout (this update's ratios used the old σ); the actor's groups keep their
        ratios (``actor.state_lr_scale``). Nothing where a value is not scheduled."""
        k = self.trained_steps
        if self.log_std_schedule is not None:
            with torch.no_grad():
                self.actor.log_std.fill_(self.log_std_schedule(k))
        if self.lr_schedule is not None:
            factor, cfg = self.lr_schedule(k), self.config
            actor_lrs = cfg.actor.learning_rates(cfg.learning_rate)
            for group, lr in zip(self.actor_optimizer.param_groups, actor_lrs):
                group["lr"] = factor * lr
            for group in self.critic_optimizer.param_groups:
                group["lr"] = factor * cfg.critic_learning_rate

    def _after_parameter_change(self, trained_obs: torch.Tensor) -> None:
        self._snapshot = None
        if self.config.norm_obs:
            self.obs_normalizer.update(trained_obs.detach().numpy())

    # ---- copying and checkpoints ----------------------------------------------------------

    def clone(self, seed: int | None = None) -> PPOAgent:
        """An independent deep copy (of the same class): networks, optimiser moments,
        normaliser, RNG.

        With `seed`, the copy's generator is reseeded (so that candidates cloned from one agent
        draw different noise); without, it continues the original's stream exactly.
        """
        other = type(self)(
            self.observation_space,
            self.action_space,
            self.reward_dim,
            self.config.model_copy(deep=True),
            seed=0,
        )
        # deepcopy: Optimizer.load_state_dict keeps same-device tensors as they are, which would
        # share Adam's moments between the copies.
        other.load_state_dict(copy.deepcopy(self.state_dict()))
        if seed is not None:
            other.generator.manual_seed(seed)
        return other

    def state_dict(self) -> dict:
        """Tensors, numbers, strings, lists and dicts only (``torch.load(weights_only=True)``)."""
        return {
            "config": self.config.model_dump(),
            "reward_dim": self.reward_dim,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "obs_normalizer": self.obs_normalizer.state_dict(),
            "rng": self.generator.get_state(),
            "trained_steps": self.trained_steps,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output."""
        if state["reward_dim"] != self.reward_dim:
            raise ValueError(
                f"checkpoint has reward_dim={state['reward_dim']}; this agent {self.reward_dim}"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.obs_normalizer.load_state_dict(state["obs_normalizer"])
        self.generator.set_state(state["rng"])
        self.trained_steps = int(state.get("trained_steps", 0))  # 0 where a state has no count
        self._snapshot = None
