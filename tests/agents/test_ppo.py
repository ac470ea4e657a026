"""PPOAgent: learning on toy envs, rollout bookkeeping, copies, checkpoints, determinism."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box, Discrete

from metricwrap.agents import PPOAgent, PPOConfig, Rollout
from metricwrap.data.runner import StepResult


class TargetRunner:
    """N envs; obs = a target in [-1, 1]; reward = −|a − target|; episodes truncated at `horizon`.

    Same-step autoreset like metricwrap's EnvRunner: a finished env's next_obs is already the
    new episode's first observation, final_obs holds the true last one, and episode_start says
    which envs begin an episode at their current observation.
    """

    def __init__(
        self, num_envs: int = 4, horizon: int = 5, seed: int = 0, mark_resets: bool = False
    ) -> None:
        self.num_envs = num_envs
        self.mark_resets = mark_resets
        self.horizon = horizon
        self.single_observation_space = Box(-1.0, 1.0, (1,), np.float32)
        self.single_action_space = Box(-2.0, 2.0, (1,), np.float32)
        self.rng = np.random.default_rng(seed)
        self.t = np.zeros(num_envs, dtype=int)
        self.obs = self._draw(num_envs)
        self.episode_start = np.ones(num_envs, dtype=bool)
        self.received: list[np.ndarray] = []

    def _draw(self, n: int) -> np.ndarray:
        return self.rng.uniform(-1, 1, (n, 1)).astype(np.float32)

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        self.received.append(actions.copy())
        reward = -np.abs(actions[:, 0] - self.obs[:, 0]).astype(np.float32)
        self.t += 1
        final_obs = self._draw(self.num_envs)  # each step draws a fresh target
        truncated = self.t >= self.horizon
        terminated = np.zeros(self.num_envs, dtype=bool)
        next_obs = final_obs.copy()
        if self.mark_resets:  # a reset observation ≥ 10 makes it recognisable
            next_obs[truncated] = 10.0 + self.t[truncated, None]
        self.t[truncated] = 0
        self.obs = next_obs
        self.episode_start = terminated | truncated
        return StepResult(next_obs, final_obs, reward, terminated, truncated)


class BanditRunner:
    """A 3-armed bandit with one constant observation; arm 2 pays 1, the others 0."""

    def __init__(self, num_envs: int = 8) -> None:
        self.num_envs = num_envs
        self.single_observation_space = Box(-1.0, 1.0, (2,), np.float32)
        self.single_action_space = Discrete(3)
        self.obs = np.ones((num_envs, 2), dtype=np.float32)
        self.episode_start = np.ones(num_envs, dtype=bool)

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        reward = (actions == 2).astype(np.float32)
        done = np.ones(self.num_envs, dtype=bool)
        return StepResult(self.obs.copy(), self.obs.copy(), reward, done, ~done)


def identity(x: torch.Tensor) -> torch.Tensor:
    return x[..., 0]


def small_config(**overrides) -> PPOConfig:
    base = {
        "num_steps": 32,
        "hidden_sizes": [16],
        "update_epochs": 4,
        "minibatch_size": 32,
        "learning_rate": 3e-3,
        "critic_learning_rate": 3e-3,
    }
    return PPOConfig(**{**base, **overrides})


def make_agent(runner, reward_dim: int = 1, seed: int = 0, **overrides) -> PPOAgent:
    return PPOAgent(
        runner.single_observation_space,
        runner.single_action_space,
        reward_dim,
        small_config(**overrides),
        seed,
    )


def train(agent: PPOAgent, runner, iterations: int) -> list[float]:
    means = []
    for _ in range(iterations):
        rollout = agent.collect(runner)
        means.append(float(rollout.env_reward.mean()))
        agent.update(rollout, rollout.env_reward.unsqueeze(-1), identity)
    return means


def params(agent: PPOAgent) -> list[torch.Tensor]:
    tensors = [p.detach().clone() for p in agent.actor.parameters()]
    tensors += [p.detach().clone() for p in agent.critic.parameters()]
    return tensors


def test_learns_continuous_target():
    runner = TargetRunner(num_envs=8, horizon=16)
    agent = make_agent(runner, num_steps=64, minibatch_size=64, rescale_actions=False)
    means = train(agent, runner, 20)
    # A random Gaussian policy (σ = 1) scores about −0.9; tracking the target scores near 0.
    assert np.mean(means[:2]) < -0.7
    assert np.mean(means[-3:]) > -0.35


def test_actions_are_rescaled_onto_finite_bounds():
    # u ∈ [-1, 1] ↦ low + (u + 1)·(high − low)/2; outside [-1, 1] it is clipped first
    agent = PPOAgent(Box(-1, 1, (1,)), Box(0.001, 1.0, (2,)), 1, PPOConfig(hidden_sizes=[4]), 0)
    np.testing.assert_allclose(
        agent.bounds.to_env(np.array([[0.0, 1.0], [-3.0, 0.5]])),
        [[0.5005, 1.0], [0.001, 0.75025]],
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        agent.act(np.zeros((1, 1), np.float32), deterministic=True), [[0.5005, 0.5005]], rtol=1e-6
    )
    unbounded = PPOAgent(
        Box(-1, 1, (1,)), Box(-np.inf, np.inf, (1,)), 1, PPOConfig(hidden_sizes=[4]), 0
    )
    assert unbounded.bounds.to_env(np.array([[5.0]])).tolist() == [[5.0]]  # no finite bounds


def test_learns_discrete_bandit():
    runner = BanditRunner()
    agent = make_agent(runner, num_steps=16, minibatch_size=32, ent_coef=0.0)
    means = train(agent, runner, 15)
    assert np.mean(means[:1]) < 0.5
    assert np.mean(means[-2:]) > 0.9
    assert agent.act(runner.obs, deterministic=True).tolist() == [2] * runner.num_envs


class ConstantRunner:
    """One-step episodes from a constant observation; the reward is computed by the test."""

    num_envs = 16
    single_observation_space = Box(-1.0, 1.0, (1,), np.float32)
    single_action_space = Box(-2.0, 2.0, (1,), np.float32)
    obs = np.zeros((16, 1), dtype=np.float32)
    episode_start = np.ones(16, dtype=bool)

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        done = np.ones(self.num_envs, dtype=bool)
        zeros = np.zeros(self.num_envs, dtype=np.float32)
        return StepResult(self.obs.copy(), self.obs.copy(), zeros, done, ~done)


def soft_min(x: torch.Tensor) -> torch.Tensor:
    return -0.2 * torch.logsumexp(-x / 0.2, dim=-1)


@pytest.mark.parametrize(
    ("advantage", "rho_hat", "optimum"),
    [
        ("chain_rule", soft_min, 0.6),
        ("paper", soft_min, 0.6),
        ("chain_rule", lambda x: x[..., 1], 0.2),
    ],
)
def test_nonlinear_metric_sets_the_optimum(advantage, rho_hat, optimum):
    # r = (−|a − 1|, −|a − 0.2|): the (soft) minimum of the two is best at a = 0.6, where they
    # are equal; either component alone is best at its own target.
    runner = ConstantRunner()
    agent = make_agent(runner, reward_dim=2, advantage=advantage, num_steps=16, minibatch_size=64)
    for _ in range(40):
        rollout = agent.collect(runner)
        a = rollout.env_actions[..., 0]
        agent.update(rollout, torch.stack([-(a - 1).abs(), -(a - 0.2).abs()], dim=-1), rho_hat)
    assert abs(agent.act(runner.obs[:1], deterministic=True)[0, 0] - optimum) < 0.15


def test_rollout_shapes_and_clipping():
    runner = TargetRunner(num_envs=3, horizon=4)
    agent = make_agent(runner, reward_dim=2, num_steps=6, init_log_std=1.0)
    rollout = agent.collect(runner)
    assert isinstance(rollout, Rollout)
    T, N = 6, 3
    assert rollout.obs.shape == (T, N, 1) and rollout.obs.dtype == torch.float32
    assert rollout.actions.shape == rollout.env_actions.shape == (T, N, 1)
    assert rollout.logprobs.shape == rollout.env_reward.shape == (T, N)
    assert rollout.values.shape == rollout.bootstrap_values.shape == (T, N, 2)
    assert rollout.next_value.shape == (N, 2)
    # The env received the clipped sample mapped onto Box(-2, 2); the rollout keeps the
    # unclipped sample for the log-probabilities.
    sent = torch.from_numpy(np.stack(runner.received))
    assert torch.equal(sent, rollout.env_actions)
    torch.testing.assert_close(rollout.env_actions, 2 * rollout.actions.clamp(-1, 1))
    assert (rollout.actions.abs() > 2).any()  # σ = e makes clipping certain at this size


def test_discrete_env_actions_are_one_hot():
    runner = BanditRunner(num_envs=2)
    rollout = make_agent(runner, num_steps=5).collect(runner)
    assert rollout.actions.shape == (5, 2) and rollout.actions.dtype == torch.int64
    assert torch.equal(rollout.env_actions.argmax(-1), rollout.actions)
    assert torch.equal(rollout.env_actions.sum(-1), torch.ones(5, 2))


def test_episode_start_and_bootstrap_bookkeeping():
    runner = TargetRunner(num_envs=2, horizon=3, mark_resets=True)
    runner.t[1] = 1  # env 1 is one step into its episode: truncates at steps 1, 4
    agent = make_agent(runner, reward_dim=2, num_steps=5)
    rollout = agent.collect(runner)
    expected_trunc = torch.tensor([[0, 0], [0, 1], [1, 0], [0, 0], [0, 1]], dtype=torch.bool)
    assert torch.equal(rollout.truncated, expected_trunc)
    assert not rollout.terminated.any()
    # The first row is an episode start (fresh runner for this agent), then after every done.
    expected_start = torch.tensor([[1, 1], [0, 0], [0, 1], [1, 0], [0, 0]], dtype=torch.bool)
    assert torch.equal(rollout.episode_start, expected_start)
    # Reset observations (marked ≥ 10) appear exactly at episode starts after the first row.
    assert torch.equal(rollout.obs[1:, :, 0] >= 10, expected_start[1:])
    # Bootstrap values: V(final_obs) on truncated steps, 0 elsewhere.
    assert torch.equal(rollout.bootstrap_values[~expected_trunc], torch.zeros(7, 2))
    assert (rollout.bootstrap_values[expected_trunc] != 0).all()
    # next_value is V(obs after the last step); the critic at those obs reproduces it.
    with torch.no_grad():
        v_last = agent.critic(agent._normalize(torch.from_numpy(runner.obs)))
    assert torch.allclose(rollout.next_value, v_last)
    # The next rollout continues from the runner's bookkeeping: env 1 truncated on the last step.
    again = agent.collect(runner, num_steps=1)
    assert again.episode_start.tolist() == [[False, True]]
    # Another runner in between (an evaluation) has its own; env 0 truncated at step 5 (its
    # third).
    assert agent.collect(TargetRunner(num_envs=2), num_steps=1).episode_start.all()
    assert agent.collect(runner, num_steps=1).episode_start.tolist() == [[True, False]]


def test_bootstrap_values_are_critic_of_final_obs():
    class Recorder(TargetRunner):
        def step(self, actions, phase="train"):
            result = super().step(actions, phase)
            self.finals.append(result.final_obs.copy())
            return result

    runner = Recorder(num_envs=2, horizon=2)
    runner.finals = []
    agent = make_agent(runner, num_steps=4)
    rollout = agent.collect(runner)
    finals = torch.from_numpy(np.stack(runner.finals))
    with torch.no_grad():
        expected = agent.critic(agent._normalize(finals[rollout.truncated]))
    assert torch.allclose(rollout.bootstrap_values[rollout.truncated], expected)


def test_logprobs_match_update_inputs():
    runner = TargetRunner(num_envs=2)
    agent = make_agent(runner, num_steps=8)
    rollout = agent.collect(runner)
    with torch.no_grad():
        obs = agent._normalize(rollout.obs.reshape(-1, 1))
        logprob, _ = agent.actor.log_prob_entropy(obs, rollout.actions.reshape(-1, 1))
    assert torch.allclose(logprob.reshape(8, 2), rollout.logprobs, atol=1e-5)


def test_clone_is_independent():
    runner = TargetRunner()
    agent = make_agent(runner)
    train(agent, runner, 1)
    before = params(agent)
    moments = [s["exp_avg"].clone() for s in agent.actor_optimizer.state.values()]
    twin = agent.clone()
    assert all(torch.equal(a, b) for a, b in zip(before, params(twin)))
    train(twin, runner, 2)
    assert all(torch.equal(a, b) for a, b in zip(before, params(agent)))
    assert all(
        torch.equal(a, s["exp_avg"]) for a, s in zip(moments, agent.actor_optimizer.state.values())
    )
    assert not all(torch.equal(a, b) for a, b in zip(before, params(twin)))


def test_clone_continues_rng_unless_reseeded():
    runner = TargetRunner()
    agent = make_agent(runner)
    same, other = agent.clone(), agent.clone(seed=123)
    obs = runner.obs
    a = agent.act(obs)
    assert np.array_equal(a, same.act(obs))
    assert not np.array_equal(a, other.act(obs))


def test_state_dict_round_trip_through_weights_only_load():
    runner = TargetRunner()
    agent = make_agent(runner)
    train(agent, runner, 2)
    buffer = io.BytesIO()
    torch.save(agent.state_dict(), buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)
    restored = make_agent(runner, seed=99)
    restored.load_state_dict(state)
    obs = runner.obs
    assert np.array_equal(agent.act(obs), restored.act(obs))
    assert np.array_equal(agent.act(obs, deterministic=True), restored.act(obs, deterministic=True))
    # Both continue identically: same rollout on identical runners, same update.
    r1, r2 = TargetRunner(seed=5), TargetRunner(seed=5)
    ro1, ro2 = agent.collect(r1), restored.collect(r2)
    assert torch.equal(ro1.actions, ro2.actions)
    s1 = agent.update(ro1, ro1.env_reward.unsqueeze(-1), identity)
    s2 = restored.update(ro2, ro2.env_reward.unsqueeze(-1), identity)
    assert s1 == s2
    assert all(torch.equal(a, b) for a, b in zip(params(agent), params(restored)))


def test_same_seed_is_bit_identical_and_other_seed_differs():
    def run(seed: int):
        runner = TargetRunner(seed=1)
        agent = make_agent(runner, reward_dim=2, seed=seed)
        rewards = []
        for _ in range(2):
            rollout = agent.collect(runner)
            r = torch.stack([rollout.env_reward, rollout.env_reward.square()], dim=-1)
            agent.update(rollout, r, lambda x: x[..., 0] - 0.5 * x[..., 1])
            rewards.append(rollout.actions)
        return torch.cat(rewards), params(agent)

    actions_a, params_a = run(3)
    actions_b, params_b = run(3)
    actions_c, _ = run(4)
    assert torch.equal(actions_a, actions_b)
    assert all(torch.equal(a, b) for a, b in zip(params_a, params_b))
    assert not torch.equal(actions_a, actions_c)


def test_construction_leaves_global_rng_alone():
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    make_agent(TargetRunner())
    assert torch.equal(torch.rand(3), expected)


def test_observation_normaliser_frozen_in_update_then_merged():
    runner = TargetRunner()
    # One epoch of one minibatch: the statistics are those of the unchanged policy.
    agent = make_agent(runner, update_epochs=1, minibatch_size=32 * 4)
    rollout = agent.collect(runner)
    assert agent.obs_normalizer.count == 0
    stats = agent.update(rollout, rollout.env_reward.unsqueeze(-1), identity)
    # The update normalises as collect did, so every ratio starts at 1.
    assert stats["approx_kl"] < 1e-10 and stats["clip_fraction"] == 0.0
    assert agent.obs_normalizer.count == 32 * 4
    flat = rollout.obs.reshape(-1, 1).double()
    assert np.allclose(agent.obs_normalizer.mean, flat.mean(0).numpy())
    assert np.allclose(agent.obs_normalizer.var, flat.var(0, unbiased=False).numpy())
    # The next rollout is collected, and its values computed, with the merged statistics.
    second = agent.collect(runner)
    with torch.no_grad():
        expected = agent.critic(agent._normalize(second.obs.reshape(-1, 1)))
    assert torch.allclose(second.values.reshape(-1, 1), expected)


def test_policy_gradient_update_moves_towards_weighted_actions():
    runner = BanditRunner(num_envs=4)
    agent = make_agent(runner)
    obs = torch.ones(64, 2)
    actions = torch.full((64,), 1, dtype=torch.int64)
    for _ in range(30):
        out = agent.policy_gradient_update(obs, actions, torch.ones(64))
    assert set(out) == {"policy_loss", "entropy"}
    assert agent.act(runner.obs, deterministic=True).tolist() == [1] * 4


def test_update_rejects_wrong_reward_shape():
    runner = TargetRunner()
    agent = make_agent(runner, reward_dim=2)
    rollout = agent.collect(runner, num_steps=3)
    with pytest.raises(ValueError, match=r"rewards must have shape \(3, 4, 2\)"):
        agent.update(rollout, torch.zeros(3, 4, 1), identity)


def test_rejects_unsupported_spaces():
    with pytest.raises(ValueError, match="1-D Box observation space"):
        PPOAgent(Discrete(3), Discrete(2), 1, PPOConfig(), 0)
    with pytest.raises(ValueError, match="Box or a Discrete action space"):
        PPOAgent(Box(-1, 1, (2,)), Box(-1, 1, (2, 2)), 1, PPOConfig(), 0)


def test_config_forbids_unknown_fields():
    with pytest.raises(Exception, match="extra"):
        PPOConfig(learning_rte=1e-3)


def test_docstring_example():
    import doctest
    import importlib

    import metricwrap.agents.ppo

    for name in ("agent", "bounds", "config", "storage", "update"):
        module = importlib.import_module(f"metricwrap.agents.ppo.{name}")
        result = doctest.testmod(module)
        assert result.failed == 0, name
    for module in (metricwrap.agents.ppo.agent, metricwrap.agents.schedule):
        assert doctest.testmod(module).attempted > 0


@pytest.mark.parametrize("bias", [-0.5, 5.0])
def test_j_hat_is_the_critic_s_where_rho_is_defined_else_the_lambda_returns(bias):
    """ρ̂ = log: an untrained critic's Ĵ ≤ 0 is outside its domain, and the mean λ-return at
    the episode starts (5 steps of reward 1, bootstrapped at −0.5) stands in; where the
    critic's Ĵ is inside (bias +5) it is used."""
    from metricwrap.agents.advantage import gae
    from metricwrap.reward.chain_rule import critic_j_hat

    runner = TargetRunner(num_envs=4, horizon=5, mark_resets=True)
    agent = make_agent(runner)
    with torch.no_grad():
        agent.critic[-1].weight.zero_()
        agent.critic[-1].bias.fill_(bias)
    rollout = agent.collect(runner)
    rewards = torch.ones(rollout.num_steps, rollout.num_envs, 1)
    cfg = agent.config
    _, returns = gae(rewards, rollout.values, rollout.bootstrap_values, rollout.next_value,
                     rollout.terminated, rollout.truncated, cfg.gamma, cfg.gae_lambda)  # fmt: skip
    expected = critic_j_hat(rollout.values if bias > 0 else returns, rollout.episode_start)
    stats = agent.update(rollout, rewards, lambda y: torch.log(y).sum(-1))
    assert stats["rho_hat_of_j_hat"] == pytest.approx(float(torch.log(expected)), abs=1e-6)
    critic = float(critic_j_hat(rollout.values, rollout.episode_start))
    assert critic == pytest.approx(bias, abs=1e-6) and float(expected) > 0


