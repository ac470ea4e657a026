"""The sac backend: the vector critics' targets and the actor's chain-rule loss by hand, Ĵ from
whole episodes, re-labelling after a refit, copies and exact checkpoints, on toy envs."""

from __future__ import annotations

import io
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from metricwrap.agents import AgentBackend, RolloutAgent, registry
from metricwrap.agents.sac import BACKEND, SACAgent, SACConfig
from metricwrap.agents.sac.update import actor_loss, critic_loss, critic_targets
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.errors import UserError
from metricwrap.reward.source import EnvReward

GAMMA = 0.5


class LineEnv(gym.Env):
    """obs = [t, action last taken]; reward = 1 every step; terminates at `terminate_at`."""

    observation_space = Box(-100.0, 100.0, (2,), np.float32)
    action_space = Box(-2.0, 2.0, (1,), np.float32)

    def __init__(self, terminate_at: int | None = None) -> None:
        self.terminate_at, self.t, self.last = terminate_at, 0, 0.0

    def _obs(self) -> np.ndarray:
        return np.array([self.t, self.last], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.last = 0, 0.0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        self.last = float(action[0])
        return self._obs(), 1.0, self.t == self.terminate_at, False, {}


def line_runner(length: int = 3, terminate: bool = False, num_envs: int = 2) -> EnvRunner:
    """Episodes of `length` steps: terminated, or truncated by a time limit."""
    make = (
        (lambda: LineEnv(length))
        if terminate
        else (lambda: gym.wrappers.TimeLimit(LineEnv(), length))
    )
    envs = SyncVectorEnv([make] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
    runner = EnvRunner(envs, StepCounter(), None)
    runner.reset(seed=0)
    return runner


class ScaledObsReward:
    """A learned-style source: r(s, a) = scale · [t, 1] per transition (D = 2), read from the
    stored observation at update time; changing `scale` stands for a refit of r_ψ."""

    info_keys = frozenset()
    dim = 2

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale
        self.flat = lambda obs, act: (
            self.scale * torch.stack([obs[..., 0], torch.ones_like(obs[..., 0])], -1)
        )

    def rollout(self, rollout):
        return self.flat(rollout.obs, rollout.env_actions)

    def step(self, obs, actions, result):
        raise AssertionError("sac takes its rewards from stored transitions, never per step")


def tiny_config(**kw) -> SACConfig:
    base = dict(hidden_sizes=[8], batch_size=4, learning_starts=4, steps_per_learn=6, gamma=GAMMA)
    return SACConfig(**{**base, **kw})


def make_agent(reward_dim: int = 1, seed: int = 0, **kw) -> SACAgent:
    return SACAgent(LineEnv.observation_space, LineEnv.action_space, reward_dim,
                    tiny_config(**kw), seed)  # fmt: skip


def test_registered_as_a_vector_backend_that_keeps_no_rollouts():
    backend = registry.get("sac")
    assert backend is BACKEND
    assert backend.supports_vector_critic and not backend.rollouts and backend.exact_rewards
    assert dict(backend.outer_defaults) == {"candidates": 0}
    agent = backend.create(LineEnv.observation_space, LineEnv.action_space, 2, {})
    assert isinstance(agent, AgentBackend) and not isinstance(agent, RolloutAgent)
    c = agent.config
    assert (c.learning_rate, c.batch_size, c.hidden_sizes, c.tau, c.gamma) == (
        3e-4, 256, [256, 256], 0.005, 0.99,
    )  # fmt: skip
    assert (c.learning_starts, c.buffer_size, c.updates_per_step) == (5000, 1_000_000, 1.0)
    assert agent.target_entropy == -1.0


def test_refuses_discrete_and_unbounded_actions():
    with pytest.raises(UserError, match="1-D Box action space"):
        SACAgent(LineEnv.observation_space, gym.spaces.Discrete(3), 1, tiny_config(), 0)
    with pytest.raises(UserError, match="finite"):
        SACAgent(LineEnv.observation_space, Box(-np.inf, np.inf, (1,)), 1, tiny_config(), 0)


def test_critic_targets_by_hand():
    # B = 2, D = 2: a continuing and a terminated transition; the twins disagree per component
    r = torch.tensor([[1.0, -1.0], [2.0, 0.5]])
    term = torch.tensor([False, True])
    next_q = torch.tensor([[[4.0, 0.0], [9.0, 9.0]], [[2.0, 6.0], [9.0, 9.0]]])  # (2, B, D)
    logp = torch.tensor([-0.5, 3.0])
    y = critic_targets(r, term, next_q, logp, alpha=0.25, gamma=0.5)
    # row 0: min_j Q' = [2, 0]; − α log π = +0.125; y = r + 0.5 · [2.125, 0.125]
    # row 1: terminated, y = r
    assert y.tolist() == [[2.0625, -0.9375], [2.0, 0.5]]
    q = torch.tensor([[[2.0, 0.0], [2.0, 0.5]], [[3.0, -1.0], [1.0, 0.5]]])
    # twin 1 errors: [−0.0625, 0.9375], [0, 0]; twin 2: [0.9375, −0.0625], [−1, 0]
    expected = (0.0625**2 + 0.9375**2 + 0.9375**2 + 0.0625**2 + 1.0) / 2
    assert critic_loss(q, y).item() == pytest.approx(expected, rel=1e-7)


def test_actor_loss_weights_components_by_w():
    q = torch.tensor([[[1.0, 4.0], [0.0, 2.0]], [[2.0, 3.0], [1.0, -2.0]]])  # (2, B, D)
    logp = torch.tensor([0.5, -1.0])
    # min_j Q = [[1, 3], [0, −2]]; w · min = [2·1 − 3, 2·0 + 2] = [−1, 2]
    # α log π = [0.125, −0.25]; mean([0.125 + 1, −0.25 − 2]) = −0.5625
    loss = actor_loss(q, logp, torch.tensor([2.0, -1.0]), 0.25)
    assert loss.item() == -0.5625


def _set_constant(critic, values: list[list[float]]) -> None:
    """Every weight 0 and the last bias Q_j = values[j] ``(D,)``: Q_j(s, a) = values[j]."""
    with torch.no_grad():
        for w in critic.weights:
            w.zero_()
        for b in critic.biases:
            b.zero_()
        critic.biases[-1].copy_(torch.tensor(values)[:, None, :])


def test_an_update_regresses_on_the_targets_of_its_own_nets_by_hand():
    """A tiny MDP (episodes of 3 steps, terminated): the critic loss the agent reports is
    Σ_j Σ_d mean_B (Q_j,d − y_d)² with y from its target critics and actor, worked by hand."""
    agent = make_agent(reward_dim=2)
    runner = line_runner(length=3, terminate=True)
    reward = ScaledObsReward(2.0)  # r = [2t, 2]
    agent.config = agent.config.model_copy(update={"learning_starts": 10**6})  # fill only
    agent.learn(runner, reward, lambda v: v.sum(-1))
    _set_constant(agent.critic, [[0.0, 0.0], [0.0, 0.0]])
    _set_constant(agent.critic_target, [[1.0, 5.0], [3.0, 2.0]])  # min_j Q' = [1, 2]
    with torch.no_grad():  # μ = 0 and log σ = −1 everywhere
        for layer in agent.actor.layers:
            layer.weight.zero_()
            layer.bias.zero_()
        agent.actor.layers[-1].bias[1] = -1.0
    # the agent's next draws, replayed: the minibatch, then the noise (ε for s, ε' for s')
    g = torch.Generator()
    g.set_state(agent.generator.get_state())
    index = torch.randint(len(agent.replay), (4,), generator=g)
    eps = torch.randn((2, 4, 1), generator=g)[1, :, 0].double()
    rows = agent.replay.gather(index)
    t, term = rows["obs"][:, 0].double(), rows["terminated"]
    sigma = math.exp(-1.0)
    u = sigma * eps
    logp = (
        -0.5 * eps**2
        + 1.0
        - 0.5 * math.log(2 * math.pi)
        - 2 * (math.log(2) - u - torch.nn.functional.softplus(-2 * u))
    )
    alpha = 1.0  # the initial α
    soft = torch.stack([1.0 - alpha * logp, 2.0 - alpha * logp], -1)
    y = torch.stack([2 * t, torch.full_like(t, 2.0)], -1) + GAMMA * (~term).double()[:, None] * soft
    expected = 2 * y.square().mean(0).sum().item()  # both twins output 0
    stats = agent._update(reward, lambda v: v.sum(-1), {"reward": 0.0})
    assert stats["critic_loss"] == pytest.approx(expected, rel=1e-5)
    assert bool(term.any()) and bool((~term).any())  # this draw holds both kinds


def test_j_hat_is_the_mean_discounted_return_of_recent_whole_episodes():
    """Truncated episodes of 3 steps with r = [2t, 2] (t = the step's observation 0, 1, 2):
    R = [2(0 + 1·γ + 2·γ²), 2(1 + γ + γ²)] = [2, 3.5] at γ = 0.5; w = ∇ log(R₀) + log(R₁)."""
    agent = make_agent(reward_dim=2, learning_starts=0, j_hat_episodes=3)
    reward = ScaledObsReward(2.0)
    learned = agent.learn(line_runner(3), reward, lambda v: v[..., 0] - v[..., 1])
    assert len(learned.episodes) == 4  # 6 vector steps × 2 envs / 3
    # w is computed at the first update, when no episode has finished: the stationary estimate
    # over the newest vector step (t = 0, both envs): r = [0, 2] / (1 − γ)
    assert agent.j_hat.tolist() == [0.0, 4.0] and agent.weights.tolist() == [1.0, -1.0]
    agent.learn(line_runner(3), reward, lambda v: v[..., 0] + 3 * v[..., 1])
    assert agent.j_hat.tolist() == [2.0, 3.5]
    assert agent.weights.tolist() == [1.0, 3.0]
    agent.learn(line_runner(3), reward, lambda v: torch.log(v).sum(-1))
    assert agent.weights.tolist() == pytest.approx([0.5, 1 / 3.5])
    assert agent.replay.episodes.shape == (3, 3)  # the latest j_hat_episodes noted


def test_rewards_are_taken_at_update_time_so_a_refit_relabels_old_transitions():
    agent = make_agent(reward_dim=2, learning_starts=10**6)
    reward = ScaledObsReward(1.0)
    agent.learn(line_runner(3), reward, lambda v: v.sum(-1))
    index = torch.arange(len(agent.replay))
    before = agent._rewards(reward, index)
    obs_t = agent.replay.gather(index)["obs"][:, 0]
    assert before.tolist() == torch.stack([obs_t, torch.ones_like(obs_t)], -1).tolist()
    reward.scale = -3.0  # the refit
    after = agent._rewards(reward, index)
    assert after.tolist() == (-3.0 * before).tolist()
    # and the update's minibatch reads the new labels: its mean reward is −3 × [mean t, 1]
    g = torch.Generator()
    g.set_state(agent.generator.get_state())
    batch = torch.randint(len(agent.replay), (4,), generator=g)
    stats = agent._update(reward, lambda v: v.sum(-1), {"reward": 0.0})
    assert stats["reward/mean"] == pytest.approx(after[batch].mean().item())


def test_learn_counts_random_steps_then_updates_per_env_step():
    agent = make_agent(learning_starts=4, updates_per_step=0.5, steps_per_learn=6)
    runner = line_runner(3)
    learned = agent.learn(runner, EnvReward(), lambda v: v[..., 0])
    # 12 env steps: the first 4 random (2 vector steps), then 4 vector steps × 2 envs × 0.5
    assert runner.counter["train"] == 12 and agent.env_steps == 12
    assert learned.stats["updates"] == 4.0 and agent.updates == 4
    assert learned.rollout is None and len(learned.episodes) == 4
    assert learned.stats["buffer/transitions"] == 12.0


def test_actions_stay_within_the_bounds_and_deterministic_is_tanh_of_the_mean():
    agent = make_agent()
    obs = np.array([[0.0, 0.0], [1.0, -1.0]], np.float32)
    with torch.no_grad():
        mean, _ = agent.actor(torch.from_numpy(obs))
    expected = 2.0 * np.tanh(mean.numpy())  # bounds ±2: low + (a + 1)(high − low)/2 = 2a
    np.testing.assert_allclose(agent.act(obs, deterministic=True), expected, atol=1e-6)
    samples = np.stack([agent.act(obs) for _ in range(50)])
    assert samples.min() >= -2 and samples.max() <= 2 and samples.std() > 0.1


def _learn_twice(agent: SACAgent) -> dict:
    stats = {}
    for k in range(2):
        runner = line_runner(3)
        runner.reset(seed=10 + k)
        stats = agent.learn(runner, ScaledObsReward(1.5), lambda v: v.sum(-1)).stats
    return {k: v for k, v in stats.items() if not k.startswith("time/")}


def test_checkpoint_round_trip_continues_exactly():
    """state_dict → torch.save → torch.load(weights_only=True) → a fresh agent: the next learn
    calls give the same numbers, bit for bit, as the agent that never stopped."""
    a = make_agent(reward_dim=2, learning_starts=4)
    _learn_twice(a)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    b = make_agent(reward_dim=2, learning_starts=4, seed=123)
    b.load_state_dict(torch.load(buf, weights_only=True))
    sa, sb = _learn_twice(a), _learn_twice(b)
    assert sa == sb and sa["updates"] == 12.0
    for pa, pb in zip(a.state_dict()["critic"].values(), b.state_dict()["critic"].values()):
        assert torch.equal(pa, pb)
    held_a, held_b = a.replay.state_dict()["columns"], b.replay.state_dict()["columns"]
    assert held_a.keys() == held_b.keys() and held_a["obs"].shape == (24, 2, 2)
    assert all(torch.equal(held_a[k], held_b[k]) for k in held_a)


def test_acting_reads_the_weights_as_they_learn():
    """The numpy actor holds views of the torch parameters: after updates (and a checkpoint
    load) it acts as the torch actor does, with no copy taken."""
    agent = make_agent(reward_dim=2, learning_starts=4)
    obs = np.array([[1.0, 0.5], [2.0, -1.0]], np.float32)
    before = agent.act(obs, deterministic=True)
    _learn_twice(agent)
    with torch.no_grad():
        mean, _ = agent.actor(torch.from_numpy(obs))
    after = agent.act(obs, deterministic=True)
    np.testing.assert_allclose(after, 2.0 * np.tanh(mean.numpy()), atol=1e-6)
    assert not np.allclose(after, before)
    other = make_agent(reward_dim=2, seed=5)
    other.act(obs)  # its views exist before the load
    other.load_state_dict(agent.state_dict())
    np.testing.assert_array_equal(other.act(obs, deterministic=True), after)


def test_clone_is_independent_and_copies_the_replay():
    a = make_agent(reward_dim=2, learning_starts=4)
    _learn_twice(a)
    twin, other = a.clone(), a.clone(seed=7)
    assert len(twin.replay) == len(a.replay) == 24
    assert _learn_twice(twin) == _learn_twice(a)  # the same draws: the same numbers
    assert _learn_twice(other) != _learn_twice(a.clone())
    before = a.replay.columns["obs"][:12].clone()
    _learn_twice(other)
    assert torch.equal(a.replay.columns["obs"][:12], before)  # no shared storage
