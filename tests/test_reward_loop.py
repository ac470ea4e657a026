"""The shared reward plumbing: the reward loop (episodes → ν → 𝔅 → refit), reward sources and
the chain-rule estimates of Ĵ."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from metricwrap.agents import Rollout
from metricwrap.data.runner import StepResult
from metricwrap.data.trajectory import Trajectory
from metricwrap.errors import RunError
from metricwrap.expr import StepExpr
from metricwrap.loader import load_plan_text
from metricwrap.reward import chain_rule
from metricwrap.reward.loop import RewardLoop
from metricwrap.reward.source import EngineeredReward

SPEC = (
    "env: {id: CartPole-v1}\nmetric: {catalog: standard_rl, params: {gamma: 0.5}}\n"
    "reward: {decompose: learned}"  # r_ψ learns the return, which would be exact under auto
)


def episode(length: int, action: int) -> Trajectory:
    fields = {
        "obs": np.arange(length * 4, dtype=np.float32).reshape(length, 4),
        "action": np.full(length, action, dtype=np.float32),  # a recorder stores indices
        "reward": np.ones(length),
        "terminated": np.zeros(length),
        "truncated": np.zeros(length),
    }
    return Trajectory(fields, np.zeros(4, np.float32))


def loop() -> RewardLoop:
    space = gym.make("CartPole-v1")
    return RewardLoop(load_plan_text(SPEC).reward, space.observation_space, space.action_space)


def test_add_attaches_nu_encodes_actions_one_hot_and_observes():
    rl = loop()
    episodes = [episode(2, 1), episode(3, 0)]
    rl.add(episodes)
    assert [t.nu.tolist() for t in episodes] == [[1.5], [1.75]]  # Σ 0.5^t
    assert rl.buffer.nus[:, 0].tolist() == [1.5, 1.75]
    assert rl.buffer.action[0].tolist() == [[0.0, 1.0]] * 2  # one-hot, as r_ψ sees it
    assert episodes[0].action.tolist() == [1.0, 1.0]  # the caller's trajectory is untouched
    assert rl.learner.net.in_count.item() == 5  # 5 rows folded into the input statistics


def test_observe_can_wait_for_a_refit_point():
    rl = loop()
    rl.add([episode(2, 1)], observe=False)
    assert rl.learner.net.in_count.item() == 0
    rl.add([episode(3, 0)], observe=False)
    rl.observe()
    assert rl.learner.net.in_count.item() == 5


def test_j_hat_is_the_mean_smoothed_return_of_the_latest_episodes():
    from metricwrap.reward.refit import RewardRefit

    space = gym.make("CartPole-v1")
    refit = RewardRefit(
        load_plan_text(SPEC).reward, space.observation_space, space.action_space, window=2
    )
    refit.add([episode(2, 1), episode(3, 0), episode(1, 1)])
    refit.observe()
    rl = refit.loop
    idx = [1, 2]  # the 2 most recent
    rows = [rl.learner.rewards(rl.buffer.obs[i], rl.buffer.action[i])[:, 0] for i in idx]
    by_hand = [sum(0.99**t * float(r) for t, r in enumerate(rs)) for rs in rows]  # the agent γ
    assert refit.j_hat().tolist() == pytest.approx([np.mean(by_hand)], rel=1e-6)


def test_episode_returns_and_returns_j_hat_by_hand():
    reward = lambda o, a: torch.stack([o[:, 0], a[:, 0]], dim=-1)  # noqa: E731
    obs = [torch.tensor([[1.0], [2.0]]), torch.tensor([[4.0]])]
    act = [torch.tensor([[0.0], [1.0]]), torch.tensor([[3.0]])]
    returns = chain_rule.episode_returns(reward, obs, act, 0.5, 2)
    assert returns.tolist() == [[1.0 + 0.5 * 2.0, 0.5], [4.0, 3.0]]
    assert chain_rule.returns_j_hat(returns).tolist() == [3.0, 1.75]


def test_engineered_reward_is_the_same_per_step_and_per_rollout():
    src = EngineeredReward(StepExpr("info.speed - 2 * terminated + obs[0]"))
    T, N = 3, 2
    speed = torch.arange(T * N, dtype=torch.float64).reshape(T, N)
    term = torch.tensor([[False, True], [False, False], [True, False]])
    obs = torch.rand(T, N, 1)
    z = torch.zeros(T, N)
    ro = Rollout(obs, z[..., None], z[..., None], z, z[..., None], term, z.bool(),
                 z[..., None], torch.zeros(N, 1), z, z.bool(), info={"speed": speed})  # fmt: skip
    whole = src.rollout(ro)
    for t in range(T):
        res = StepResult(obs[t].numpy(), obs[t].numpy(), z[t].numpy(), term[t].numpy(),
                         z[t].bool().numpy(), info={"speed": speed[t].numpy()})  # fmt: skip
        step = src.step(obs[t].numpy(), z[t, :, None].numpy(), res)
        assert np.array_equal(step, whole[t].numpy())
    expected = (speed - 2 * term + obs[..., 0].double()).float()
    assert torch.equal(whole[..., 0], expected)
    with pytest.raises(RunError, match="reads info.speed, which the env does not provide"):
        src.step(obs[0].numpy(), z[0, :, None].numpy(), StepResult(*([z[0].numpy()] * 5)))
