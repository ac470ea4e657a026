"""The rsl-rl backend (``agent.backend: rsl_rl``): rsl-rl 5.5.1's PPO as LR4GPM's inner loop.

rsl-rl's critic is scalar, so the metric enters through the reward: each `learn` call fixes the
chain-rule weights w = ∇ρ̂(Ĵ) (autograd at the current estimate Ĵ of the expected learned
return, detached) and rsl-rl trains on r_t = w · r_ψ(s_t, a_t). Because w is constant over the
rollout, the policy gradient of Σ_t γ^t w·r_ψ is w · ∇_θ J(π) = ∇_θ ρ̂(J(π)) at J = Ĵ — the
``chain_rule`` estimator of the built-in PPO, with the scalarisation moved before the critic.

Ĵ = E_η[R_ψ(η)], R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t), is estimated from the previous `learn` call's
rollout: the mean R_ψ(η) of the episodes that finished in it (the runner records each episode
whole from its first step), computed in one batched pass; when no episode ended,
mean_t r_ψ / (1 − γ). The first call, with no rollout yet, uses the mean learned reward of the
current observations under the deterministic policy, times 1/(1 − γ). γ is the learned
reward's (``reward.gamma``, default the agent's). The maths lives in
:mod:`metricwrap.reward.chain_rule`.

rsl-rl is an optional extra (``pip install 'metricwrap[rsl-rl]'``): importing this module costs
nothing; building an agent imports rsl-rl.

Example:
    >>> from gymnasium.spaces import Box
    >>> import numpy as np
    >>> agent = BACKEND.create(Box(-1, 1, (3,)), Box(-1, 1, (2,)), reward_dim=2,
    ...                        params={"actor_hidden_dims": [16], "critic_hidden_dims": [16]})
    >>> agent.act(np.zeros((4, 3), dtype=np.float32), deterministic=True).shape
    (4, 2)
"""

from __future__ import annotations

import contextlib
import copy
import io
import time
import types
from collections.abc import Iterator
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import pydantic
import torch

from ..errors import MissingExtraError, UserError
from ..reward import chain_rule
from ..reward.source import RewardSource
from .networks import Width
from .protocol import Backend, Learned, RhoHat

Activation = Literal[
    "elu",
    "selu",
    "relu",
    "crelu",
    "lrelu",
    "tanh",
    "sigmoid",
    "softplus",
    "gelu",
    "swish",
    "mish",
    "identity",
]


class RslRlConfig(pydantic.BaseModel, extra="forbid", allow_inf_nan=False):
    """rsl-rl PPO knobs under rsl-rl's own names; defaults follow the built-in PPO (the
    paper's Hopper column) where the two libraries share a meaning."""

    num_steps_per_env: int = pydantic.Field(2048, gt=0, description="rollout steps per env (n_H)")
    learning_rate: float = pydantic.Field(
        8e-4, gt=0, description="one Adam optimiser for actor and critic (l_a)"
    )
    num_learning_epochs: int = pydantic.Field(10, gt=0)
    num_mini_batches: int = pydantic.Field(
        16, gt=0, description="minibatches per epoch; 2048 steps / 16 = 128 per minibatch"
    )
    gamma: float = pydantic.Field(0.99, gt=0, lt=1)
    lam: float = pydantic.Field(0.95, ge=0, le=1, description="GAE λ")
    clip_param: float = pydantic.Field(0.2, gt=0)
    entropy_coef: float = pydantic.Field(0.001, ge=0)
    value_loss_coef: float = pydantic.Field(0.5, gt=0)
    use_clipped_value_loss: bool = True
    max_grad_norm: float = pydantic.Field(0.5, gt=0)
    schedule: Literal["fixed", "adaptive"] = pydantic.Field(
        "fixed", description="'adaptive' scales the learning rate to keep the KL near desired_kl"
    )
    desired_kl: float | None = pydantic.Field(0.01, gt=0)
    normalize_advantage_per_mini_batch: bool = False
    actor_hidden_dims: list[Width] = pydantic.Field([64, 64], min_length=1, max_length=16)
    critic_hidden_dims: list[Width] = pydantic.Field([64, 64], min_length=1, max_length=16)
    activation: Activation = "tanh"
    obs_normalization: bool = True
    init_noise_std: float = pydantic.Field(1.0, gt=0)
    noise_std_type: Literal["scalar", "log"] = "scalar"

    @pydantic.model_validator(mode="after")
    def _adaptive_needs_kl(self) -> RslRlConfig:
        if self.schedule == "adaptive" and self.desired_kl is None:
            raise ValueError("schedule 'adaptive' needs desired_kl (set it, or schedule: fixed)")
        return self


