"""Per-agent credit for a shared actor (``agent.params.per_agent``): each action dimension is an
agent with its own exact reward, its own GAE and its own term of the surrogate.

Where every ν component is a sum over agents of per-agent per-step terms
(``sum(agents(info.x, info.x_per_agent))``, :mod:`metricwrap.expr.agents`), agent i (action
dimension i) has the exact vector reward r_t,i ``(D,)`` with Σ_i r_t,i = r_t, and J = Σ_i J_i.
By the chain rule

    ∇_θ ρ̂(J) = Σ_d ∂ρ̂/∂J_d (Ĵ) · Σ_i ∇_θ J_i,d,

and because the Gaussian's log-probability factorises over dimensions, log π(a | s) =
Σ_i log π_i(a_i | s), agent i's share of the gradient may take its own advantage (as MAPPO
trains parameter-shared agents on individual rewards):

    Â_t,i = w · A^GAE_t,i,     w = ∇ρ̂(Ĵ),  Ĵ = Σ_i Ĵ_i  (the global estimate)
    L^CLIP = mean_t Σ_i min(ω_t,i Â_t,i, clip_ε(ω_t,i) Â_t,i),  ω_t,i = π_i(a_t,i|s_t)/π_old,i(…)

Dropping agent j's reward from agent i's advantage removes the terms Cov(∇ log π_i, r_j), whose
expectation is not zero in general — the variance is lower at the price of this bias, MAPPO's
trade; where agent j's reward does not depend on agent i's action the bias is zero.

The critic is centralised: one network on the whole observation with H·D outputs, V_i,d(s),
the value of agent i's component d. It needs nothing of the observation's layout (a shared
value head on per-agent blocks would assume each agent's block shows what its return depends
on, which a host's own paths do not: other hosts' rates queue them too).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from ...errors import RunError
from ...reward.chain_rule import critic_j_hat, start_j_hat
from ...reward.source import ExactReward
from ..advantage import chain_rule_advantage
from ..networks import Actor, beta_concentrations, shared_forward
from ..protocol import RhoHat
from ..rollout import Rollout
from .config import PPOConfig
from .update import rollout_gae

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)
FIELD = "agent.params.per_agent"


def factorised_log_prob_entropy(
    actor: Actor, obs: torch.Tensor, actions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """log π_i(a_i | s) of each action dimension ``(B, A)`` — summed over i, the actor's own
    ``log_prob_entropy`` — and the entropy, as the actor gives it. The bounds mapping's
    constant log-Jacobian is spread evenly over the dimensions (it cancels in every ratio).

    Example:
        >>> import torch
        >>> from metricwrap.agents.networks import Actor
        >>> actor = Actor(2, 2, False, [4], "tanh", -1.0, torch.Generator().manual_seed(0))
        >>> obs, a = torch.zeros(3, 2), torch.ones(3, 2)
        >>> per_dim, _ = factorised_log_prob_entropy(actor, obs, a)
        >>> per_dim.shape, torch.allclose(per_dim.sum(-1), actor.log_prob_entropy(obs, a)[0])
        (torch.Size([3, 2]), True)
    """
    out = shared_forward(actor.net, obs, actor.blocks)
    A = actions.shape[-1]
    if actor.distribution == "beta":
        alpha, beta = beta_concentrations(out)
        log_norm = torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)
        log_p = (alpha - 1) * torch.log(actions) + (beta - 1) * torch.log1p(-actions) - log_norm
        entropy = torch.distributions.Beta(alpha, beta).entropy().sum(-1) + actor.log_scale
        return log_p - actor.log_scale / A, entropy
    # log N(u_i; μ_i, σ_i) = −½((u_i − μ_i)/σ_i)² − log σ_i − ½ log 2π
    z = (actions - out) * torch.exp(-actor.log_std)
    log_p = -0.5 * z.square() - actor.log_std - _LOG_SQRT_2PI
    entropy = (actor.log_std + 0.5 + _LOG_SQRT_2PI).sum()
    if actor.distribution == "squashed":
        log_det = 2.0 * (math.log(2.0) - actions - nn.functional.softplus(-2.0 * actions))
        log_p = log_p - log_det - actor.log_scale / A
    return log_p, entropy


def agent_rewards(reward: Any, rollout: Rollout, agents: int) -> torch.Tensor:
    """Each agent's exact vector reward ``(T, N, A, D)`` from the reward source, or a
    `RunError` naming why the run has none: a reward that is not every ν component's exact
    one, a component that is not a sum over agents, a per-agent field of another length than
    the action."""
    if not isinstance(reward, ExactReward):
        raise RunError(
            f"{FIELD}: per-agent rewards need every ν component's exact per-step reward, each "
            "a sum over agents (sum(agents(info.<total>, info.<parts>)), reward.decompose: "
            "auto, train.method: lr4gpm); this run's reward is "
            f"{type(reward).__name__} — remove {FIELD}"
        )
    exact = reward.exact
    refused = exact.agent_refusal()
    if refused is not None:
        name, why = refused
        raise RunError(
            f"metric.components.{name}: {FIELD} needs every component to be a sum over agents "
            "of per-agent terms, e.g. sum(agents(info.<total>, info.<parts>)); this one is "
            f"not: {why}"
        )
    T, N = rollout.num_steps, rollout.num_envs
    per_agent = exact.agent_rewards(exact.rollout_fields(rollout))  # (T·N, H, D)
    if per_agent.shape[1] != agents:
        raise RunError(
            f"{FIELD}: the per-agent info fields have {per_agent.shape[1]} entries per step "
            f"but the action has {agents} dimensions (agent i acts with dimension i)"
        )
    return torch.from_numpy(per_agent).reshape(T, N, agents, -1)


def agent_advantages(
    rollout: Rollout, rewards: torch.Tensor, rho_hat: RhoHat, cfg: PPOConfig
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Per-agent chain-rule advantages Â ``(T, N, A)``, the per-agent vector λ-returns
    ``(T, N, A·D)`` (the critic's targets, its output layout) of `rewards` ``(T, N, A, D)``,
    and ρ̂(Ĵ) at the global Ĵ = Σ_i Ĵ_i. ``rollout.values``: ``(T, N, A·D)``."""
    T, N, A, D = rewards.shape
    # GAE of each agent's each component: the recursion is per column, so (A·D) columns
    vector_adv, returns, columns_to_go = rollout_gae(rollout, rewards.reshape(T, N, A * D), cfg)

    def to_go() -> torch.Tensor:  # Σ_k γ^k r_{t+k}, summed over agents, nothing bootstrapped
        return columns_to_go().reshape(T, N, A, D).sum(2)

    with torch.no_grad():
        values = rollout.values.reshape(T, N, A, D).sum(2)  # V(s) = Σ_i V_i(s)
        total = returns.reshape(T, N, A, D).sum(2)
        j_hat = (
            start_j_hat(rho_hat, values, total, rollout.episode_start, to_go)
            if cfg.j_hat == "critic"
            else critic_j_hat(total, rollout.episode_start)
        )
        # Â_t,i = ∇ρ̂(Ĵ) · A^GAE_t,i
        advantages = chain_rule_advantage(vector_adv.reshape(T, N, A, D), j_hat, rho_hat)
        return advantages, returns, float(rho_hat(j_hat))