def test_target_kl_stops_the_epochs_at_the_first_minibatch_past_one_and_a_half_times_it():
    """Every minibatch step is taken while the k3 KL measured before it is ≤ 1.5 × target_kl,
    and the update stops at the first one above it: replayed from the generator's state."""
    runner = TargetRunner(num_envs=4, horizon=8)
    target = 1e-3
    agent = make_agent(runner, learning_rate=3e-2, update_epochs=8, target_kl=target)
    free = make_agent(runner, learning_rate=3e-2, update_epochs=8)
    rollout = agent.collect(runner)
    rewards = rollout.env_reward.unsqueeze(-1)
    generator = torch.Generator()
    generator.set_state(agent.generator.get_state())
    B, size = rollout.num_steps * rollout.num_envs, agent.config.minibatch_size
    obs = agent._normalize(rollout.obs.reshape(B, 1))  # as the update sees it (frozen)
    out = agent.update(rollout, rewards, identity)
    assert "update_fraction" not in free.update(rollout, rewards, identity)

    per_epoch = -(-B // size)
    taken = round(out["update_fraction"] * 8 * per_epoch)
    assert 1 <= taken < 8 * per_epoch
    assert out["approx_kl"] <= 1.5 * target  # the mean of the KLs measured before each step
    orders = [torch.randperm(B, generator=generator) for _ in range(taken // per_epoch + 1)]
    start = (taken % per_epoch) * size
    idx = orders[taken // per_epoch][start : start + size]  # the minibatch it stopped at
    with torch.no_grad():
        logprob, _ = agent.actor.log_prob_entropy(obs[idx], rollout.actions.reshape(B, 1)[idx])
        log_ratio = logprob - rollout.logprobs.reshape(B)[idx]
        kl = float(((log_ratio.exp() - 1) - log_ratio).mean())
    assert kl > 1.5 * target


def test_the_scheduled_sigma_follows_its_line_and_each_rollout_is_drawn_at_the_sigma_logged():
    """log σ_k = log σ_0 + min(1, k/K)(log σ_K − log σ_0) after k trained transitions; the
    update itself keeps the rollout's σ (its ratios start at 1), the next rollout uses the new
    one, and a checkpoint carries the clock."""
    runner = TargetRunner(num_envs=4, horizon=8)
    anneal = {"end": -2.0, "steps": 300}
    agent = make_agent(runner, init_log_std=-1.0, log_std_anneal=anneal)
    assert not agent.actor.log_std.requires_grad  # scheduled, not learned
    B = 32 * 4
    for k in range(1, 5):
        rollout = agent.collect(runner)
        # the rollout's log-probs are those of the σ in force while it was drawn
        with torch.no_grad():
            before = agent.actor.log_std.clone()
            lp, _ = agent.actor.log_prob_entropy(
                agent._normalize(rollout.obs.reshape(B, 1)), rollout.actions.reshape(B, 1)
            )
        assert torch.allclose(lp, rollout.logprobs.reshape(B), atol=1e-5)
        agent.update(rollout, rollout.env_reward.unsqueeze(-1), identity)
        expected = -1.0 + min(1.0, k * B / 300) * (-2.0 - -1.0)
        assert agent.trained_steps == k * B
        assert agent.actor.log_std.tolist() == pytest.approx([expected], abs=1e-7)
        assert before.item() == pytest.approx(-1.0 + min(1.0, (k - 1) * B / 300) * -1.0, abs=1e-7)
    assert agent.actor.log_std.item() == pytest.approx(-2.0)  # held past K

    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    restored = make_agent(runner, init_log_std=-1.0, log_std_anneal=anneal)
    restored.load_state_dict(torch.load(buf, weights_only=True))
    assert restored.trained_steps == 4 * B
    assert restored.actor.log_std.item() == pytest.approx(-2.0)
    assert restored.clone().trained_steps == 4 * B

    learned = make_agent(runner, init_log_std=-1.0)  # null: σ learned as before
    assert learned.actor.log_std.requires_grad
    train(learned, runner, 2)
    assert learned.actor.log_std.item() != pytest.approx(-1.0)


@pytest.mark.parametrize("scale", [1.0, 0.25])
def test_annealed_learning_rates_follow_their_line_to_the_floor_and_survive_a_checkpoint(scale):
    """lr_k = lr · (1 − min(1, k/K)(1 − f)) for every group after k trained transitions (the
    actor.state_lr_scale group keeps its ratio); the update that trains the k-th batch used
    lr_{k−B}."""
    runner = TargetRunner(num_envs=4, horizon=8)
    B, K, f = 32 * 4, 300, 0.2
    kwargs = dict(
        learning_rate=1e-3,
        critic_learning_rate=2e-3,
        lr_anneal={"end": f, "steps": K},
        actor={"state_lr_scale": scale},
    )
    agent = make_agent(runner, **kwargs)
    actor_lrs = [1e-3, scale * 1e-3][: len(agent.actor_optimizer.param_groups)]
    for k in range(1, 5):
        before = [g["lr"] for g in agent.actor_optimizer.param_groups]
        assert before == pytest.approx(
            [lr * (1 - min(1, (k - 1) * B / K) * (1 - f)) for lr in actor_lrs]
        )
        train(agent, runner, 1)
        factor = 1 - min(1.0, k * B / K) * (1 - f)
        assert [g["lr"] for g in agent.actor_optimizer.param_groups] == pytest.approx(
            [lr * factor for lr in actor_lrs], rel=1e-12
        )
        assert agent.critic_optimizer.param_groups[0]["lr"] == pytest.approx(2e-3 * factor)
    assert agent.critic_optimizer.param_groups[0]["lr"] == pytest.approx(2e-3 * f)  # held past K

    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    restored = make_agent(runner, **kwargs)
    restored.load_state_dict(torch.load(buf, weights_only=True))
    assert restored.critic_optimizer.param_groups[0]["lr"] == pytest.approx(2e-3 * f)
    assert restored.actor_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * f)

    constant = make_agent(runner, learning_rate=1e-3)  # null: the rates stay as given
    train(constant, runner, 2)
    assert constant.actor_optimizer.param_groups[0]["lr"] == 1e-3
    with pytest.raises(ValueError, match="lr_anneal.end.*between 0 and 1"):
        PPOConfig(lr_anneal={"end": 1.5, "steps": 10})


def test_a_sigma_schedule_without_a_gaussian_is_refused_naming_the_field():
    anneal = {"end": -2.0, "steps": 100}
    with pytest.raises(ValueError, match="agent.params.log_std_anneal"):
        make_agent(BanditRunner(), log_std_anneal=anneal)
    box = TargetRunner()
    box.single_action_space = Box(0.0, 1.0, (1,), np.float32)
    with pytest.raises(ValueError, match="beta policy"):
        make_agent(box, distribution="beta", log_std_anneal=anneal)


@pytest.mark.parametrize("bootstrap", [True, False])
def test_a_timeout_ends_the_returns_where_bootstrap_timeouts_is_false(bootstrap):
    """A critic that outputs 5 everywhere, rewards 1, episodes truncated every 5 steps, γ = 0.9,
    λ = 1: the return at an episode's start is Σ_{k<5} 0.9^k (+ 0.9^5 · 5 when the timeout is
    bootstrapped). `j_hat: returns` takes Ĵ as the mean of those, so ρ̂ = identity logs it."""
    runner = TargetRunner(num_envs=2, horizon=5)
    agent = make_agent(
        runner, num_steps=10, gamma=0.9, gae_lambda=1.0, bootstrap_timeouts=bootstrap,
        j_hat="returns",
    )  # fmt: skip
    with torch.no_grad():
        agent.critic[-1].weight.zero_()
        agent.critic[-1].bias.fill_(5.0)
    rollout = agent.collect(runner)
    assert int(rollout.truncated.sum()) == 4 and int(rollout.episode_start.sum()) == 4
    rewards = torch.ones(10, 2, 1)
    stats = agent.update(rollout, rewards, identity)
    start = sum(0.9**k for k in range(5)) + (0.9**5 * 5.0 if bootstrap else 0.0)
    assert stats["rho_hat_of_j_hat"] == pytest.approx(start, abs=1e-5)


@pytest.mark.parametrize(
    "distribution, rescale, bias",
    [
        ("gaussian", False, 0.1),  # clipped: μ is the action
        ("gaussian", True, 2 * (0.1 - 0.001) / 0.999 - 1),  # rescaled from [-1, 1]
        ("squashed", True, float(np.arctanh(2 * (0.1 - 0.001) / 0.999 - 1))),
    ],
)
def test_init_action_is_the_first_policy_s_deterministic_action(distribution, rescale, bias):
    runner = TargetRunner()
    runner.single_action_space = Box(0.001, 1.0, (3,), np.float32)
    agent = make_agent(
        runner, distribution=distribution, rescale_actions=rescale, actor={"init_action": 0.1}
    )
    assert agent.actor.net[-1].bias.tolist() == pytest.approx([bias] * 3, abs=1e-6)
    # the output layer's weights are small (gain 0.01): the action is 0.1 up to them
    acts = agent.act(np.zeros((5, 1), np.float32), deterministic=True)
    assert np.allclose(acts, 0.1, atol=1e-5)
    per_dim = make_agent(runner, distribution=distribution, actor={"init_action": [0.1, 0.5, 1]})
    zero = per_dim.act(np.zeros((1, 1), np.float32), deterministic=True)[0]
    assert zero.tolist() == pytest.approx([0.1, 0.5, 1.0], abs=2e-3)  # atanh clipped near 1
    with pytest.raises(ValueError, match="outside the action bounds"):
        make_agent(runner, distribution=distribution, actor={"init_action": 2.0})
    with pytest.raises(ValueError, match="2 values for 3 action dimensions"):
        make_agent(runner, distribution=distribution, actor={"init_action": [0.1, 0.2]})
    with pytest.raises(ValueError, match="agent.params.actor.init_action"):
        make_agent(BanditRunner(), actor={"init_action": 0.0})


@pytest.mark.parametrize("scale", [0.0, 0.25])
def test_state_lr_scale_slows_only_the_weights_that_read_the_observation(scale):
    # The same seed and batch give the same gradients, so each step is Adam's at scale 1
    # times the scale for the weights that read the observation, and equal to it for the
    # state-independent parameters (the output layer's bias, log σ).
    runner = TargetRunner()
    obs = torch.randn(32, 1, generator=torch.Generator().manual_seed(0))
    steps = {}
    for s in (scale, 1.0):
        agent = make_agent(runner, learning_rate=1e-3, actor={"state_lr_scale": s})
        before = {name: p.detach().clone() for name, p in agent.actor.named_parameters()}
        agent.policy_gradient_update(obs, torch.full((32, 1), 0.5), torch.ones(32))
        steps[s] = {n: p.detach() - before[n] for n, p in agent.actor.named_parameters()}
        # one group where the scale is 1
        assert len(agent.actor_optimizer.param_groups) == (1 if s == 1.0 else 2)
    free = {f"net.{len(agent.actor.net) - 1}.bias", "log_std"}
    assert free <= set(steps[1.0])
    for name, full in steps[1.0].items():
        assert full.abs().max() > 0, name  # every parameter moves at scale 1
        factor = 1.0 if name in free else scale
        # the tolerance: float32 ulps of the parameters, which the steps are differences of
        assert torch.allclose(steps[scale][name], factor * full, rtol=1e-3, atol=2e-7), name
    with pytest.raises(ValueError, match="state_lr_scale"):
        PPOConfig(actor={"state_lr_scale": 1.5})