def _rsl_rl() -> types.SimpleNamespace:
    """Import rsl-rl (and the adapter, which needs it) on first use: the classes we build."""
    try:
        from rsl_rl.algorithms import PPO
        from rsl_rl.models import MLPModel
        from rsl_rl.modules import GaussianDistribution
        from rsl_rl.runners import OnPolicyRunner
        from rsl_rl.storage import RolloutStorage

        from . import rsl_rl_env
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in ("rsl_rl", "tensordict"):
            raise
        raise MissingExtraError(
            "agent.backend: rsl_rl needs rsl-rl, which is not installed "
            f"({err}); install it with: pip install 'metricwrap[rsl-rl]'"
        ) from err
    return types.SimpleNamespace(
        PPO=PPO,
        MLPModel=MLPModel,
        GaussianDistribution=GaussianDistribution,
        OnPolicyRunner=OnPolicyRunner,
        RolloutStorage=RolloutStorage,
        RunnerVecEnv=rsl_rl_env.RunnerVecEnv,
    )


class RslRlAgent:
    """rsl-rl's `OnPolicyRunner` and PPO behind metricwrap's backend protocol.

    Args:
        observation_space: a 1-D Box.
        action_space: a 1-D Box (rsl-rl's Gaussian policy; samples are clipped to the bounds).
        reward_dim: D', the number of learned reward components scalarised inside.
        config: the hyperparameters.
        seed: seeds the initial weights, the action noise and the minibatch order. rsl-rl draws
            from torch's global generator; the agent swaps its own state in around every call.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        reward_dim: int,
        config: RslRlConfig,
        seed: int,
    ) -> None:
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"the rsl_rl backend needs a 1-D Box observation space; got {observation_space}"
            )
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise UserError(
                f"agent.backend: rsl_rl needs a 1-D Box action space (rsl-rl's "
                f"policies are Gaussian or Beta); got {action_space} — use the "
                "built-in ppo backend for discrete actions"
            )
        if reward_dim < 1:
            raise ValueError(f"reward_dim must be at least 1; got {reward_dim}")
        self.lib = _rsl_rl()
        self.observation_space, self.action_space = observation_space, action_space
        self.reward_dim, self.config, self.seed = reward_dim, config, seed
        self._low = action_space.low.astype(np.float32)
        self._high = action_space.high.astype(np.float32)
        self.env = self.lib.RunnerVecEnv(observation_space, action_space, reward_dim)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            # rsl-rl prints the models and the resolved observation sets as it builds them.
            with contextlib.redirect_stdout(io.StringIO()):
                self.runner = self.lib.OnPolicyRunner(
                    self.env, self._train_cfg(), log_dir=None, device="cpu"
                )
            self._rng = torch.get_rng_state()
        # iterations done: rsl-rl 5 starts the counter at 0, rsl-rl 6 at None (none yet)
        if self.runner.current_learning_iteration is None:
            self.runner.current_learning_iteration = 0
        self.alg = self.runner.alg
        self.j_hat: torch.Tensor | None = None  # Ĵ for the next learn call, (D',)
        self.weights: torch.Tensor | None = None  # w = ∇ρ̂(Ĵ) of the last learn call, (D',)

    def _train_cfg(self) -> dict:
        c, lib = self.config, self.lib
        model = {
            "class_name": lib.MLPModel,
            "activation": c.activation,
            "obs_normalization": c.obs_normalization,
        }
        return {
            "num_steps_per_env": c.num_steps_per_env,
            "save_interval": 1,  # unused: with log_dir=None rsl-rl writes nothing
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "algorithm": {
                "class_name": lib.PPO,
                "num_learning_epochs": c.num_learning_epochs,
                "num_mini_batches": c.num_mini_batches,
                "clip_param": c.clip_param,
                "gamma": c.gamma,
                "lam": c.lam,
                "value_loss_coef": c.value_loss_coef,
                "entropy_coef": c.entropy_coef,
                "learning_rate": c.learning_rate,
                "max_grad_norm": c.max_grad_norm,
                "use_clipped_value_loss": c.use_clipped_value_loss,
                "schedule": c.schedule,
                "desired_kl": c.desired_kl,
                "normalize_advantage_per_mini_batch": c.normalize_advantage_per_mini_batch,
            },
            "actor": {
                **model,
                "hidden_dims": list(c.actor_hidden_dims),
                "distribution_cfg": {
                    "class_name": lib.GaussianDistribution,
                    "init_std": c.init_noise_std,
                    "std_type": c.noise_std_type,
                },
            },
            "critic": {**model, "hidden_dims": list(c.critic_hidden_dims)},
        }

    @contextlib.contextmanager
    def _own_rng(self) -> Iterator[None]:
        """Run rsl-rl's draws (global torch RNG) on this agent's generator state."""
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self._rng)
            try:
                yield
            finally:
                self._rng = torch.get_rng_state()

    # ---- acting ---------------------------------------------------------------------------

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions ``(N, act_dim)`` float32 clipped to the bounds, for obs ``(N, obs_dim)``
        (or one ``(obs_dim,)``); deterministic gives the Gaussian's mean."""
        from tensordict import TensorDict

        obs = np.asarray(obs, dtype=np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        if batch.ndim != 2 or batch.shape[1] != self.env.obs_dim:
            raise ValueError(f"obs must have shape (N, {self.env.obs_dim}); got {obs.shape}")
        td = TensorDict({"policy": torch.from_numpy(batch)}, batch_size=[batch.shape[0]])
        with torch.inference_mode(), self._own_rng():
            actions = self.alg.actor(td, stochastic_output=not deterministic)
        actions = np.clip(actions.numpy(), self._low, self._high)
        return actions[0] if obs.ndim == 1 else actions

    # ---- learning -------------------------------------------------------------------------

    def learn(
        self, runner: Any, reward: RewardSource, rho_hat: RhoHat, phase: str = "train"
    ) -> Learned:
        """One rsl-rl iteration: `num_steps_per_env` steps of `runner` under `phase`, then PPO.

        A reward the env's step defines (``reward.flat is None``: the env's own or an
        engineered one, D = 1) is fed as it is. A learned reward is scalarised by the chain
        rule, r_t = w · r_ψ(s_t, a_t) with w = ∇ρ̂(Ĵ), and Ĵ is re-estimated from the episodes
        this rollout finished (:mod:`metricwrap.reward.chain_rule`).
        """
        stats: dict[str, float] = {}
        weights = None
        if reward.flat is not None:
            j_hat = self.j_hat if self.j_hat is not None else self._first_j_hat(runner, reward)
            weights = chain_rule.rho_gradient(rho_hat, j_hat)  # w = ∇ρ̂(Ĵ), detached
            with torch.no_grad():
                stats["rho_hat_of_j_hat"] = float(rho_hat(j_hat))
        self.weights = weights
        self._bind(runner, reward, weights, phase)
        try:
            with self._own_rng():
                stats.update(self._iteration())
            episodes = self.env.episodes
            if reward.flat is not None:
                self.j_hat = self._j_hat(reward, episodes)
        finally:
            self.env.unbind()
        return Learned(stats, episodes)

    def _first_j_hat(self, runner: Any, reward: RewardSource) -> torch.Tensor:
        """Ĵ₀ = mean_i r_ψ(s_i, μ(s_i)) / (1 − γ) over the runner's current observations."""
        obs = np.asarray(runner.obs, dtype=np.float32)
        actions = self.act(obs, deterministic=True)
        with torch.no_grad():
            r = reward.flat(torch.from_numpy(obs)[None], torch.from_numpy(actions)[None])
        if tuple(r.shape) != (1, obs.shape[0], self.reward_dim):
            raise ValueError(
                f"the reward must have shape (T, N, {self.reward_dim}); "
                f"got {tuple(r.shape)} for T=1, N={obs.shape[0]}"
            )
        return r[0].float().mean(0) / (1.0 - reward.gamma)

    def _j_hat(self, reward: RewardSource, episodes: list) -> torch.Tensor:
        """Ĵ = mean R_ψ(η) over the episodes the rollout finished, in one batched pass; without
        one, mean_t r_ψ / (1 − γ) over the rollout's steps."""
        if episodes:
            returns = chain_rule.episode_returns(
                reward.flat,
                [torch.as_tensor(t.obs) for t in episodes],
                [torch.as_tensor(t.action).reshape(t.length, -1) for t in episodes],
                reward.gamma,
                self.reward_dim,
            )
            return chain_rule.returns_j_hat(returns)
        return chain_rule.stationary_j_hat(self.env.reward_sum, self.env.reward_count, reward.gamma)

    def _bind(
        self, runner: Any, reward: RewardSource, weights: torch.Tensor | None, phase: str
    ) -> None:
        n, steps = int(runner.num_envs), self.config.num_steps_per_env
        if n * steps < self.config.num_mini_batches:
            raise UserError(
                f"agent.params.num_mini_batches={self.config.num_mini_batches} is "
                f"more than the {n * steps} samples of a rollout ({n} envs × "
                f"num_steps_per_env={steps}): lower it or raise num_steps_per_env"
            )
        self.env.bind(runner, reward, weights, phase)
        if self.alg.storage.num_envs != n:  # built for one env before any runner was seen
            self.alg.storage = self.lib.RolloutStorage(
                "rl", n, steps, self.env.get_observations(), [self.env.num_actions], "cpu"
            )

    def _iteration(self) -> dict[str, float]:
        """The body of ``OnPolicyRunner.learn`` for one iteration, without its logger.

        ``OnPolicyRunner.learn(1)`` would do the same rollout and update, but it returns nothing
        (the losses and timings only reach its logger, inert with ``log_dir=None``) and leaves
        ``current_learning_iteration`` at 0 when called one iteration at a time.
        """
        alg, env, steps = self.alg, self.env, self.config.num_steps_per_env
        obs = env.get_observations()
        alg.train_mode()
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                actions = alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                alg.process_env_step(obs, rewards, dones, extras)
            t1 = time.perf_counter()
            alg.compute_returns(obs)
        losses = alg.update()
        if isinstance(losses, tuple):  # rsl-rl 6: (losses, statistics)
            losses = losses[0]
        t2 = time.perf_counter()
        self.runner.current_learning_iteration += 1
        storage = alg.storage
        return {
            "policy_loss": losses["surrogate"],
            "value_loss": losses["value"],
            "entropy": losses["entropy"],
            "learning_rate": float(alg.learning_rate),
            "action_std": alg.get_policy().output_std.detach().mean().item(),
            "explained_variance": float(
                1 - (storage.returns - storage.values).var() / storage.returns.var().clamp_min(1e-8)
            ),
            "reward/learned_mean": env.scalar_reward_sum / (env.num_envs * steps),
            "time/rollout": t1 - t0 - env.reward_time,
            "time/reward_inference": env.reward_time,
            "time/ppo_update": t2 - t1,
        }

    # ---- copying and checkpoints ----------------------------------------------------------

    def clone(self, seed: int | None = None) -> RslRlAgent:
        """An independent copy (networks, optimiser moments, normalisers, Ĵ, RNG), rebuilt
        from scratch; with `seed`, the copy draws its own noise."""
        other = RslRlAgent(
            self.observation_space,
            self.action_space,
            self.reward_dim,
            self.config.model_copy(deep=True),
            self.seed,
        )
        # deepcopy: Optimizer.load_state_dict keeps same-device tensors, sharing Adam's moments.
        other.load_state_dict(copy.deepcopy(self.state_dict()))
        if seed is not None:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                other._rng = torch.get_rng_state()
        return other

    def state_dict(self) -> dict:
        """Tensors, numbers, strings, lists, dicts and None only (``weights_only=True``)."""
        return {
            "config": self.config.model_dump(),
            "reward_dim": self.reward_dim,
            "rsl_rl": self.alg.save(),  # actor, critic (with their normalisers) and optimiser
            "iteration": self.runner.current_learning_iteration,
            "j_hat": None if self.j_hat is None else self.j_hat.clone(),
            "rng": self._rng.clone(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output; running-episode bookkeeping restarts (fresh runner)."""
        if state["reward_dim"] != self.reward_dim:
            raise ValueError(
                f"checkpoint has reward_dim={state['reward_dim']}; this agent {self.reward_dim}"
            )
        self.alg.load(state["rsl_rl"], None, strict=True)  # sets learning_rate from the optimiser
        self.runner.current_learning_iteration = int(state["iteration"])
        self.j_hat = None if state["j_hat"] is None else state["j_hat"].clone()
        self._rng = state["rng"].clone()


def _check_rollout(config: RslRlConfig, num_envs: int) -> tuple[str, str] | None:
    """rsl-rl splits a rollout into num_mini_batches: at most one a sample (where the spec
    states them; the backend refuses a default too many when it binds its runner)."""
    samples = config.num_steps_per_env * num_envs
    if config.num_mini_batches <= samples or "num_mini_batches" not in config.model_fields_set:
        return None
    return "num_mini_batches", (
        f"{config.num_mini_batches:,} minibatches are more than the {samples:,} samples of a "
        f"rollout (num_steps_per_env {config.num_steps_per_env:,} × env.num_envs "
        f"{num_envs}): at most {samples:,}, or raise num_steps_per_env"
    )


BACKEND = Backend(
    name="rsl_rl",
    config_model=RslRlConfig,
    factory=RslRlAgent,
    supports_vector_critic=False,  # rsl-rl's critic is scalar: it learns w · r
    scalarizes_rewards=True,
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.num_steps_per_env,
    check_rollout=lambda config, num_envs: _check_rollout(config, num_envs),
    description="rsl-rl's PPO on the chain-rule scalarised learned reward (pip install "
    "'metricwrap[rsl-rl]')",
)
