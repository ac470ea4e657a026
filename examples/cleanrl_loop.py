"""A CleanRL-style PPO loop on a vector env whose rewards are learned from a declared metric.

The wrapper returns the learned reward *vector* r_ψ(s, a) ∈ R^D' for every sub-env
(``vector=True``); the loop keeps a D'-output critic, computes GAE per component, and
scalarises the advantage by the chain rule, Â_t = w · A_t^GAE with w = ∇ρ̂(Ĵ) from the wrapper
(``envs.online.weights``) — the policy gradient of ρ̂(J(π)).

    python examples/cleanrl_loop.py --total-steps 40000     # Pendulum, spin as fast as you can
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import metricwrap
from metricwrap.loader import load_spec_text

SPIN = """
env: {id: Pendulum-v1}
metric:
  components: {spin: "mean(abs(obs[2]))"}
  aggregator: "spin"
  set_size: 2
reward: {updates: 16, gamma: 0.99}
outer: {batch_sets: 8, extra_sets: 4, replay_capacity: 64}
"""


def mlp(n_in: int, n_out: int, out_std: float) -> nn.Sequential:
    last = nn.Linear(64, n_out)
    nn.init.orthogonal_(last.weight, out_std)
    nn.init.zeros_(last.bias)
    return nn.Sequential(nn.Linear(n_in, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), last)


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, reward_dim: int):
        super().__init__()
        self.critic = mlp(obs_dim, reward_dim, 1.0)  # V(s) ∈ R^D', one output per component
        self.actor_mean = mlp(obs_dim, act_dim, 0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor_mean(obs)
        return torch.distributions.Normal(mean, self.actor_logstd.expand_as(mean).exp())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spec", help="a YAML spec (default: the spin metric above)")
    p.add_argument("--env-id", default="Pendulum-v1")
    p.add_argument("--total-steps", type=int, default=40_000)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--num-steps", type=int, default=256)
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--update-epochs", type=int, default=10)
    p.add_argument("--num-minibatches", type=int, default=16)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.0)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    spec = metricwrap.load_spec(args.spec) if args.spec else load_spec_text(SPIN, "spin.yaml")
    # SAME_STEP autoreset: obs after a done step is s_0 of the next episode, no fake steps.
    envs = gym.make_vec(
        args.env_id,
        num_envs=args.num_envs,
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
    )
    envs = gym.wrappers.vector.ClipAction(envs)
    envs = metricwrap.wrap(envs, spec, vector=True, refit_every=5, seed=args.seed)
    N, T, D = args.num_envs, args.num_steps, envs.single_reward_space.shape[0]
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim, D)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs = torch.zeros(T, N, obs_dim)
    actions = torch.zeros(T, N, act_dim)
    logprobs = torch.zeros(T, N)
    rewards = torch.zeros(T, N, D)
    dones = torch.zeros(T, N)
    values = torch.zeros(T, N, D)

    next_obs = torch.as_tensor(envs.reset(seed=args.seed)[0], dtype=torch.float32)
    next_done = torch.zeros(N)
    batch = T * N
    minibatch = batch // args.num_minibatches
    for iteration in range(1, args.total_steps // batch + 1):
        episodes_before = envs.online.episodes
        for t in range(T):
            obs[t], dones[t] = next_obs, next_done
            with torch.no_grad():
                dist = agent.dist(next_obs)
                action = dist.sample()
                logprobs[t] = dist.log_prob(action).sum(-1)
                values[t] = agent.critic(next_obs)
            actions[t] = action
            next_obs_np, reward, term, trunc, _ = envs.step(action.numpy())
            rewards[t] = torch.as_tensor(reward)  # (N, D') learned vectors
            next_obs = torch.as_tensor(next_obs_np, dtype=torch.float32)
            next_done = torch.as_tensor(np.logical_or(term, trunc), dtype=torch.float32)

        # Per-component GAE: δ_t = r_t + γ V(s_{t+1}) (1 − done_{t+1}) − V(s_t),
        # A_t = δ_t + γ λ (1 − done_{t+1}) A_{t+1}   (all (N, D'))
        with torch.no_grad():
            next_value = agent.critic(next_obs)
            advantages = torch.zeros(T, N, D)
            last = torch.zeros(N, D)
            for t in reversed(range(T)):
                not_done = 1.0 - (next_done if t == T - 1 else dones[t + 1])
                following = next_value if t == T - 1 else values[t + 1]
                delta = rewards[t] + args.gamma * following * not_done[:, None] - values[t]
                last = delta + args.gamma * args.gae_lambda * not_done[:, None] * last
                advantages[t] = last
            returns = advantages + values
            # chain rule: Â_t = ∇ρ̂(Ĵ) · A_t, w from the wrapper's latest refit
            weights = torch.as_tensor(envs.online.weights)
            scalar_adv = advantages @ weights

        b_obs, b_actions = obs.reshape(batch, -1), actions.reshape(batch, -1)
        b_logprobs, b_adv = logprobs.reshape(batch), scalar_adv.reshape(batch)
        b_returns = returns.reshape(batch, D)
        for _ in range(args.update_epochs):
            for idx in torch.randperm(batch).split(minibatch):
                dist = agent.dist(b_obs[idx])
                ratio = (dist.log_prob(b_actions[idx]).sum(-1) - b_logprobs[idx]).exp()
                adv = (b_adv[idx] - b_adv[idx].mean()) / (b_adv[idx].std() + 1e-8)
                # clipped surrogate: −min(ρ_t Â_t, clip(ρ_t, 1 − ε, 1 + ε) Â_t)
                clipped = ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(-adv * ratio, -adv * clipped).mean()
                # critic: Σ_d (V_d(s) − G_d)², every reward component regressed
                v_loss = 0.5 * ((agent.critic(b_obs[idx]) - b_returns[idx]) ** 2).sum(-1).mean()
                entropy = dist.entropy().sum(-1).mean()
                loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        finished = envs.online.episodes - episodes_before
        if finished:
            nus = envs.online.recent_nus(finished)
            print(
                f"iteration {iteration}: {iteration * batch} steps, true metric of the "
                f"{len(nus)} episodes finished = {envs.online.metric.score(nus):.3f}, "
                f"refits = {envs.online.refits}, w = {weights.numpy().round(3)}"
            )
    envs.close()


if __name__ == "__main__":
    main()
