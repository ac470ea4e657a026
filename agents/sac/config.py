"""SAC's hyperparameters (``agent.params`` of ``agent.backend: sac``).

Defaults are the usual values of the SAC literature (Haarnoja et al. 2018, "Soft Actor-Critic
Algorithms and Applications"; the same as Stable-Baselines3's and CleanRL's): Adam at 3·10⁻⁴
for actor, critics and temperature, minibatches of 256, two hidden layers of 256 ReLU units,
Polyak τ = 0.005, γ = 0.99, a replay of 10⁶ transitions, 5,000 uniformly random steps before
the first update, one gradient step per env step, target entropy −dim(A).
"""

from __future__ import annotations

from typing import Literal

import pydantic

from ..networks import Width

#: the largest replay buffer (transitions; it is allocated whole, lazily paged in)
MOST_TRANSITIONS = 10_000_000


class SACConfig(pydantic.BaseModel, extra="forbid", allow_inf_nan=False, strict=True):
    """SAC hyperparameters, under CleanRL's / Stable-Baselines3's names where they share one."""

    steps_per_learn: int = pydantic.Field(
        1000,
        gt=0,
        le=10**7,
        description="vector steps of one `learn` call (env steps per env; the inner loop's "
        "unit of work: LR4GPM's inner iteration). Ĵ and w = ∇ρ̂(Ĵ) are fixed for a call",
    )
    learning_rate: float = pydantic.Field(3e-4, gt=0, description="actor learning rate")
    critic_learning_rate: float = pydantic.Field(3e-4, gt=0, description="twin critics' rate")
    alpha_learning_rate: float = pydantic.Field(3e-4, gt=0, description="log α's rate")
    batch_size: int = pydantic.Field(256, gt=0, le=1_000_000, description="minibatch per step")
    hidden_sizes: list[Width] = pydantic.Field(
        [256, 256], min_length=1, max_length=16, description="hidden layers of actor and critics"
    )
    gamma: float = pydantic.Field(0.99, gt=0, lt=1, description="discount γ of the critics")
    tau: float = pydantic.Field(0.005, gt=0, le=1, description="Polyak step of the targets")
    buffer_size: int = pydantic.Field(
        1_000_000, gt=0, le=MOST_TRANSITIONS, description="replay capacity in transitions"
    )
    learning_starts: int = pydantic.Field(
        5000,
        ge=0,
        description="env steps of uniformly random actions before the first update, counted "
        "under the phase the runner gives (train)",
    )
    updates_per_step: float = pydantic.Field(
        1.0,
        gt=0,
        le=64,
        description="gradient steps per env step (with N envs, N × this per vector step; a "
        "fraction accumulates)",
    )
    alpha: float = pydantic.Field(1.0, gt=0, description="the initial entropy temperature α")
    autotune: bool = pydantic.Field(
        True, description="learn α so that the policy's entropy tracks target_entropy"
    )
    target_entropy: float | Literal["auto"] = pydantic.Field(
        "auto", description="the entropy α aims at; auto: −dim(A)"
    )
    j_hat_episodes: int = pydantic.Field(
        10,
        gt=0,
        le=10_000,
        description="Ĵ = the mean return, under the current reward, of this many of the most "
        "recent whole episodes in the replay",
    )
