"""The SAC agent: twin vector critics, target critics, automatic temperature, a replay of
transitions whose rewards are taken at update time.

Read top to bottom: `act` (env-ready actions for a batch of observations, in numpy), `learn`
(`steps_per_learn` vector steps of the runner, each followed by `updates_per_step` × N gradient
steps, :mod:`.update`), the chain-rule weights w = ∇ρ̂(Ĵ), `clone` and the checkpoint.

Rewards come from the reward source at every gradient step, on the sampled minibatch
(:meth:`.replay.TransitionReplay.rollout`): exact components from their per-step terms, learned
ones from the current r_ψ — a refit re-labels every stored transition.

Ĵ, the point the chain rule is taken at, is the mean discounted return (the agent's γ) under the
current reward of the `j_hat_episodes` most recent whole episodes in the replay; where it holds
none yet, mean_t r_t / (1 − γ) over its newest steps (:mod:`metricwrap.reward.chain_rule`). Ĵ
and w are fixed for one `learn` call, computed at its first gradient step.
"""

from __future__ import annotations

import copy
import math
import time
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from ...errors import UserError
from ...reward import chain_rule
from ..protocol import Learned, RhoHat
from .config import SACConfig
from .networks import SquashedActor, TwinQ
from .replay import TransitionReplay
from .update import actor_loss, alpha_loss, critic_loss, critic_targets, soft_update

if TYPE_CHECKING:
    from ...data.runner import EnvRunner
    from ...reward.source import RewardSource

#: vector steps behind the stationary Ĵ when the replay holds no whole episode
STATIONARY_STEPS = 1000


