"""PPO with a vector critic and a metric-aware advantage (the inner loop of LR4GPM).

Read top to bottom: configuration, the rollout record, then the agent's four steps — `act`
(one batch of env-ready actions), `collect` (a rollout from an env runner), advantages and
returns (`.advantage`), `update` (clipped surrogate on the actor, per-component L2 on the critic).

The objective is ρ̂(J(π)) with J the D-vector of expected learned returns, so the critic has D
outputs and the scalar advantage comes from ρ̂ (``advantage: paper`` or ``chain_rule``).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from typing import Annotated, Any, Literal

import gymnasium as gym
import numpy as np
import pydantic
import torch
from torch import nn

from ..data.actions import ActionEncoder
from ..errors import UserError
from ..reward.chain_rule import critic_j_hat, start_j_hat
from .advantage import chain_rule_advantage, gae, paper_advantage
from .networks import MLP, Actor, Distribution, NumpyActor
from .normalizer import RunningNormalizer
from .protocol import Backend, Learned
from .rollout import Rollout


class AgentConfigError(ValueError, UserError):
    """An ``agent.params`` value this env's spaces cannot take: one message, no traceback."""


# one hidden layer: 1 to 8192 units (metricwrap.spec.MAX_WIDTH)
Width = Annotated[int, pydantic.Field(ge=1, le=8192)]

# The policy for finite, asymmetric Box bounds (e.g. Iroko's rates in [0.001, 1]) under
# ``distribution: auto``, by measurement (bench/results/iroko_tuned_distributions.md): on
# Iroko's absolute rates, PPO with the clipped Gaussian starts and stays ahead of the squashed
# Gaussian and the Beta, which both start at mid-range rates (0.5 of capacity) that queue.


FINITE_ASYMMETRIC_DEFAULT: Distribution = "gaussian"


def resolve_distribution(choice: str, low: np.ndarray, high: np.ndarray) -> Distribution:
    """``auto`` → ``gaussian`` for infinite or symmetric bounds (MuJoCo's [-1, 1]),
    `FINITE_ASYMMETRIC_DEFAULT` otherwise; any other choice is kept.

    Example:
        >>> resolve_distribution("auto", np.full(2, -1.0), np.full(2, 1.0))
        'gaussian'
        >>> resolve_distribution("beta", np.full(2, -np.inf), np.full(2, np.inf))
        'beta'
    """
    if choice != "auto":
        return choice  # type: ignore[return-value]  # the config's Literal has checked it
    finite = bool(np.isfinite(low).all() and np.isfinite(high).all())
    if not finite or np.array_equal(low, -high):
        return "gaussian"
    return FINITE_ASYMMETRIC_DEFAULT


