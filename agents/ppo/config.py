"""PPO's hyperparameters (``agent.params`` of ``agent.backend: ppo``) and the policy they pick."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pydantic

from ..networks import ActorNetwork, Distribution, Width
from ..schedule import Anneal

# The policy for finite, asymmetric Box bounds under ``distribution: auto``: on rates such as
# Iroko's in [0.001, 1] the clipped Gaussian keeps ahead of the squashed Gaussian and the Beta,
# which start at mid-range actions (half of every link's capacity) that fill the queues.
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


#: the longest rollout per env (its buffers are allocated whole): 10⁶ steps
MOST_STEPS = 1_000_000


class PPOConfig(pydantic.BaseModel, extra="forbid", allow_inf_nan=False, strict=True):
    """PPO hyperparameters. Defaults are the paper's Hopper column (LR4GPM's PPO table)."""

    num_steps: int = pydantic.Field(
        2048, gt=0, le=MOST_STEPS, description="rollout steps per env per update (n_H)"
    )
    learning_rate: float = pydantic.Field(8e-4, gt=0, description="actor learning rate (l_a)")
    critic_learning_rate: float = pydantic.Field(
        1e-3, gt=0, description="critic learning rate (l_c)"
    )
    hidden_sizes: list[Width] = pydantic.Field(
        [64, 64], min_length=1, max_length=16, description="hidden layers of actor and critic"
    )
    activation: Literal["tanh", "relu"] = pydantic.Field("tanh", description="hidden activation")
    update_epochs: int = pydantic.Field(10, gt=0, le=10_000, description="passes over each rollout")
    minibatch_size: int = pydantic.Field(
        128,
        gt=0,
        le=MOST_STEPS,
        description="samples per gradient step; a stated value at most num_steps × "
        "env.num_envs (the default beside a smaller rollout: the whole rollout)",
    )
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
    per_agent: bool = pydantic.Field(
        False,
        description="per-agent credit for a shared actor: action dimension i is agent i, "
        "rewarded with its own exact term of every ν component (each a sum over agents, "
        "sum(agents(info.<total>, info.<parts>))); a centralised critic of H·D outputs, GAE "
        "per agent, Â_i = ∇ρ̂(Ĵ) · A^GAE_i at the global Ĵ, and the surrogate summed over "
        "dimensions, each with its own ratio (agents/ppo/per_agent.py); needs advantage: "
        "chain_rule",
    )
    init_log_std: float = pydantic.Field(0.0, description="initial log σ of the Gaussian policy")
    log_std_anneal: Anneal | None = pydantic.Field(
        None,
        description="log σ moves linearly from init_log_std to `end` over `steps` trained "
        "transitions (the updates' batches, summed), then holds (σ is then scheduled, not "
        "learned); null: σ is learned (PPO's usual state-independent log σ)",
    )
    lr_anneal: Anneal | None = pydantic.Field(
        None,
        description="every learning rate (actor, critic, actor.state_lr_scale's group) is "
        "multiplied by a factor that moves linearly from 1 to `end` (between 0 and 1) over "
        "`steps` trained transitions, then holds — CleanRL's anneal_lr with end 0, over a "
        "horizon you set (e.g. train.total_steps); null: constant learning rates",
    )
    actor: ActorNetwork = pydantic.Field(
        default_factory=ActorNetwork,
        description="the actor's shape (agents/networks.py: ActorNetwork): shared (one "
        "network for every action dimension), state_lr_scale, init_action",
    )
    distribution: Literal["auto", "gaussian", "squashed", "beta"] = pydantic.Field(
        "auto",
        description="the policy over a Box (agents/networks.py: Actor): gaussian (clipped or "
        "rescaled onto the bounds), squashed (tanh onto the bounds, exact log-prob) or beta "
        "(Chou et al. 2017); auto: gaussian for infinite or symmetric bounds, "
        f"{FINITE_ASYMMETRIC_DEFAULT} for finite asymmetric ones",
    )
    rescale_actions: bool = pydantic.Field(
        True,
        description="map the Gaussian's [-1, 1] onto finite Box bounds [low, high] (the "
        "identity for MuJoCo's [-1, 1]); False clips samples to the bounds instead",
    )

    @pydantic.model_validator(mode="after")
    def _per_agent_chain_rule(self) -> PPOConfig:
        if self.per_agent and self.advantage != "chain_rule":
            raise ValueError(
                "per_agent weights each agent's GAE by ∇ρ̂(Ĵ) (the chain rule); "
                f"advantage: {self.advantage} has no per-agent form — use chain_rule"
            )
        return self

    @pydantic.field_validator("lr_anneal")
    @classmethod
    def _a_share_of_each_rate(cls, value: Anneal | None) -> Anneal | None:
        if value is not None and not 0.0 <= value.end <= 1.0:
            raise ValueError(
                f"lr_anneal.end is the share of each learning rate left after lr_anneal.steps: "
                f"between 0 and 1; got {value.end}"
            )
        return value