class SACAgent:
    """SAC on D reward components, for a 1-D Box observation and a bounded 1-D Box action.

    Args:
        observation_space: a 1-D Box.
        action_space: a 1-D Box with finite bounds (the policy is tanh-squashed onto them).
        reward_dim: D, the outputs of each critic.
        config: the hyperparameters.
        seed: seeds every draw (initial weights, random steps, action noise, minibatches).

    Example:
        >>> from gymnasium.spaces import Box
        >>> agent = SACAgent(Box(-1, 1, (3,)), Box(-2, 2, (2,)), reward_dim=2,
        ...                  config=SACConfig(hidden_sizes=[16]), seed=0)
        >>> obs = np.zeros((4, 3), dtype=np.float32)
        >>> agent.act(obs).shape, bool(np.abs(agent.act(obs)).max() <= 2)
        ((4, 2), True)
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        reward_dim: int,
        config: SACConfig,
        seed: int,
    ) -> None:
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"SACAgent needs a 1-D Box observation space; got {observation_space}")
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise UserError(
                f"agent.backend: sac needs a 1-D Box action space (its policy is a squashed "
                f"Gaussian); got {action_space} — use the built-in ppo backend for discrete actions"
            )
        if not (np.isfinite(action_space.low).all() and np.isfinite(action_space.high).all()):
            raise UserError(
                f"agent.backend: sac squashes its actions onto the action space's bounds, which "
                f"must be finite; got low={action_space.low}, high={action_space.high} — rescale "
                "the env's actions (gymnasium.wrappers.RescaleAction) or use the ppo backend"
            )
        if reward_dim < 1:
            raise ValueError(f"reward_dim must be at least 1; got {reward_dim}")
        self.observation_space, self.action_space = observation_space, action_space
        self.obs_dim, self.act_dim = observation_space.shape[0], action_space.shape[0]
        self.reward_dim, self.config, self.seed = reward_dim, config, seed
        self._low = action_space.low.astype(np.float32)
        self._half_range = ((action_space.high - action_space.low) / 2).astype(np.float32)
        self._high = action_space.high.astype(np.float32)

        self.generator = torch.Generator().manual_seed(seed)
        hidden = list(config.hidden_sizes)
        self.actor = SquashedActor(self.obs_dim, hidden, self.act_dim, self.generator)
        self.critic = TwinQ(self.obs_dim, self.act_dim, hidden, reward_dim, self.generator)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.alpha), requires_grad=config.autotune)
        self.target_entropy = (
            -float(self.act_dim) if config.target_entropy == "auto" else config.target_entropy
        )
        # fused Adam: one kernel per optimiser step instead of a few per parameter
        self.actor_optimizer = torch.optim.Adam(
            self.actor.parameters(), lr=config.learning_rate, fused=True
        )
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_learning_rate, fused=True
        )
        self.alpha_optimizer = torch.optim.Adam(
            [self.log_alpha], lr=config.alpha_learning_rate, fused=True
        )
        self.replay = TransitionReplay(config.buffer_size, config.j_hat_episodes)
        self.env_steps = 0  # env steps taken in learn (the clock of learning_starts)
        self.update_debt = 0.0  # gradient steps owed (a fractional updates_per_step)
        self.updates = 0  # gradient steps done
        self.j_hat: torch.Tensor | None = None  # Ĵ of the last learn call, (D,)
        self.weights: torch.Tensor | None = None  # w = ∇ρ̂(Ĵ) of the last learn call, (D,)
        self._weights_now: torch.Tensor | None = None  # this call's w, once computed

    # ---- acting ---------------------------------------------------------------------------

    def _to_env(self, squashed: np.ndarray) -> np.ndarray:
        """a ∈ [−1, 1]^A onto [low, high]: low + (a + 1)(high − low)/2, clipped (rounding)."""
        return np.clip(self._low + (squashed + 1.0) * self._half_range, self._low, self._high)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions ``(N, act_dim)`` float32 within the bounds for obs ``(N, obs_dim)`` (or one
        ``(obs_dim,)``); deterministic gives tanh(μ(s)). In numpy: no torch call but the
        noise."""
        obs = np.asarray(obs, dtype=np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}); got {obs.shape}")
        if deterministic:
            squashed = self.actor.numpy_mean(batch)
        else:
            noise = torch.randn((batch.shape[0], self.act_dim), generator=self.generator).numpy()
            squashed = self.actor.numpy_sample(batch, noise)
        actions = self._to_env(squashed.astype(np.float32))
        return actions[0] if obs.ndim == 1 else actions

    # ---- learning -------------------------------------------------------------------------

    def learn(
        self, runner: EnvRunner, reward: RewardSource, rho_hat: RhoHat, phase: str = "train"
    ) -> Learned:
        """`steps_per_learn` vector steps of `runner` under `phase`, updating as it goes.

        Until `learning_starts` env steps have been taken (over the agent's life) the actions
        are uniform on the bounds and nothing is updated; after, each vector step is followed
        by its N × `updates_per_step` gradient steps on minibatches whose rewards `reward`
        gives now. Returns the stats and every episode that finished (no rollout is kept).
        """
        if reward.dim != self.reward_dim:
            raise ValueError(
                f"the reward has {reward.dim} components; the critics {self.reward_dim}"
            )
        c, g = self.config, self.generator
        T, N = c.steps_per_learn, int(runner.num_envs)
        obs = np.asarray(runner.obs, dtype=np.float32)
        if obs.shape != (N, self.obs_dim):
            raise ValueError(
                f"runner.obs has shape {obs.shape}; the agent expects (N, {self.obs_dim})"
            )
        # the whole call's draws at once: uniform actions for the random steps, policy noise
        random_rows = min(T, max(0, -(-(c.learning_starts - self.env_steps) // N)))
        uniform = (torch.rand((random_rows, N, self.act_dim), generator=g) * 2 - 1).numpy()
        noise = torch.randn((T - random_rows, N, self.act_dim), generator=g).numpy()
        self._weights_now = None
        sums: dict[str, float] = {}
        episodes: list = []
        clock = {"update": 0.0, "reward": 0.0}
        t_start = time.perf_counter()
        for t in range(T):
            if t < random_rows:
                squashed = uniform[t]
            else:
                squashed = self.actor.numpy_sample(obs, noise[t - random_rows]).astype(np.float32)
            env_action = self._to_env(squashed)
            start = runner.episode_start
            result = runner.step(env_action, phase)
            self.replay.add(obs, squashed, env_action, result, start)
            episodes += result.episodes
            obs = result.next_obs
            self.env_steps += N
            if self.env_steps <= c.learning_starts:
                continue
            self.update_debt += N * c.updates_per_step
            while self.update_debt >= 1.0:
                self.update_debt -= 1.0
                t0 = time.perf_counter()
                for key, value in self._update(reward, rho_hat, clock).items():
                    sums[key] = sums.get(key, 0.0) + value
                clock["update"] += time.perf_counter() - t0
        total = time.perf_counter() - t_start
        done = sums.pop("count", 0.0)
        stats = {k: v / done for k, v in sums.items()} if done else {}
        if self._weights_now is not None:
            with torch.no_grad():
                stats["rho_hat_of_j_hat"] = float(chain_rule.apply_rho(rho_hat, self.j_hat))
        stats.update({
            "updates": float(done),
            "buffer/transitions": float(len(self.replay)),
            "time/rollout": total - clock["update"],
            "time/reward_inference": clock["reward"],
            "time/sac_update": clock["update"] - clock["reward"],
        })  # fmt: skip
        return Learned(stats, episodes)

    def _update(self, reward: RewardSource, rho_hat: RhoHat, clock: dict) -> dict[str, float]:
        """One gradient step of critics, actor and α (equations in :mod:`.update`)."""
        c, g = self.config, self.generator
        index = self.replay.sample(c.batch_size, g)
        rows = self.replay.gather(index)
        t0 = time.perf_counter()
        r = self._rewards(reward, index, rows)
        w = self._weights(reward, rho_hat)
        clock["reward"] += time.perf_counter() - t0
        alpha = self.log_alpha.detach().exp()
        noise = torch.randn((2, c.batch_size, self.act_dim), generator=g)
        with torch.no_grad():
            next_action, next_logp = self.actor.sample(rows["next_obs"], noise[1])
            next_q = self.critic_target(rows["next_obs"], next_action)
            y = critic_targets(r, rows["terminated"], next_q, next_logp, alpha, c.gamma)
        q = self.critic(rows["obs"], rows["action"])
        loss_q = critic_loss(q, y)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_optimizer.step()

        action, logp = self.actor.sample(rows["obs"], noise[0])
        loss_pi = actor_loss(self.critic(rows["obs"], action), logp, w, alpha)
        self.actor_optimizer.zero_grad(set_to_none=True)
        loss_pi.backward(inputs=list(self.actor.parameters()))  # no critic weight gradients
        self.actor_optimizer.step()
        if c.autotune:
            loss_alpha = alpha_loss(self.log_alpha, logp, self.target_entropy)
            self.alpha_optimizer.zero_grad(set_to_none=True)
            loss_alpha.backward()
            self.alpha_optimizer.step()
        soft_update(self.critic_target.parameters(), self.critic.parameters(), c.tau)
        self.updates += 1
        return {
            "count": 1.0,
            "critic_loss": loss_q.item(),
            "actor_loss": loss_pi.item(),
            "alpha": alpha.item(),
            "entropy": -logp.detach().mean().item(),
            "q_mean": q.detach().mean().item(),
            "reward/mean": r.mean().item(),
        }

    def _rewards(
        self, reward: RewardSource, index: torch.Tensor, rows: dict[str, torch.Tensor] | None = None
    ) -> torch.Tensor:
        """``(B, D)`` float32 rewards of the stored transitions at ``index``, from `reward` as
        it is now (one batched call)."""
        r = reward.rollout(self.replay.rollout(index, rows))
        if tuple(r.shape) != (index.shape[0], 1, self.reward_dim):
            raise ValueError(
                f"the reward source gave shape {tuple(r.shape)} for a rollout of {index.shape[0]} "
                f"steps of one env; expected ({index.shape[0]}, 1, {self.reward_dim})"
            )
        return r[:, 0].float()

    def _weights(self, reward: RewardSource, rho_hat: RhoHat) -> torch.Tensor:
        """This call's w = ∇ρ̂(Ĵ), computed at its first gradient step."""
        if self._weights_now is None:
            self.j_hat = self._j_hat(reward)
            self._weights_now = chain_rule.rho_gradient(rho_hat, self.j_hat)
            self.weights = self._weights_now
        return self._weights_now

    def _j_hat(self, reward: RewardSource) -> torch.Tensor:
        """Ĵ ``(D,)``: mean_u Σ_t γ^t r_t over the replay's recent whole episodes, re-labelled by
        `reward`; without one, mean_t r_t / (1 − γ) over its newest steps."""
        gamma = self.config.gamma
        episodes = self.replay.recent_episodes()
        if not episodes:
            index = self.replay.newest(-(-STATIONARY_STEPS // max(1, self.replay.num_envs)))
            r = self._rewards(reward, index).double()
            return chain_rule.stationary_j_hat(r.sum(0).numpy(), len(index), gamma)
        lengths = torch.tensor([len(e) for e in episodes])
        r = self._rewards(reward, torch.cat(episodes)).double()
        step = torch.cat([torch.arange(n) for n in lengths.tolist()])
        which = torch.repeat_interleave(torch.arange(len(episodes)), lengths)
        discounted = r * torch.pow(gamma, step.double())[:, None]
        returns = torch.zeros(len(episodes), self.reward_dim, dtype=torch.float64)
        return chain_rule.returns_j_hat(returns.index_add_(0, which, discounted)).float()

    # ---- copying and checkpoints ----------------------------------------------------------

    def clone(self, seed: int | None = None) -> SACAgent:
        """An independent deep copy — networks, optimiser moments, α, the replay, the clocks;
        with `seed`, the copy draws its own noise."""
        other = SACAgent(
            self.observation_space, self.action_space, self.reward_dim,
            self.config.model_copy(deep=True), self.seed,
        )  # fmt: skip
        state = self.state_dict()  # the replay's rows are copies already
        replay = state.pop("replay")
        other.load_state_dict({**copy.deepcopy(state), "replay": replay})
        if seed is not None:
            other.generator.manual_seed(seed)
        return other

    def state_dict(self) -> dict[str, Any]:
        """Tensors, numbers, strings, lists, dicts and None only (``weights_only=True``): the
        whole agent, the replay's rows included, so a resumed run continues exactly."""
        return {
            **self.policy_state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "replay": self.replay.state_dict(),
        }

    def policy_state_dict(self) -> dict[str, Any]:
        """What policy.pt and best.pt keep: `state_dict` without the replay (~190 MB at a
        10⁶-transition buffer on MuJoCo) and the optimiser moments. Loading it gives an agent
        that acts, evaluates and can go on learning from an empty replay; resuming a run
        exactly takes checkpoint.pt."""
        return {
            "config": self.config.model_dump(),
            "reward_dim": self.reward_dim,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "generator": self.generator.get_state(),
            "env_steps": self.env_steps,
            "update_debt": self.update_debt,
            "updates": self.updates,
            "j_hat": None if self.j_hat is None else self.j_hat.clone(),
            "weights": None if self.weights is None else self.weights.clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore `state_dict`'s output (parameters copied in place: the numpy views of the
        actor stay valid), or `policy_state_dict`'s: the optimisers then start fresh and the
        replay empty."""
        if state["reward_dim"] != self.reward_dim:
            raise ValueError(
                f"checkpoint has reward_dim={state['reward_dim']}; this agent {self.reward_dim}"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.generator.set_state(state["generator"])
        self.env_steps, self.updates = int(state["env_steps"]), int(state["updates"])
        self.update_debt = float(state["update_debt"])
        self.j_hat = None if state["j_hat"] is None else state["j_hat"].clone()
        self.weights = None if state["weights"] is None else state["weights"].clone()
        if "replay" in state:  # a checkpoint, not a policy file
            self.actor_optimizer.load_state_dict(state["actor_optimizer"])
            self.critic_optimizer.load_state_dict(state["critic_optimizer"])
            self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
            self.replay.load_state_dict(state["replay"])
