"""``train.method: ppo`` — the standard-RL baseline: the backend's PPO on the env's own reward,
or on ``train.engineered_reward`` (a per-step expression: just another reward source)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..reward.source import EngineeredReward, EnvReward
from .base import MethodBase, checked, identity_rho

if TYPE_CHECKING:
    from ..train.loop import Trainer


class PPO(MethodBase):
    name = "ppo"

    @classmethod
    def reward_dim(cls, spec: Any, metric: Any) -> int:
        return 1

    def __init__(self, trainer: Trainer):
        super().__init__(trainer)
        engineered = trainer.plan.engineered
        self.reward = EnvReward() if engineered is None else EngineeredReward(engineered)

    def iterate(self) -> dict[str, float]:
        t = self.trainer
        return checked(t.agent.learn(t.runner, self.reward, identity_rho).stats, "PPO update")