class PPOConfig(pydantic.BaseModel, extra="forbid", allow_inf_nan=False):
    """PPO hyperparameters. Defaults are the paper's Hopper column (LR4GPM's PPO table)."""

    num_steps: int = pydantic.Field(
        2048, gt=0, description="rollout steps per env per update (n_H)"
    )
    learning_rate: float = pydantic.Field(8e-4, gt=0, description="actor learning rate (l_a)")
    critic_learning_rate: float = pydantic.Field(
        1e-3, gt=0, description="critic learning rate (l_c)"
    )
    hidden_sizes: list[Width] = pydantic.Field(
        [64, 64], min_length=1, max_length=16, description="hidden layers of actor and critic"
    )
    activation: Literal["tanh", "relu"] = pydantic.Field("tanh", description="hidden activation")
    update_epochs: int = pydantic.Field(10, gt=0, description="passes over each rollout")
    minibatch_size: int = pydantic.Field(128, gt=0, description="samples per gradient step")
    gamma: float = pydantic.Field(0.99, gt=0, le=1, description="discount γ of the critic")
    gae_lambda: float = pydantic.Field(0.95, ge=0, le=1, description="GAE λ")
    clip_coef: float = pydantic.Field(0.2, gt=0, description="surrogate clip range ε")
    ent_coef: float = pydantic.Field(0.001, ge=0, description="entropy bonus coefficient")
    vf_coef: float = pydantic.Field(
        0.5,
        gt=0,
        description="scales the critic loss; with separate Adam optimisers it only "
        "matters through gradient clipping",
    )
    max_grad_norm: float = pydantic.Field(0.5, gt=0, description="gradient-norm clip")
    target_kl: float | None = pydantic.Field(
        None,
        gt=0,
        description="stop an update's epochs at the first minibatch whose approximate KL from "
        "the rollout's policy exceeds 1.5 × target_kl (Stable-Baselines3's rule); null: never",
    )
    norm_obs: bool = pydantic.Field(True, description="running mean/std observation normaliser")
    norm_adv: bool = pydantic.Field(True, description="normalise advantages per minibatch")
    advantage: Literal["paper", "chain_rule"] = pydantic.Field(
        "chain_rule",
        description="paper: Â = ρ̂(G_t) − ρ̂(V(s_t)); chain_rule: Â = ∇ρ̂(Ĵ) · A^GAE (see "
        "agents/advantage.py)",
    )
    bootstrap_timeouts: bool = pydantic.Field(
        True,
        description="bootstrap V(final_obs) where an episode is truncated (a time limit the "
        "state does not show, as in MuJoCo); false: a truncation ends the returns like a "
        "termination — right where ν is a per-episode quantity over fixed-length episodes "
        "(Iroko), whose step L + 1 belongs to no episode",
    )
    j_hat: Literal["critic", "returns"] = pydantic.Field(
        "critic",
        description="chain_rule: where Ĵ, the point ∇ρ̂ is taken at, comes from — critic: the "
        "mean V_φ(s_0) over the rollout's episode starts; returns: the mean λ-return there "
        "(the rollout's own rewards, leaning on the critic only through λ's bootstrap)",
    )
    init_log_std: float = pydantic.Field(0.0, description="initial log σ of the Gaussian policy")
    init_action: float | list[float] | None = pydantic.Field(
        None,
        description="the initial policy's deterministic action, in the env's units (one "
        "number for every dimension, or one per dimension): the mean head's bias is set so "
        "that μ maps onto it (gaussian, squashed); null: the head's zero bias (the middle of "
        "the bounds when rescaled, 0 when clipped)",
    )
    final_log_std: float | None = pydantic.Field(
        None,
        description="anneal log σ linearly from init_log_std to this value over "
        "log_std_steps trained transitions, then hold it (σ is then scheduled, not learned); "
        "null: σ is learned (PPO's usual state-independent log σ)",
    )
    log_std_steps: int = pydantic.Field(
        100_000,
        gt=0,
        description="with final_log_std: the transitions the agent trains on (its updates' "
        "batches, summed) over which log σ goes from init_log_std to final_log_std",
    )
    lr_anneal_steps: int | None = pydantic.Field(
        None,
        gt=0,
        description="decay every learning rate (actor, critic, state_lr_scale's group) "
        "linearly over this many trained transitions to final_lr_fraction of its value, then "
        "hold it — CleanRL's anneal_lr, over a horizon you set (e.g. train.total_steps); "
        "null: constant learning rates",
    )
    final_lr_fraction: float = pydantic.Field(
        0.0,
        ge=0,
        le=1,
        description="with lr_anneal_steps: the share of each learning rate left at the end of "
        "the decay (0: learning stops there, as CleanRL's does at the end of training)",
    )
    state_lr_scale: float = pydantic.Field(
        1.0,
        ge=0,
        le=1,
        description="the actor's learning rate for its weights that read the observation, as "
        "a fraction of learning_rate; the state-independent part (the output layer's bias, and "
        "a learned log σ) keeps learning_rate. Below 1 the policy moves first as a whole "
        "(e.g. every host's rate) and only slowly by state; 0 keeps the initial policy's small "
        "state dependence (the output gain 0.01): an open-loop policy, the critic still sees "
        "the state",
    )
    shared_actor: bool = pydantic.Field(
        False,
        description="one actor network for every action dimension (parameter sharing across "
        "homogeneous agents, e.g. Iroko's hosts with env.kwargs.observation: hosts): the "
        "observation must be act_dim equal blocks, dimension i's action reads block i; σ stays "
        "one per dimension; the critic still reads the whole observation",
    )
    distribution: Literal["auto", "gaussian", "squashed", "beta"] = pydantic.Field(
        "auto",
        description="the policy over a Box (agents/networks.py: Actor): gaussian (clipped or "
        "rescaled onto the bounds), squashed (tanh onto the bounds, exact log-prob) or beta "
        "(Chou et al. 2017); auto: gaussian for infinite or symmetric bounds, "
        f"{FINITE_ASYMMETRIC_DEFAULT} for finite asymmetric ones (chosen by measurement)",
    )
    rescale_actions: bool = pydantic.Field(
        True,
        description="map the Gaussian's [-1, 1] onto finite Box bounds [low, high] (the "
        "identity for MuJoCo's [-1, 1]); False clips samples to the bounds instead",
    )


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
        if isinstance(action_space, gym.spaces.Discrete):
            self.discrete, self.act_dim = True, int(action_space.n)
            self.distribution = None  # a categorical
        elif isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1:
            self.discrete, self.act_dim = False, action_space.shape[0]
            self._low = action_space.low.astype(np.float32)
            self._high = action_space.high.astype(np.float32)
            self._rescale = bool(
                config.rescale_actions
                and np.isfinite(self._low).all()
                and np.isfinite(self._high).all()
            )
            self.distribution = resolve_distribution(config.distribution, self._low, self._high)
            if self.distribution != "gaussian" and not np.isfinite([self._low, self._high]).all():
                raise AgentConfigError(
                    f"agent.params.distribution: {self.distribution!r} needs finite action "
                    f"bounds; the action space is {action_space} — use 'gaussian' (or 'auto')"
                )
        else:
            raise ValueError(
                f"PPOAgent needs a 1-D Box or a Discrete action space; got {action_space}"
            )
        if reward_dim < 1:
            raise ValueError(f"reward_dim must be at least 1; got {reward_dim}")
        self.observation_space = observation_space
        self.action_space = action_space
        self.obs_dim = observation_space.shape[0]
        self.reward_dim = reward_dim
        self.config = config
        self.generator = torch.Generator().manual_seed(seed)

        hidden, activation = list(config.hidden_sizes), config.activation
        box = (
            {}
            if self.discrete
            else {"distribution": self.distribution, "low": self._low, "high": self._high}
        )
        if config.shared_actor:
            if self.discrete or self.obs_dim % self.act_dim:
                raise AgentConfigError(
                    "agent.params.shared_actor needs a Box action and an observation of "
                    "act_dim equal blocks (one per action dimension); this env has "
                    + (
                        f"a Discrete action ({action_space})"
                        if self.discrete
                        else f"{self.obs_dim} observations for {self.act_dim} action dimensions"
                    )
                    + " — set shared_actor: false, or give the env a per-dimension view"
                )
            box["shared"] = True
        self.actor = Actor(
            self.obs_dim, self.act_dim, self.discrete, hidden, activation,
            float(config.init_log_std), self.generator, **box,
        )  # fmt: skip
        if config.init_action is not None:
            self._set_initial_action(config.init_action)
        self.critic = MLP(self.obs_dim, hidden, reward_dim, activation, 1.0, self.generator)
        self.trained_steps = 0  # transitions updated on: the clock of the σ schedule
        if config.final_log_std is not None:
            if self.actor.log_std is None:
                raise AgentConfigError(
                    "agent.params.final_log_std schedules a Gaussian's σ; this policy has none "
                    f"(a {'Discrete action space' if self.discrete else 'beta policy'}) — "
                    "remove final_log_std"
                )
            self.actor.log_std.requires_grad_(False)  # Adam skips a parameter without grad
        # Two optimisers for the paper's two learning rates (l_a, l_c); fused Adam takes about
        # an eighth off an update of small MLPs on CPU.
        self.actor_optimizer = torch.optim.Adam(
            self._actor_param_groups(), lr=config.learning_rate, eps=1e-5, fused=True
        )
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_learning_rate, eps=1e-5, fused=True
        )
        self.obs_normalizer = RunningNormalizer((self.obs_dim,))
        self._snapshot: NumpyActor | None = None
        self._encoder = ActionEncoder(action_space)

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
            actions = self._env_actions(actions)
        return actions[0] if obs.ndim == 1 else actions

    def _env_actions(self, actions: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """What the env receives from the distribution's samples.

        ``gaussian``: a = low + (clip(u, -1, 1) + 1)·(high − low)/2 when rescaling, else
        clip(u, low, high); the log-probability stays that of the unclipped sample u.
        ``squashed``: a = low + (tanh u + 1)·(high − low)/2. ``beta``: a = low + x·(high − low).
        The last two land inside the bounds and their log-probabilities are those of a.
        """
        if self.distribution == "squashed":
            u = np.tanh(actions, out=out)
            u += 1.0
            u *= 0.5 * (self._high - self._low)
            u += self._low
            return u
        if self.distribution == "beta":
            x = np.multiply(actions, self._high - self._low, out=out)
            x += self._low
            return x
        if not self._rescale:
            return np.clip(actions, self._low, self._high, out=out)
        u = np.clip(actions, -1.0, 1.0, out=out)
        u += 1.0
        u *= 0.5 * (self._high - self._low)
        u += self._low
        return u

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
        obs_buf = np.empty((T, N, self.obs_dim), np.float32)
        final_buf = np.zeros((T, N, self.obs_dim), np.float32)
        shape = (T, N) if self.discrete else (T, N, self.act_dim)
        action_buf = np.empty(shape, np.int64 if self.discrete else np.float32)
        env_action_buf = action_buf if self.discrete else np.empty_like(action_buf)
        reward_buf = np.empty((T, N), np.float32)
        term_buf, trunc_buf, start_buf = (np.empty((T, N), bool) for _ in range(3))
        info_buf: dict[str, np.ndarray] = {}
        episodes: list = []

        start = np.array(runner.episode_start, dtype=bool)
        for t in range(T):
            if t % chunk == 0:
                draws = self._draws((min(chunk, T - t), N))
                per_step = isinstance(draws, np.ndarray)  # a Beta's Generator serves every step
            obs_buf[t] = obs
            start_buf[t] = start
            noise = draws[t % chunk] if per_step else draws
            action_buf[t] = policy.sample(self._normalize_numpy(obs), noise)
            if not self.discrete:
                self._env_actions(action_buf[t], out=env_action_buf[t])
            step = runner.step(env_action_buf[t], phase)
            episodes += step.episodes
            for key, value in step.info.items():
                info_buf.setdefault(key, np.zeros((T, N)))[t] = value
            reward_buf[t] = step.reward
            term_buf[t] = step.terminated
            trunc_buf[t] = step.truncated
            if trunc_buf[t].any():
                final_buf[t][trunc_buf[t]] = step.final_obs[trunc_buf[t]]
            start = term_buf[t] | trunc_buf[t]
            obs = np.asarray(step.next_obs, dtype=np.float32)
            if quota is not None:
                quota -= start
                if (quota <= 0).all():
                    T = t + 1
                    break
        if T < len(obs_buf):  # stopped at the episode count: keep the steps taken
            obs_buf, final_buf, action_buf, reward_buf = (
                b[:T] for b in (obs_buf, final_buf, action_buf, reward_buf)
            )
            env_action_buf = action_buf if self.discrete else env_action_buf[:T]
            term_buf, trunc_buf, start_buf = (b[:T] for b in (term_buf, trunc_buf, start_buf))
            info_buf = {key: value[:T] for key, value in info_buf.items()}

        obs_t, actions, truncated = map(torch.from_numpy, (obs_buf, action_buf, trunc_buf))
        if self.discrete:
            env_actions = torch.from_numpy(self._encoder.encode(action_buf))
        else:
            env_actions = torch.from_numpy(env_action_buf)
        # no_grad, not inference_mode: these tensors feed the update's autograd graph, which
        # inference tensors cannot.
        with torch.no_grad():
            flat_obs = self._normalize(obs_t.reshape(T * N, self.obs_dim))
            last_obs = self._normalize(torch.from_numpy(obs))
            values = self.critic(torch.cat([flat_obs, last_obs])).reshape(T + 1, N, -1)
            flat_actions = actions.reshape(T * N, *actions.shape[2:])
            logprobs = self.actor.log_prob_entropy(flat_obs, flat_actions)[0].reshape(T, N)
            bootstrap = torch.zeros(T, N, self.reward_dim)
            if trunc_buf.any():
                final_obs = self._normalize(torch.from_numpy(final_buf[trunc_buf]))
                bootstrap[truncated] = self.critic(final_obs)
        return Rollout(
            obs=obs_t,
            actions=actions,
            env_actions=env_actions,
            logprobs=logprobs,
            values=values[:T],
            terminated=torch.from_numpy(term_buf),
            truncated=truncated,
            bootstrap_values=bootstrap,
            next_value=values[T],
            env_reward=torch.from_numpy(reward_buf),
            episode_start=torch.from_numpy(start_buf),
            info={key: torch.from_numpy(value) for key, value in info_buf.items()},
            episodes=episodes,
        )

    def learn(
        self,
        runner: Any,
        reward: Any,
        rho_hat: Callable[[torch.Tensor], torch.Tensor],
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
        t2 = time.perf_counter()
        stats = self.update(rollout, rewards, rho_hat)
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
        rho_hat: Callable[[torch.Tensor], torch.Tensor],
    ) -> dict[str, float]:
        """`update_epochs` passes of minibatch PPO on `rollout` with learned `rewards`.

        Args:
            rollout: from `collect` with the current parameters.
            rewards: ``(T, N, D)`` learned vector rewards (``env_reward.unsqueeze(-1)`` for plain
                PPO).
            rho_hat: ``(..., D) -> (...)``, differentiable (the chain-rule estimator needs ∇ρ̂).

        The observation normaliser stays frozen during the update — the networks see exactly the
        inputs the behaviour policy saw, so the ratios start at 1 — and merges the rollout's
        observations afterwards.
        """
        cfg = self.config
        T, N = rollout.num_steps, rollout.num_envs
        if tuple(rewards.shape) != (T, N, self.reward_dim):
            raise ValueError(
                f"rewards must have shape {(T, N, self.reward_dim)}; got {tuple(rewards.shape)}"
            )
        with torch.no_grad():
            vector_adv, returns = gae(
                rewards.detach().float(),
                rollout.values,
                rollout.bootstrap_values,
                rollout.next_value,
                rollout.terminated
                if cfg.bootstrap_timeouts
                else rollout.terminated | rollout.truncated,
                rollout.truncated,
                cfg.gamma,
                cfg.gae_lambda,
            )
            if cfg.advantage == "paper":
                j_hat = critic_j_hat(rollout.values, rollout.episode_start)
                advantages = paper_advantage(returns, rollout.values, rho_hat)
            else:
                j_hat = (
                    start_j_hat(rho_hat, rollout.values, returns, rollout.episode_start)
                    if cfg.j_hat == "critic"
                    else critic_j_hat(returns, rollout.episode_start)
                )
                advantages = chain_rule_advantage(vector_adv, j_hat, rho_hat)
            rho_of_j = float(rho_hat(j_hat))

        B = T * N
        obs = self._normalize(rollout.obs.reshape(B, self.obs_dim))
        actions = rollout.actions.reshape(B, *rollout.actions.shape[2:])
        old_logprobs = rollout.logprobs.reshape(B)
        advantages = advantages.reshape(B)
        returns = returns.reshape(B, self.reward_dim)
        stats: list[torch.Tensor] = []
        planned = cfg.update_epochs * -(-B // cfg.minibatch_size)
        stopped = False
        for _ in range(cfg.update_epochs):
            if stopped:
                break
            order = torch.randperm(B, generator=self.generator)
            for start in range(0, B, cfg.minibatch_size):
                idx = order[start : start + cfg.minibatch_size]
                logprob, entropy = self.actor.log_prob_entropy(obs[idx], actions[idx])
                log_ratio = logprob - old_logprobs[idx]
                ratio = log_ratio.exp()  # ω_t(θ) = π_θ(a|s) / π_θ̄(a|s)
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean()  # k3 estimator of KL(old || new)
                    clipped = ((ratio - 1).abs() > cfg.clip_coef).float().mean()
                if cfg.target_kl is not None and stats and approx_kl > 1.5 * cfg.target_kl:
                    stopped = True
                    break
                adv = advantages[idx]
                if cfg.norm_adv and adv.numel() > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                # eq. ePPO: maximise mean_t min(ω_t Â_t, clip_ε(ω_t) Â_t)
                policy_loss = torch.max(
                    -adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)
                ).mean()
                entropy = entropy.mean()
                # eq. l2critic, componentwise and summed: Σ_d mean_t (V_φ,d(s_t) − G_t,d)²
                value_loss = (self.critic(obs[idx]) - returns[idx]).square().mean(0).sum()
                loss = policy_loss - cfg.ent_coef * entropy + cfg.vf_coef * value_loss
                self.actor_optimizer.zero_grad(set_to_none=True)
                self.critic_optimizer.zero_grad(set_to_none=True)
                loss.backward()  # actor and critic share no parameters: one backward serves both
                nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.max_grad_norm, foreach=True)
                nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.max_grad_norm, foreach=True)
                self.actor_optimizer.step()
                self.critic_optimizer.step()
                with torch.no_grad():
                    stats.append(
                        torch.stack([policy_loss, value_loss, entropy, approx_kl, clipped])
                    )
        self.trained_steps += B
        self._schedule_log_std()  # for the next rollout: this update's ratios used the old σ
        self._schedule_learning_rates()
        self._after_parameter_change(rollout.obs.reshape(B, self.obs_dim))

        mean_stats = torch.stack(stats).mean(0).tolist()
        flat_values = rollout.values.reshape(B, self.reward_dim)
        explained = 1 - (returns - flat_values).var(0) / returns.var(0).clamp_min(1e-8)
        result = dict(
            zip(["policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"], mean_stats)
        )
        result["explained_variance"] = float(explained.mean())
        result["rho_hat_of_j_hat"] = rho_of_j
        if cfg.target_kl is not None:
            result["update_fraction"] = len(stats) / planned  # minibatch steps taken
        if self.actor.log_std is not None:
            result["action_std"] = self.actor.log_std.detach().exp().mean().item()
        return result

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
        logprob, entropy = self.actor.log_prob_entropy(self._normalize(obs), actions)
        loss = -(weights.detach() * logprob).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.config.max_grad_norm, foreach=True)
        self.actor_optimizer.step()
        self.trained_steps += obs.shape[0]
        self._schedule_log_std()
        self._schedule_learning_rates()
        self._after_parameter_change(obs)
        return {"policy_loss": loss.item(), "entropy": entropy.mean().item()}

    def _actor_param_groups(self) -> list[dict]:
        """Adam's groups for the actor: one at ``learning_rate``, or, with ``state_lr_scale``
        below 1, the state-independent parameters (output bias, log σ) at ``learning_rate``
        and the weights that read the observation at ``state_lr_scale × learning_rate``.
        One group where the scale is 1, so that checkpoints from before the field load."""
        params = list(self.actor.parameters())
        scale = self.config.state_lr_scale
        if scale == 1.0:
            return [{"params": params}]
        free = {id(self.actor.net[-1].bias)}
        if self.actor.log_std is not None:
            free.add(id(self.actor.log_std))
        return [
            {"params": [p for p in params if id(p) in free]},
            {
                "params": [p for p in params if id(p) not in free],
                "lr": scale * self.config.learning_rate,
            },
        ]

    def _set_initial_action(self, value: float | list[float]) -> None:
        """The mean head's bias b with mode(b) = ``value``: the inverse of `_env_actions` (for a
        Gaussian rescaled onto [low, high], u = 2(a − low)/(high − low) − 1; squashed,
        u = atanh of that)."""
        field = "agent.params.init_action"
        if self.discrete or self.distribution == "beta":
            what = "a Discrete action space" if self.discrete else "a beta policy"
            raise AgentConfigError(f"{field} sets a Gaussian's mean; {what} has none — remove it")
        if np.ndim(value) and len(value) != self.act_dim:
            raise AgentConfigError(
                f"{field}: {len(value)} values for {self.act_dim} action dimensions"
            )
        a = np.broadcast_to(np.asarray(value, np.float64), (self.act_dim,)).copy()
        if ((a < self._low) | (a > self._high)).any():
            raise AgentConfigError(
                f"{field}: {value!r} is outside the action bounds "
                f"[{_bounds_text(self._low)}, {_bounds_text(self._high)}]"
            )
        if self.distribution == "squashed" or self._rescale:
            a = 2.0 * (a - self._low) / (self._high - self._low) - 1.0
        if self.distribution == "squashed":
            a = np.arctanh(np.clip(a, -1 + 1e-6, 1 - 1e-6))
        if self.config.shared_actor:  # one output bias serves every dimension
            if not np.allclose(a, a[0]):
                raise AgentConfigError(
                    f"{field}: a shared actor (agent.params.shared_actor) has one output for "
                    f"every dimension; {value!r} differs between them — give one number"
                )
            a = a[:1]
        with torch.no_grad():
            self.actor.net[-1].bias.copy_(torch.as_tensor(a, dtype=torch.float32))

    def _schedule_log_std(self) -> None:
        """log σ_k = log σ_0 + min(1, k / K)·(log σ_K − log σ_0) after k trained transitions
        (``final_log_std`` = log σ_K, ``log_std_steps`` = K); nothing where σ is learned."""
        cfg = self.config
        if cfg.final_log_std is None:
            return
        progress = min(1.0, self.trained_steps / cfg.log_std_steps)
        with torch.no_grad():
            self.actor.log_std.fill_(
                cfg.init_log_std + progress * (cfg.final_log_std - cfg.init_log_std)
            )

    def _schedule_learning_rates(self) -> None:
        """lr_k = lr · (1 − min(1, k / K)·(1 − f)) after k trained transitions, for each
        optimiser group (``lr_anneal_steps`` = K, ``final_lr_fraction`` = f); the groups keep
        their ratios (``state_lr_scale``). Nothing where ``lr_anneal_steps`` is null."""
        cfg = self.config
        if cfg.lr_anneal_steps is None:
            return
        factor = 1.0 - min(1.0, self.trained_steps / cfg.lr_anneal_steps) * (
            1.0 - cfg.final_lr_fraction
        )
        actor_lrs = [cfg.learning_rate, cfg.state_lr_scale * cfg.learning_rate]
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
        self.trained_steps = int(state.get("trained_steps", 0))  # checkpoints before the count
        self._snapshot = None


def _bounds_text(bound: np.ndarray) -> str:
    """One number where every dimension shares it, else the list (float32 shown as set)."""
    values = [float(f"{v:.6g}") for v in bound.tolist()]
    return f"{values[0]:g}" if len(set(values)) == 1 else str(values)


BACKEND = Backend(
    name="ppo",
    config_model=PPOConfig,
    factory=PPOAgent,
    supports_vector_critic=True,
    description="PPO with a D-output critic and a metric-aware advantage (built in)",
    rollouts=True,
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.num_steps,
)
