"""Reward learning: exact loss from a known reward net, the sign of diversity, optimistic
sampling's selection, the target network's soft update."""

import numpy as np
import pytest
import torch

from metricwrap.data.replay import TrajectoryBuffer, choose_sets
from metricwrap.data.trajectory import Trajectory
from metricwrap.metrics import Metric
from metricwrap.reward import RewardLearner, diversity, optimistic_sets, soft_update
from metricwrap.spec import MetricSpec, RewardSpec


def traj(obs_rows, nu):
    obs = np.asarray(obs_rows, np.float32).reshape(-1, 1)
    fields = {
        "obs": obs,
        "action": np.zeros((len(obs), 1), np.float32),
        "reward": np.zeros(len(obs)),
    }
    return Trajectory(fields, np.zeros(1, np.float32), nu=np.asarray(nu, float))


def sum_metric(set_size):
    return Metric(
        MetricSpec(
            components={"a": "sum(reward)", "b": "sum(reward)"},
            aggregator="a + 2 * b",
            set_size=set_size,
        )
    )


def test_optimistic_sampling_keeps_the_best_sets():
    metric = sum_metric(set_size=2)
    buf = TrajectoryBuffer(10)
    for k in range(6):
        buf.add(traj([0.0], [k, 0.0]))  # score of a set = mean of its k's
    rng = np.random.default_rng(0)
    kept, scores, all_scores = optimistic_sets(buf, metric, rng, keep=3, extra=7)
    assert kept.shape == (3, 2) and all_scores.shape == (10,)
    np.testing.assert_allclose(np.sort(scores)[::-1], np.sort(all_scores)[::-1][:3])
    np.testing.assert_allclose(scores, buf.nus[kept][:, :, 0].mean(1))  # true ρ(mean ν)
    assert scores.min() >= np.median(all_scores)


def linear_learner(gamma: float, bias: float) -> RewardLearner:
    """r_ψ(s, a) = s + bias: a linear net (no hidden layer) on a one-dimensional s and a, for
    ν = sum(reward), sets of 2."""
    metric = Metric(MetricSpec(components={"ret": "sum(reward)"}, aggregator="ret", set_size=2))
    spec = RewardSpec(dim=1, hidden_sizes=[], updates=1, use_target=False)
    learner = RewardLearner(1, 1, metric, spec, gamma=gamma)
    with torch.no_grad():
        lin = learner.net.body[0]
        lin.weight.copy_(torch.tensor([[1.0, 0.0]]))
        lin.bias.fill_(bias)
    return learner


def test_learned_returns_and_loss_from_a_known_reward_net():
    # r_ψ(s, a) = s exactly (linear net, no hidden layer, no input scaling); γ = 0.5
    learner = linear_learner(gamma=0.5, bias=0.0)
    buf = TrajectoryBuffer(4)
    buf.add(traj([1.0, 2.0], [3.0]))  # R = 1 + 0.5·2 = 2
    buf.add(traj([4.0], [5.0]))  # R = 4
    batch = buf.gather(np.array([[0, 1]]), gamma=0.5)
    np.testing.assert_allclose(learner.learned_returns(batch).detach().numpy(), [[2.0], [4.0]])
    # ρ̂ starts as μ + σ·mean(y): with μ = 0, σ = 1, the set's prediction is mean R = 3, the
    # true score mean ν = 4, so the fit term is (4 − 3)² = 1
    returns = learner.learned_returns(batch)
    pred = learner.rho_hat(returns[batch.sets].mean(1))
    assert pred.item() == pytest.approx(3.0)
    assert ((torch.tensor(4.0) - pred) ** 2).item() == pytest.approx(1.0)


def test_fit_reduces_the_loss_on_a_learnable_metric():
    metric = Metric(MetricSpec(components={"ret": "sum(reward)"}, aggregator="ret", set_size=2))
    spec = RewardSpec(dim=2, hidden_sizes=[16], updates=200, learning_rate=0.01)
    learner = RewardLearner(1, 1, metric, spec, gamma=1.0, seed=0)
    buf = TrajectoryBuffer(32)
    rng = np.random.default_rng(0)
    for _ in range(32):
        s = rng.uniform(-1, 1, size=5)
        buf.add(traj(s, [float((s**2).sum())]))  # ν = Σ s², learnable from (s, a)
    first = learner.fit(buf, np.random.default_rng(1), batch_sets=8, extra_sets=0)
    later = learner.fit(buf, np.random.default_rng(2), batch_sets=8, extra_sets=0)
    assert later.fit < 0.2 * first.fit


