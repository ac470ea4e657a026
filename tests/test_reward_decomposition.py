"""Randomized return decomposition (reward.fit_loss: rrd) and the fit's held-out error: the
loss by hand on a known linear reward net, the sub-sequence draw, the default loss untouched,
spec errors."""

import textwrap

import numpy as np
import pytest
import torch

from metricwrap.data.replay import TrajectoryBuffer
from metricwrap.data.trajectory import Trajectory
from metricwrap.errors import RunError, SpecError
from metricwrap.loader import load_spec_text
from metricwrap.metrics import Metric
from metricwrap.reward import RewardLearner
from metricwrap.reward.decomposition import rrd_loss, subsequence_mask, targets
from metricwrap.reward.diversity import diversity
from metricwrap.reward.learner import metric_spread, optimistic_sets
from metricwrap.spec import MetricSpec, RewardSpec


def traj(obs_rows, nu):
    obs = np.asarray(obs_rows, np.float32).reshape(-1, 1)
    fields = {"obs": obs, "action": np.zeros_like(obs), "reward": np.zeros(len(obs))}
    return Trajectory(fields, np.zeros(1, np.float32), nu=np.asarray(nu, float))


def ret_metric(set_size=2):
    return Metric(
        MetricSpec(components={"ret": "sum(reward)"}, aggregator="ret", set_size=set_size)
    )


def linear_learner(spec: RewardSpec, gamma=0.5, metric=None, **kwargs) -> RewardLearner:
    """r_ψ(s, a) = s exactly: no hidden layer, unit weight on s, no input statistics."""
    learner = RewardLearner(1, 1, metric or ret_metric(), spec, gamma=gamma, **kwargs)
    with torch.no_grad():
        learner.net.body[0].weight.copy_(torch.tensor([[1.0, 0.0]]))
        learner.net.body[0].bias.zero_()
    return learner


def test_rrd_loss_by_hand_on_two_trajectories():
    # r = s, γ = 0.5; η_A = (1, 2, 3, 4) with ν = 10, I_A = {0, 2}: T/K = 4/2,
    # R̂_A = 2·(1 + 0.25·3) = 3.5; η_B = (2, 6) with ν = 4, all drawn: R̂_B = 2 + 0.5·6 = 5;
    # s = 2: L = ((10 − 3.5)/2)² + ((4 − 5)/2)²) / 2 = (10.5625 + 0.25) / 2 = 5.40625
    learner = linear_learner(RewardSpec(dim=1, hidden_sizes=[], fit_loss="rrd"))
    buf = TrajectoryBuffer(4)
    buf.add(traj([1.0, 2.0, 3.0, 4.0], [10.0]))
    buf.add(traj([2.0, 6.0], [4.0]))
    batch = buf.gather(np.array([[0, 1]]), gamma=0.5)
    rows = learner._discounted(batch)
    np.testing.assert_array_equal(rows[:, 0].detach().numpy(), [1.0, 1.0, 0.75, 0.5, 2.0, 3.0])
    mask = torch.tensor([True, False, True, False, True, True])
    loss = rrd_loss(
        rows,
        batch.row_traj,
        mask,
        torch.tensor([2.0, 1.0]),
        torch.tensor([[10.0], [4.0]]),
        torch.tensor([2.0]),
    )
    assert loss.item() == 5.40625


@pytest.mark.parametrize(
    "family, expected",
    [
        # raw targets ν = 10, 4 for either ρ̂ family, s = std = 3: ((6.75/3)² + (1/3)²) / 2
        ("known_form", (5.0625 + 1 / 9) / 2),
        ("polynomial", (5.0625 + 1 / 9) / 2),
    ],
)
def test_fit_logs_the_rrd_term_and_adds_it_to_the_loss(family, expected):
    # |I| ≥ every T: the sub-sequence is the whole trajectory, R̂ = R_ψ (no randomness):
    # R_A = 1 + 0.5·2 + 0.25·3 + 0.125·4 = 3.25, R_B = 2 + 0.5·6 = 5, before the one step
    spec = RewardSpec(
        dim=1,
        hidden_sizes=[],
        updates=1,
        use_target=False,
        learning_rate=1e-6,
        aggregator={"family": family},
        fit_loss="rrd",
        rrd={"subsequence": 8, "weight": 0.5},
    )
    learner = linear_learner(spec)
    buf = TrajectoryBuffer(4)
    buf.add(traj([1.0, 2.0, 3.0, 4.0], [10.0]))
    buf.add(traj([2.0, 6.0], [4.0]))
    stats = learner.fit(buf, np.random.default_rng(0), batch_sets=3, extra_sets=0)
    assert stats.rrd == pytest.approx(expected, rel=1e-6)
    assert stats.loss == pytest.approx(stats.fit + 0.5 * stats.rrd, rel=1e-6)
    assert stats.as_dict()["reward/rrd"] == stats.rrd


