"""Bounded-action policies: exact log-probabilities against torch.distributions (including the
bounds mapping's Jacobian), samples inside the bounds, the numpy snapshot matching torch."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from torch.distributions import (
    AffineTransform,
    Beta,
    Independent,
    Normal,
    TanhTransform,
    TransformedDistribution,
)

from metricwrap.agents import PPOAgent, PPOConfig
from metricwrap.agents.networks import Actor, beta_concentrations
from metricwrap.agents.ppo import resolve_distribution

LOW = np.array([0.001, -3.0, 2.0], np.float32)
HIGH = np.array([1.0, 5.0, 2.5], np.float32)


def make_actor(distribution: str, init_log_std: float = -0.3) -> Actor:
    actor = Actor(4, 3, False, [8], "tanh", init_log_std, torch.Generator().manual_seed(1),
                  distribution=distribution, low=LOW, high=HIGH)  # fmt: skip
    with torch.no_grad():  # a mean far from 0 and unequal σ, so the test is not a symmetric case
        actor.net[-1].weight.mul_(100.0)
        actor.net[-1].bias.copy_(torch.linspace(-1.0, 1.0, actor.net[-1].bias.numel()))
        if actor.log_std is not None:
            actor.log_std.copy_(torch.tensor([-0.5, 0.0, 0.4]))
    return actor


def obs_batch() -> torch.Tensor:
    return torch.randn(6, 4, generator=torch.Generator().manual_seed(2))


def test_squashed_log_prob_is_the_transformed_normal_of_the_env_action():
    actor, obs = make_actor("squashed").double(), obs_batch().double()
    u = torch.randn(6, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64) * 2
    mean = actor.net(obs).detach()
    base = Normal(mean, actor.log_std.detach().double().exp())
    low, high = torch.tensor(LOW, dtype=torch.float64), torch.tensor(HIGH, dtype=torch.float64)
    # a = low + (tanh u + 1)·(high − low)/2, i.e. tanh then the affine map onto the bounds
    affine = AffineTransform(loc=(low + high) / 2, scale=(high - low) / 2)
    reference = Independent(TransformedDistribution(base, [TanhTransform(), affine]), 1)
    a = low + (torch.tanh(u) + 1) * (high - low) / 2
    with torch.no_grad():
        ours, entropy = actor.log_prob_entropy(obs, u)
    torch.testing.assert_close(ours, reference.log_prob(a), rtol=1e-9, atol=1e-9)
    # the entropy is the base Gaussian's (documented): Σ log σ + ½ + ½ log 2π
    expected = (actor.log_std.detach().double() + 0.5 + 0.5 * math.log(2 * math.pi)).sum()
    torch.testing.assert_close(entropy, expected)


def test_squashed_log_det_is_stable_far_in_the_tails():
    actor = make_actor("squashed")
    obs = torch.zeros(1, 4)
    u = torch.tensor([[30.0, -30.0, 0.0]])
    log_prob, _ = actor.log_prob_entropy(obs, u)
    assert torch.isfinite(log_prob).all()  # tanh(30) == 1 in float32; 1 − tanh² underflows


def test_beta_log_prob_and_entropy_are_the_affine_beta_of_the_env_action():
    actor, obs = make_actor("beta"), obs_batch()
    x = torch.rand(6, 3, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    actor = actor.double()
    alpha, beta = beta_concentrations(actor.net(obs.double()))
    assert (alpha >= 1).all() and (beta >= 1).all()
    low, high = torch.tensor(LOW, dtype=torch.float64), torch.tensor(HIGH, dtype=torch.float64)
    mapped = TransformedDistribution(Beta(alpha, beta), [AffineTransform(low, high - low)])
    reference = Independent(mapped, 1)
    with torch.no_grad():
        ours, entropy = actor.log_prob_entropy(obs.double(), x)
    torch.testing.assert_close(ours, reference.log_prob(low + x * (high - low)))
    # entropy of an affine image: H[Beta] + Σ log(high − low)
    expected = Beta(alpha, beta).entropy().sum(-1) + torch.log(high - low).sum()
    torch.testing.assert_close(entropy, expected.detach())


@pytest.mark.parametrize("distribution", ["gaussian", "squashed", "beta"])
def test_numpy_snapshot_mode_matches_torch(distribution):
    actor, obs = make_actor(distribution), obs_batch()
    mode = actor.snapshot().mode(obs.numpy())
    out = actor.net(obs).detach()
    if distribution == "beta":
        alpha, beta = beta_concentrations(out)
        out = alpha / (alpha + beta)
    np.testing.assert_allclose(mode, out.numpy(), rtol=1e-5, atol=1e-6)


def test_beta_samples_follow_the_distribution():
    actor = make_actor("beta")
    obs = np.repeat(obs_batch().numpy()[:1], 20000, axis=0)
    x = actor.snapshot().sample(obs, np.random.default_rng(0))
    alpha, beta = (c[0].detach().numpy() for c in beta_concentrations(actor.net(obs_batch()[:1])))
    assert x.dtype == np.float32 and x.min() > 0 and x.max() < 1
    # mean α/(α+β), s.e. of the mean under 0.005 at 20,000 draws
    np.testing.assert_allclose(x.mean(0), alpha / (alpha + beta), atol=0.01)


@pytest.mark.parametrize("distribution", ["squashed", "beta"])
def test_agent_actions_land_inside_the_bounds_and_logprobs_are_of_them(distribution):
    space = Box(LOW, HIGH, dtype=np.float32)
    config = PPOConfig(hidden_sizes=[8], distribution=distribution, init_log_std=1.5)
    agent = PPOAgent(Box(-1, 1, (4,)), space, 1, config, seed=0)
    assert agent.actor.distribution == distribution
    obs = np.random.default_rng(0).uniform(-1, 1, (500, 4)).astype(np.float32)
    a = agent.act(obs)
    assert a.shape == (500, 3) and (a >= LOW).all() and (a <= HIGH).all()
    spread = a.max(0) - a.min(0)
    assert (spread > 0.5 * (HIGH - LOW)).all()  # wide: σ = e^1.5, α, β near 1.7
    again = PPOAgent(Box(-1, 1, (4,)), space, 1, config, seed=0).act(obs)
    np.testing.assert_array_equal(a, again)  # deterministic given the seed
    mid = agent.act(np.zeros((1, 4), np.float32), deterministic=True)
    np.testing.assert_allclose(mid, [(LOW + HIGH) / 2], rtol=1e-2)  # mean output ≈ 0 → centre


def test_auto_picks_gaussian_for_infinite_and_symmetric_bounds():
    inf = np.full(2, np.inf)
    assert resolve_distribution("auto", -inf, inf) == "gaussian"
    assert resolve_distribution("auto", -np.ones(2), np.ones(2)) == "gaussian"
    agent = PPOAgent(Box(-1, 1, (1,)), Box(-1, 1, (2,)), 1, PPOConfig(hidden_sizes=[4]), 0)
    assert agent.distribution == "gaussian"


def test_bounded_distribution_on_an_unbounded_box_is_refused():
    with pytest.raises(ValueError, match="distribution: 'beta' needs finite action bounds"):
        PPOAgent(Box(-1, 1, (1,)), Box(-np.inf, np.inf, (2,)), 1,
                 PPOConfig(hidden_sizes=[4], distribution="beta"), 0)  # fmt: skip


@pytest.mark.parametrize("distribution", ["squashed", "beta"])
def test_ppo_learns_the_target_and_repeats_bit_for_bit(distribution):
    from tests.agents.test_ppo import TargetRunner, make_agent, train

    def run(iterations):
        runner = TargetRunner(num_envs=8, horizon=16)
        agent = make_agent(runner, num_steps=64, minibatch_size=64, distribution=distribution)
        return train(agent, runner, iterations)

    means = run(20)
    # spread over [-2, 2] the first policies score about −0.9 (beta) and −1.1 (squashed) on a
    # target in [-1, 1]; tracking it scores 0. (The Beta learns slower: its concentration grows
    # from α = β ≈ 1.7.)
    assert np.mean(means[:2]) < -0.8
    assert np.mean(means[-3:]) > np.mean(means[:2]) + 0.2
    assert run(3) == means[:3]


@pytest.mark.parametrize("distribution", ["gaussian", "squashed", "beta"])
def test_a_shared_actor_runs_one_network_on_each_dimension_s_block(distribution):
    """shared: dimension i's distribution is the network of observation block i — its
    log-probability is that of the unshared formula with per-block outputs, permuting the
    blocks permutes the actions, and the numpy snapshot matches torch."""
    low, high = np.full(3, 0.001, np.float32), np.ones(3, np.float32)
    actor = Actor(12, 3, False, [8], "tanh", -0.7, torch.Generator().manual_seed(1),
                  distribution=distribution, low=low, high=high, shared=True)  # fmt: skip
    actor = actor.double()
    assert actor.net[0].in_features == 4  # one block of 12 / 3
    with torch.no_grad():
        actor.net[-1].weight.mul_(100.0)  # outputs that differ clearly between blocks
        if actor.log_std is not None:
            actor.log_std.copy_(torch.tensor([-0.5, 0.0, 0.4]))
    obs = torch.randn(5, 12, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    per_block = torch.stack([actor.net(obs[:, 4 * i : 4 * i + 4]) for i in range(3)], 1)
    with torch.no_grad():
        if distribution == "beta":
            x = torch.rand(5, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
            alpha, beta = (1 + torch.nn.functional.softplus(per_block[..., j]) for j in (0, 1))
            reference = Independent(Beta(alpha, beta), 1).log_prob(x) - math.log(0.999) * 3
            ours, _ = actor.log_prob_entropy(obs, x)
        else:
            u = torch.randn(5, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
            mean = per_block[..., 0]
            reference = Normal(mean, actor.log_std.exp()).log_prob(u).sum(-1)
            if distribution == "squashed":
                reference = reference - (torch.log1p(-(torch.tanh(u) ** 2))).sum(-1)
                reference = reference - 3 * math.log(0.999 / 2)
            ours, _ = actor.log_prob_entropy(obs, u)
    torch.testing.assert_close(ours, reference, rtol=1e-9, atol=1e-9)

    snapshot = actor.float().snapshot()
    x = obs.float().numpy()
    swapped = x.reshape(5, 3, 4)[:, [2, 0, 1]].reshape(5, 12)  # blocks 2, 0, 1
    mode, mode_swapped = snapshot.mode(x), snapshot.mode(swapped)
    np.testing.assert_allclose(mode_swapped, mode[:, [2, 0, 1]], rtol=1e-5, atol=1e-6)
    if distribution != "beta":
        np.testing.assert_allclose(
            mode, per_block[..., 0].detach().float().numpy(), rtol=1e-5, atol=1e-6
        )


def test_a_shared_actor_needs_equal_blocks_and_one_initial_action():
    shared = {"shared": True}
    with pytest.raises(ValueError, match="actor.shared.*10 observations for 3 action"):
        PPOAgent(Box(-1, 1, (10,)), Box(-1, 1, (3,)), 1, PPOConfig(actor=shared), seed=0)
    from gymnasium.spaces import Discrete

    with pytest.raises(ValueError, match="actor.shared.*Discrete"):
        PPOAgent(Box(-1, 1, (4,)), Discrete(2), 1, PPOConfig(actor=shared), seed=0)
    box = Box(0.001, 1.0, (3,), np.float32)
    config = PPOConfig(actor={**shared, "init_action": [0.1, 0.2, 0.1]}, rescale_actions=False)
    with pytest.raises(ValueError, match="init_action.*give one number"):
        PPOAgent(Box(-1, 1, (6,)), box, 1, config, seed=0)
    config = PPOConfig(actor={**shared, "init_action": 0.1}, rescale_actions=False)
    agent = PPOAgent(Box(-1, 1, (6,)), box, 1, config, 0)
    assert agent.actor.net[-1].bias.tolist() == pytest.approx([0.1])
    acts = agent.act(np.zeros((2, 6), np.float32), deterministic=True)
    np.testing.assert_allclose(acts, 0.1, atol=1e-6)