def test_diversity_distances_by_hand():
    r = torch.tensor([[0.0, 1.0], [2.0, 0.0]])
    # l2: mean (R0 − R1)² = (1 + 4)/2 = 2.5 over mean R0² + mean R1² = 2 + 0.5
    assert diversity(r, "l2").item() == pytest.approx(2.5 / 2.5)
    # W1 of sorted (0, 2) vs (0, 1) = 0.5, over mean |R0| + mean |R1| = 1 + 0.5
    assert diversity(r, "wasserstein").item() == pytest.approx(0.5 / 1.5)
    z = r / r.std(0, correction=0)  # (0, 2)/1 and (1, 0)/0.5
    p0, p1 = torch.softmax(z[:, 0], 0), torch.softmax(z[:, 1], 0)
    kl = (p0 * (p0 / p1).log()).sum() + (p1 * (p1 / p0).log()).sum()
    assert diversity(r, "kl").item() == pytest.approx(kl.item(), rel=1e-5)
    m = (p0 + p1) / 2
    js = 0.5 * (p0 * (p0 / m).log()).sum() + 0.5 * (p1 * (p1 / m).log()).sum()
    assert diversity(r, "js").item() == pytest.approx(js.item(), rel=1e-5)
    assert diversity(r[:, :1], "l2").item() == 0.0
    # scale-free: maximising it cannot blow the returns up
    assert diversity(1000 * r, "l2").item() == pytest.approx(diversity(r, "l2").item())


@pytest.mark.parametrize("distance", ["l2", "wasserstein", "kl", "js"])
def test_diversity_term_pushes_components_apart(distance):
    # the loss is fit − λ·div: a descent step on it must *increase* the diversity
    metric = sum_metric(set_size=2)
    spec = RewardSpec(
        dim=2,
        hidden_sizes=[8],
        updates=20,
        learning_rate=0.01,
        diversity={"weight": 1000.0, "distance": distance},
    )
    learner = RewardLearner(1, 1, metric, spec, gamma=1.0, seed=3)
    buf = TrajectoryBuffer(8)
    rng = np.random.default_rng(0)
    for _ in range(8):
        buf.add(traj(rng.uniform(-1, 1, 4), rng.uniform(0, 1, 2)))
    batch = buf.gather(np.arange(8).reshape(4, 2), 1.0)
    before = diversity(learner.learned_returns(batch), distance).item()
    learner.fit(buf, np.random.default_rng(1), batch_sets=4, extra_sets=0)
    after = diversity(learner.learned_returns(batch), distance).item()
    assert after > before


def test_diversity_is_zero_for_one_learned_component():
    # a distance between learned components: with one there is nothing to push apart
    one = torch.randn(16, 1, requires_grad=True)
    for distance in ("l2", "wasserstein", "kl", "js"):
        assert float(diversity(one, distance)) == 0.0
    two = torch.tensor([[0.0, 1.0], [1.0, 3.0]])
    assert float(diversity(two, "l2")) == pytest.approx(((1 + 4) / 2) / (0.5 + 5))


def test_soft_update_moves_target_by_tau():
    a, b = torch.nn.Linear(1, 1), torch.nn.Linear(1, 1)
    with torch.no_grad():
        a.weight.fill_(1.0), b.weight.fill_(0.0)
    soft_update(b, a, tau=0.25)
    assert b.weight.item() == pytest.approx(0.25)


def test_agent_rewards_mix_online_and_target():
    metric = Metric(MetricSpec(components={"ret": "sum(reward)"}, aggregator="ret"))
    learner = RewardLearner(1, 1, metric, RewardSpec(dim=1, hidden_sizes=[], target_mix=0.25), 0.9)
    with torch.no_grad():
        learner.net.body[0].weight.copy_(torch.tensor([[2.0, 0.0]]))
        learner.target.body[0].weight.copy_(torch.tensor([[1.0, 0.0]]))
        learner.net.body[0].bias.zero_(), learner.target.body[0].bias.zero_()
    r = learner.rewards(torch.tensor([[[1.0]]]), torch.zeros(1, 1, 1))
    assert r.item() == pytest.approx(0.25 * 2 + 0.75 * 1)