def test_rrd_beside_exact_components_decomposes_only_the_learned_ones():
    # ν = (a exact, b learned): r_ψ has one output, pinned to ν_b = 10, 4 (not to ν_a, and not
    # refused as D' = 1 of D = 2 was): the same R_ψ = 3.25, 5 and s = 3 as above
    from metricwrap.reward.exact import ExactTerms, decompositions

    metric = Metric(
        MetricSpec(
            components={"a": "sum(reward)", "b": "max(reward)"}, aggregator="a + b", set_size=2
        )
    )
    exact = ExactTerms(metric, decompositions(metric, None), None, gamma=0.5)
    assert (exact.index, exact.learned) == ([0], [1])
    spec = RewardSpec(
        hidden_sizes=[], updates=1, use_target=False, learning_rate=1e-6, fit_loss="rrd",
        rrd={"subsequence": 8, "weight": 0.5},
    )  # fmt: skip
    learner = linear_learner(spec, metric=metric, dim=1, exact=exact)
    buf = TrajectoryBuffer(4)
    buf.add(traj([1.0, 2.0, 3.0, 4.0], [-7.0, 10.0]))
    buf.add(traj([2.0, 6.0], [100.0, 4.0]))
    stats = learner.fit(buf, np.random.default_rng(0), batch_sets=3, extra_sets=0)
    assert stats.rrd == pytest.approx((5.0625 + 1 / 9) / 2, rel=1e-6)


def log_known_form(set_size: int, learning_rate: float) -> tuple[Metric, RewardSpec]:
    """ρ = log(ret) and a one-update fit of ρ̂ in its known form."""
    metric = Metric(
        MetricSpec(components={"ret": "sum(reward)"}, aggregator="log(ret)", set_size=set_size)
    )
    spec = RewardSpec(
        hidden_sizes=[], updates=1, use_target=False, learning_rate=learning_rate,
        aggregator={"family": "known_form"},
    )  # fmt: skip
    return metric, spec


def test_known_form_starts_inside_rhos_domain(monkeypatch):
    """ρ = log(ret): with r_ψ = s on negative states R_ψ < 0 and ρ(a·R̄ + b) is NaN at the
    identity start; the first fit moves b to mean ν − mean R_ψ (ν = 3, 5: b = 4 − R̄), and the
    loss is finite. Where ρ is finite at the identity, b stays 0 until the optimizer moves it."""
    metric, spec = log_known_form(set_size=2, learning_rate=1e-9)

    def fitted(states):
        learner = linear_learner(spec, metric=metric)
        buf = TrajectoryBuffer(4)
        buf.add(traj(states[0], [3.0]))
        buf.add(traj(states[1], [5.0]))
        stats = learner.fit(buf, np.random.default_rng(0), batch_sets=2, extra_sets=0)
        return learner.rho_hat.b.item(), stats

    # R_A = −1 − 0.5·2 = −2, R_B = −4: R̄ = −3, b = 4 − (−3) = 7
    b, stats = fitted([[-1.0, -2.0], [-4.0]])
    assert b == pytest.approx(7.0, abs=1e-6) and np.isfinite(stats.loss)
    b, _ = fitted([[1.0, 2.0], [4.0]])  # R̄ = 3 > 0: ρ is finite, no anchoring
    assert b == pytest.approx(0.0, abs=1e-6)
    # should ρ̂ leave the domain all the same, the run stops naming the field and the fix
    monkeypatch.setattr(RewardLearner, "_anchor_known_form", lambda self, buffer: None)
    with pytest.raises(RunError, match="reward.aggregator: the known form .* left ρ's domain"):
        fitted([[-1.0, -2.0], [-4.0]])


