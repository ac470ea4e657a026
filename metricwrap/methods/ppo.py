"""``train.method: ppo`` — the standard-RL baseline: the backend's PPO on the env's own reward,
or on ``train.engineered_reward`` (a per-step expression: just another reward source)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..reward.source import EngineeredReward, EnvReward
from .base import Context, MethodBase, Outcome, checked, identity_rho

if TYPE_CHECKING:
    from ..agents.protocol import AgentBackend
    from ..metrics import Metric
    from ..spec import Spec


class PPO(MethodBase):
    name = "ppo"

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        return 1

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        engineered = ctx.engineered
        self.reward = EnvReward() if engineered is None else EngineeredReward(engineered)

    def iterate(self, agent: AgentBackend, iteration: int) -> Outcome:
        learned = agent.learn(self.ctx.runner, self.reward, identity_rho)
        return Outcome(agent, checked(learned.stats, "PPO update"))
