"""Every catalog metric on a hand-built trajectory with a known answer, and the three
backends (numpy, torch, cvxpy) agreeing on every catalog ρ."""

import cvxpy as cp
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from metricwrap.metrics import CATALOG, Metric, certify
from metricwrap.spec import MetricSpec


def metric(name, **params):
    return Metric(MetricSpec(catalog=name, params=params))


def test_standard_rl():
    m = metric("standard_rl", gamma=0.9)
    nu = m.nu({"reward": np.array([1.0, 1.0])})
    assert nu.tolist() == pytest.approx([1.9])
    assert m.score(np.array([[1.0], [3.0]])) == pytest.approx(2.0)


def test_fairness_ggf_of_vector_return():
    m = metric("fairness", dim=2, gamma=1.0)  # weights (2/3, 1/3)
    nu = m.nu({"info.vector_reward": np.array([[1.0, 0.0], [1.0, 1.0]])})
    assert nu.tolist() == [2.0, 1.0]
    assert m.score(nu[None]) == pytest.approx(2 / 3 * 1.0 + 1 / 3 * 2.0)
    assert certify(m.aggregator).curvature == "concave"


def test_risk_sensitive_entropic_risk():
    m = metric("risk_sensitive", beta=-0.5, gamma=1.0)
    nus = np.stack([m.nu({"reward": np.array([r])}) for r in (0.0, 2.0)])
    expected = (1 / -0.5) * np.log(0.5 * (np.exp(0.0) + np.exp(-1.0)))
    assert m.score(nus) == pytest.approx(expected)


def test_concave_utility_and_expected_utility():
    traj = {"info.vector_reward": np.array([[1.0, 3.0]])}
    m = metric("concave_utility", dim=2, gamma=1.0, shift=1.0)
    assert m.score(m.nu(traj)[None]) == pytest.approx(np.log(2) + np.log(4))
    e = metric("expected_utility", dim=2, gamma=1.0)
    assert e.nu(traj).tolist() == [1.0]


def test_networking_throughput_and_delay():
    m = metric("networking", delta=1.0)
    # 4 steps of 0.5 s, 1e6 bytes delivered in total, each byte delayed 2 ms
    traj = {
        "info.bytes_delivered": np.full(4, 2.5e5),
        "info.delay_bytes": np.full(4, 2.5e5 * 0.002),
        "info.interval_s": np.full(4, 0.5),
    }
    nu = m.nu(traj)
    assert nu.tolist() == pytest.approx([8e-6 * 1e6 / 2.0, 2.0])  # 4 Mbit/s, 2 ms
    assert m.score(nu[None]) == pytest.approx(np.log(4.0) - np.log(2.0))


def test_driving_competition_score():
    m = metric("driving", max_steps=100)
    finished = {
        "info.lap_complete": np.array([0.0, 1.0]),
        "info.crashed": np.zeros(2),
        "info.on_road": np.ones(2),
        "info.lane_offset": np.array([0.5, 1.5]),
        "info.half_road_width": np.full(2, 4.0),
        "info.progress": np.array([10.0, 20.0]),
        "info.route_length": np.full(2, 20.0),
    }
    crashed = {
        **finished,
        "info.lap_complete": np.zeros(2),
        "info.crashed": np.array([0.0, 1.0]),
        "info.progress": np.array([5.0, 10.0]),
    }
    nus = np.stack([m.nu(finished), m.nu(crashed)])
    assert nus.tolist() == [[1.0, 2.0, 0.25, 1.0], [0.0, 2.0, 0.25, 0.5]]
    a, b, c, d = nus.mean(0)
    expected = 0.4 * a * (1 - b / 100) + 0.1 * (1 - c) + 0.5 * d
    assert (
        m.score(nus) == pytest.approx(expected) == pytest.approx(0.4 * 0.5 * 0.98 + 0.075 + 0.375)
    )


def test_sharpe_ratio():
    m = metric("sharpe", gamma=1.0)
    nus = np.stack([m.nu({"reward": np.array([r])}) for r in (1.0, 3.0)])
    assert m.score(nus) == pytest.approx(2.0 / 1.0)  # mean 2, std 1


positive = st.floats(min_value=0.05, max_value=20.0, allow_nan=False)


@pytest.mark.parametrize("name", sorted(CATALOG))
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_three_backends_agree(name, data):
    m = metric(name)
    x = np.array(data.draw(st.lists(positive, min_size=m.dim, max_size=m.dim)))
    if name == "sharpe":
        x[1] = x[0] ** 2 + x[1]  # E[R²] > E[R]², where the ratio is defined
    expected = m.aggregator.numpy(x)
    got_torch = m.aggregator.torch(torch.tensor(x)).item()
    var = cp.Variable(m.dim)
    expr = m.aggregator.cvxpy(var)
    var.value = x
    assert got_torch == pytest.approx(float(expected), rel=1e-9, abs=1e-9)
    assert float(expr.value) == pytest.approx(float(expected), rel=1e-7, abs=1e-7)


def test_curvature_certificates():
    assert metric("standard_rl").certificate().curvature == "affine"
    assert metric("concave_utility").certificate().curvature == "concave"
    # log(a) − log(b) is not DCP: unknown, not "non-concave"
    cert = metric("networking").certificate()
    assert cert.curvature == "unknown" and "sufficient, not necessary" in cert.describe()
    from metricwrap.expr import RhoExpr

    # increasing GGF weights are not concave, and the order is kept (no silent re-sort)
    assert certify(RhoExpr("ggf(x, [0.1, 0.9])", ["a", "b"])).curvature == "convex"