def test_known_form_fits_on_the_sets_inside_rhos_domain(monkeypatch):
    """ρ = log(ret), sets of one episode, no anchoring: R_A = 1 + 0.5·2 = 2 (ν = 3) is inside
    log's domain, R_B = −4 (ν = 5) outside. The fit term is ((log 3 − log 2) / σ)² on A's sets
    alone, the share of B's sets is reported, and no NaN reaches a parameter (a mask on ρ̂'s
    output would have put 0 · NaN in the gradient)."""
    from metricwrap.reward.learner import metric_spread

    metric, spec = log_known_form(set_size=1, learning_rate=1e-3)
    monkeypatch.setattr(RewardLearner, "_anchor_known_form", lambda self, buffer: None)
    learner = linear_learner(spec, metric=metric)
    buf = TrajectoryBuffer(4)
    buf.add(traj([1.0, 2.0], [3.0]))
    buf.add(traj([-4.0], [5.0]))
    sigma = metric_spread(buf, metric, np.random.default_rng(0))[1]  # fit's first draw
    error = ((np.log(3.0) - np.log(2.0)) / sigma) ** 2
    # the held-out error, like the fit, reads the set inside the domain only
    assert learner.set_error(buf, np.array([[0], [1]]), sigma) == pytest.approx(error, rel=1e-5)
    assert np.isnan(learner.set_error(buf, np.array([[1]]), sigma))
    stats = learner.fit(buf, np.random.default_rng(0), batch_sets=8, extra_sets=0)
    assert stats.fit == pytest.approx(error, rel=1e-5)
    assert stats.outside in {k / 8 for k in range(1, 8)}
    assert stats.as_dict()["reward/outside"] == stats.outside
    assert all(torch.isfinite(p).all() for p in learner.net.parameters())
    assert all(torch.isfinite(p).all() for p in learner.rho_hat.parameters())


def test_subsequence_draw_is_uniform_sized_and_seeded():
    lengths = np.array([5, 2, 7])
    a, scale = subsequence_mask(lengths, 3, np.random.default_rng(7))
    b, _ = subsequence_mask(lengths, 3, np.random.default_rng(7))
    c, _ = subsequence_mask(lengths, 3, np.random.default_rng(8))
    assert torch.equal(a, b) and not torch.equal(a, c)
    per_traj = [int(m.sum()) for m in torch.split(a, lengths.tolist())]
    assert per_traj == [3, 2, 3]  # min(|I|, T)
    np.testing.assert_array_equal(scale.numpy(), np.float32([5 / 3, 1.0, 7 / 3]))
    # each step of a T = 5 trajectory is drawn with probability 3/5 (4,000 seeded draws)
    rng = np.random.default_rng(0)
    freq = np.mean([subsequence_mask(np.array([5]), 3, rng)[0].numpy() for _ in range(4000)], 0)
    np.testing.assert_allclose(freq, 0.6, atol=0.03)


def test_targets_are_nu_or_the_singleton_score():
    metric = Metric(
        MetricSpec(components={"a": "sum(reward)", "b": "sum(reward)"}, aggregator="a + 2 * b")
    )
    nus = np.array([[1.0, 2.0], [3.0, -1.0]])
    np.testing.assert_array_equal(targets(metric, nus, 2), nus)
    np.testing.assert_array_equal(targets(metric, nus, 1), [[5.0], [1.0]])
    with pytest.raises(ValueError, match="D' = 3"):
        targets(metric, nus, 3)


