"""``train.method: reinforce`` — the exact gradient of ρ(E[ν]) with whole-episode weights.

    ∇_θ ρ(E[ν]) = ∇ρ(J) · E[ν(η) ∇_θ log π(η)],   J ≈ ν̄ = mean ν over the rollout's episodes,

so each step of episode η is weighted by w_η = ∇ρ(ν̄) · (ν(η) − ν̄) (ν̄ as a baseline lowers
the variance), standardised over the episodes, and the backend takes one REINFORCE step
(``policy_gradient_update``). Needs a backend whose rollouts the method holds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from ..data.collection import attach_nu
from ..errors import MethodError
from .base import MethodBase, Outcome, checked

if TYPE_CHECKING:
    from ..agents.protocol import AgentBackend, Backend
    from ..metrics import Metric
    from ..spec import Spec


class Reinforce(MethodBase):
    name = "reinforce"

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        return 1

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        if not backend.rollouts:
            raise MethodError(
                ["train", "method"],
                f"train.method: reinforce needs a backend whose rollouts it can hold "
                f"(the built-in ppo); agent.backend {backend.name!r} runs its own loop",
            )

    def iterate(self, agent: AgentBackend, iteration: int) -> Outcome:
        runner, metric = self.ctx.runner, self.ctx.metric
        start = runner.steps
        rollout = agent.collect(runner, phase="train")
        trajs = attach_nu(metric, rollout.episodes)
        if len(trajs) < 2:
            return Outcome(agent, {"reinforce/episodes": float(len(trajs))})
        nus = np.stack([tr.nu for tr in trajs])
        nu_bar = torch.tensor(nus.mean(0), requires_grad=True)
        metric.rho_torch(nu_bar).backward()
        # w_η = ∇ρ(ν̄) · (ν(η) − ν̄), standardised
        w_episode = (torch.as_tensor(nus) - nu_bar.detach()) @ nu_bar.grad
        w_episode = w_episode / (w_episode.std() + 1e-8)
        weights = torch.zeros(rollout.num_steps, rollout.num_envs)
        for tr, w in zip(trajs, w_episode.tolist()):
            end = tr.end_step - start
            weights[end - tr.length + 1 : end + 1, tr.env] = w
        flat = rollout.num_steps * rollout.num_envs
        stats = agent.policy_gradient_update(
            rollout.obs.reshape(flat, -1),
            rollout.actions.reshape(flat, *rollout.actions.shape[2:]),
            weights.reshape(flat),
        )
        stats["reinforce/episodes"] = float(len(trajs))
        return Outcome(agent, checked(stats, "REINFORCE update"))