def test_rescaling_the_polynomial_keeps_its_function():
    from metricwrap.reward.aggregator import PolynomialRhoHat, set_scale

    p = PolynomialRhoHat(dim=2, degree=2)
    with torch.no_grad():
        p.coef.copy_(torch.arange(1.0, 6.0))
        p.bias.fill_(0.5)
    y = torch.randn(7, 2)
    before = p(y)
    set_scale(p, mu=3.0, sigma=4.0)
    torch.testing.assert_close(p(y), before)


@pytest.mark.parametrize(
    "n, k, count",
    [(64, 5, 42), (64, 10, 256), (5, 5, 3), (7, 1, 9), (2, 2, 100), (200, 64, 4), (10_001, 300, 2)],
)
def test_choose_sets_draws_what_choice_draws_one_set_at_a_time(n, k, count):
    """The sets of every fit: the same picks and the same generator state after, bit for bit
    (Floyd's algorithm and its shuffle from one vectorised draw; numpy's tail shuffle, the
    last case, one call at a time)."""
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        if seed % 2:  # a generator part-way through its stream (a cached 32-bit half)
            a.integers(0, 5), b.integers(0, 5)
        expected = np.stack([a.choice(n, k, replace=False) for _ in range(count)])
        np.testing.assert_array_equal(choose_sets(b, n, k, count), expected)
        assert a.bit_generator.state == b.bit_generator.state
        assert a.integers(0, 2**40) == b.integers(0, 2**40)


def test_an_exact_loss_fit_values_every_row_and_takes_an_unbiased_gradient_from_a_sample():
    """r_ψ(s, a) = w·s + c on 40-step trajectories whose s pays at one step of each block of
    5, 8 sampled rows each: the returns the loss takes equal every row's bit for bit, and the
    mean over draws of the gradient of L = Σ_u (R_u − y_u)² is the exact one (the sample
    alone is biased: its E[L] adds Var R̂, whose gradient pulls w towards a flat reward)."""
    from metricwrap.data.replay import SampledRows

    learner = linear_learner(gamma=1.0, bias=0.5)
    buf = TrajectoryBuffer(4)
    steps = (np.arange(40) % 5 == 4) * 1.0  # one step of each block pays
    for k in range(4):
        buf.add(traj(steps * (k + 1), [float(k)]))
    sets = np.array([[0, 1], [2, 3]])
    y = torch.tensor([[10.0], [-5.0], [30.0], [0.0]])

    def gradient(batch) -> np.ndarray:
        learner.net.zero_grad()
        _, returns = learner.fit_returns(batch)
        ((returns - y) ** 2).sum().backward()
        return learner.net.body[0].weight.grad[0, 0].item()

    every = buf.gather(sets, 1.0)
    exact_returns = learner.learned_returns(every)
    exact = gradient(every)  # 2 Σ_u (R_u − y_u) Σ_t s_t, by hand below
    r = (steps[None] * np.arange(1, 5)[:, None] + 0.5).sum(1)
    by_hand = 2 * ((r - y[:, 0].numpy()) * steps.sum() * np.arange(1, 5)).sum()
    assert exact == pytest.approx(by_hand, rel=1e-5)
    unbiased = SampledRows(buf, 8, np.random.default_rng(0), exact_loss=True)
    biased = SampledRows(buf, 8, np.random.default_rng(0))
    batch = unbiased.gather(sets, 1.0)
    assert batch.sampled is not None and len(batch.sampled.obs) == 32
    assert torch.equal(learner.fit_returns(batch)[1], exact_returns)  # the loss's value
    draws = 4000
    g = np.array([gradient(unbiased.gather(sets, 1.0)) for _ in range(draws)])
    b = np.array([gradient(biased.gather(sets, 1.0)) for _ in range(draws)])
    se = g.std() / np.sqrt(draws)
    assert abs(g.mean() - exact) < 4 * se  # unbiased
    assert b.mean() - exact > 10 * b.std() / np.sqrt(draws)  # the sample alone: biased