def test_the_default_loss_is_the_papers_step_for_step():
    # the default (fit_loss: sets) against the loss written out as before RRD: same seeds,
    # the same losses bit for bit, and no rrd stat
    spec = RewardSpec(dim=2, hidden_sizes=[8], updates=3)
    assert spec.fit_loss == "sets"
    metric = ret_metric()
    buf = TrajectoryBuffer(16)
    rng = np.random.default_rng(3)
    for _ in range(10):
        s = rng.uniform(-1, 1, size=int(rng.integers(2, 6)))
        buf.add(traj(s, [float((s**2).sum())]))
    ours = RewardLearner(1, 1, metric, spec, gamma=0.9, seed=4)
    theirs = RewardLearner(1, 1, metric, spec, gamma=0.9, seed=4)
    stats = ours.fit(buf, np.random.default_rng(5), batch_sets=4, extra_sets=2)
    assert stats.rrd is None and "reward/rrd" not in stats.as_dict()

    from metricwrap.reward.aggregator import set_scale

    r = np.random.default_rng(5)
    spread = metric_spread(buf, metric, r)
    set_scale(theirs.rho_hat, *spread)
    losses = []
    for _ in range(spec.updates):
        sets, scores, _ = optimistic_sets(buf, metric, r, 4, 2)
        batch = buf.gather(sets, 0.9)
        rows = theirs.net(batch.obs, batch.action) * batch.discount[:, None]
        returns = rows.new_zeros(int(batch.row_traj.max()) + 1, 2).index_add_(
            0, batch.row_traj, rows
        )
        pred = theirs.rho_hat(returns[batch.sets].mean(dim=1))
        fit = (((torch.as_tensor(scores, dtype=pred.dtype) - pred) / spread[1]) ** 2).mean()
        loss = fit - spec.diversity.weight * diversity(returns, spec.diversity.distance)
        theirs.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        theirs.optimizer.step()
        losses.append(loss.item())
    assert stats.loss == float(np.mean(losses))
    for p, q in zip(ours.net.parameters(), theirs.net.parameters(), strict=True):
        assert torch.equal(p, q)


def test_heldout_error_is_the_fit_term_on_the_episodes_since_the_last_fit():
    # r = s, γ = 0.5, ρ̂ starts as the identity (μ = 0, σ = 1, coefficient 1 on y)
    learner = linear_learner(RewardSpec(dim=1, hidden_sizes=[]))
    buf = TrajectoryBuffer(8)
    buf.add(traj([1.0], [100.0]))
    buf.add(traj([1.0], [100.0]))
    learner.fitted_added = 2  # both seen by a fit
    assert np.isnan(learner.heldout_error(buf, 4, sigma=1.0))
    buf.add(traj([2.0, 2.0], [4.0]))  # R = 2 + 0.5·2 = 3
    buf.add(traj([4.0], [2.0]))  # R = 4
    # n_η = 2 of the 2 new episodes: every set is both; (mean ν − mean R)/σ = (3 − 3.5)/2
    assert learner.heldout_error(buf, 4, sigma=2.0) == pytest.approx(0.0625)
    stats = learner.fit(buf, np.random.default_rng(0), batch_sets=2, extra_sets=0)
    assert learner.fitted_added == 4 and np.isfinite(stats.heldout)
    assert learner.state_dict()["fitted_added"] == 4


BASE = """\
env:
  id: CartPole-v1
metric:
  components:
    a: "sum(reward)"
    b: "length()"
  aggregator: "a + b"
reward:
  decompose: learned  # both components would be exact under auto
"""


@pytest.mark.parametrize(
    "extra, expected",
    [
        (
            "  fit_loss: rdd\n",
            "specs/bad.yaml:10:13: reward.fit_loss: input should be 'sets' or 'rrd'; got 'rdd'",
        ),
        (
            "  rrd: {subsequence: 0}\n",
            "specs/bad.yaml:10:22: reward.rrd.subsequence: input should be greater than or "
            "equal to 1; got 0",
        ),
        (
            "  rrd: {weight: 0}\n",
            "specs/bad.yaml:10:17: reward.rrd.weight: input should be greater than 0; got 0",
        ),
        (
            "  fit_loss: rrd\n  dim: 3\n",
            "specs/bad.yaml:11:8: reward.dim: reward.fit_loss: rrd needs reward.dim 2 (the "
            "metric's D) or 1, got 3; change reward.dim or use reward.fit_loss: sets",
        ),
    ],
)
def test_bad_rrd_settings_are_located(extra, expected):
    with pytest.raises(SpecError) as err:
        load_spec_text(textwrap.dedent(BASE + extra), "specs/bad.yaml")
    assert str(err.value) == expected


def test_rrd_settings_load():
    spec = load_spec_text(BASE + "  fit_loss: rrd\n  dim: 1\n  rrd: {subsequence: 16}\n")
    assert (spec.reward.fit_loss, spec.reward.rrd.subsequence) == ("rrd", 16)
