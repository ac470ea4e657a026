"""Reference controllers: analytic allocations, cvxpy cross-checks, the paper's metric."""

import math

import cvxpy as cp
import numpy as np
import pytest

from metricwrap.envs.iroko import (
    AIMDController,
    IrokoEnv,
    MaxMinFairController,
    OracleController,
    ProportionalFairController,
    UniformController,
    evaluate_controller,
)
from metricwrap.envs.iroko.reference import (
    host_link_matrix,
    max_min_fair,
    oracle_rates,
    proportional_fair,
)
from metricwrap.envs.iroko.topology import choose_paths, dumbbell, routing_matrix
from metricwrap.envs.iroko.traffic import make_flows

BASE = 3 * (0.05e-3 + 1500 / 1.25e6)  # dumbbell path: 3 links x (propagation + one MTU)


def link_matrix(topo, pattern):
    """``(L, H)`` host-rate shares per link, straight from the topology (no env)."""
    flows = make_flows(pattern, topo, 0)
    routing = routing_matrix(choose_paths(topo, flows, 0), topo.num_links)
    counts = np.bincount(flows[:, 0], minlength=topo.num_hosts)
    share = np.zeros((len(flows), topo.num_hosts))
    share[np.arange(len(flows)), flows[:, 0]] = 1.0 / counts[flows[:, 0]]
    return routing.T @ share


def env_for(**kwargs):
    env = IrokoEnv(**kwargs)
    env.reset(seed=0)
    return env


# Static allocations --------------------------------------------------------------------------
@pytest.mark.parametrize("num_hosts", [4, 8])
def test_proportional_fair_shares_one_bottleneck_equally(num_hosts):
    a = link_matrix(dumbbell(num_hosts), "incast")[:, : num_hosts // 2]  # the senders
    np.testing.assert_allclose(proportional_fair(a), 2.0 / num_hosts, atol=1e-6)


def test_proportional_fair_controller_on_dumbbell_incast():
    env = env_for(topology="dumbbell", traffic="incast")
    controller = ProportionalFairController()
    controller.reset(env)
    np.testing.assert_allclose(controller.act(env), [0.5, 0.5, 1.0, 1.0], atol=1e-6)


def test_dumbbell_all_to_all_by_hand():
    """Each host: 1 local + 2 remote flows; s1->s2 carries 2/3 (x0 + x1) <= 1."""
    a = link_matrix(dumbbell(), "all_to_all")
    np.testing.assert_allclose(max_min_fair(a), 0.75, atol=1e-12)
    np.testing.assert_allclose(proportional_fair(a), 0.75, atol=1e-6)
    # Equal path delays for every host: the oracle is a max-throughput allocation, Σ x = 3.
    x = oracle_rates(a, np.ones(4))
    assert x.sum() == pytest.approx(3.0, abs=1e-6) and np.max(a @ x) <= 1.0


def lexicographic_max_min(a):
    """Max-min fairness by LPs: raise the floor t, freeze the hosts that cannot rise above it."""
    h = a.shape[1]
    fixed = np.full(h, np.nan)
    while np.isnan(fixed).any():
        free = np.isnan(fixed)
        x, t = cp.Variable(h), cp.Variable()
        base = [a @ x <= 1, x <= 1, x[free] >= t] + (
            [x[~free] == fixed[~free]] if (~free).any() else []
        )
        cp.Problem(cp.Maximize(t), base).solve(solver=cp.CLARABEL)
        level = t.value
        for j in np.flatnonzero(free):
            probe = cp.Problem(
                cp.Maximize(x[j]),
                base[:-1]
                + [x[free] >= level - 1e-9]
                + ([x[~free] == fixed[~free]] if (~free).any() else []),
            )
            probe.solve(solver=cp.CLARABEL)
            if x.value[j] <= level + 1e-6:
                fixed[j] = level
    return fixed


@pytest.mark.parametrize("pattern", ["random0", "hotspot", "stag_prob_0_2_3"])
def test_progressive_filling_matches_cvxpy(pattern):
    env = env_for(topology="fat_tree", traffic=pattern)
    a = host_link_matrix(env)
    np.testing.assert_allclose(max_min_fair(a), lexicographic_max_min(a), atol=1e-5)


def test_oracle_prefers_short_paths_on_hotspot():
    """All flows end at one host: its edge->host port caps Σ x <= 1; the oracle gives that
    capacity to the same-edge neighbour (2-link path); the 14 others keep the floor 0.001."""
    env = env_for(topology="fat_tree", traffic="hotspot")
    hot = env.flows[0, 1]
    controller = OracleController()
    controller.reset(env)
    rates = controller.act(env)
    neighbour = hot ^ 1
    assert rates[neighbour] == pytest.approx(1.0 - 14 * 0.001, abs=1e-6)
    others = np.delete(np.arange(16), [hot, neighbour])
    np.testing.assert_allclose(rates[others], 0.001, atol=1e-6)


# The metric ------------------------------------------------------------------------------------
def test_evaluate_uniform_on_dumbbell_incast_by_hand():
    """First interval at 0.001 of C per host (2 x 125 B), then the bottleneck's 125 kB each."""
    result = evaluate_controller(
        {"topology": "dumbbell", "traffic": "incast", "episode_s": 1.0},
        UniformController(),
        episodes=2,
        seed=0,
    )
    assert result["throughput"] == pytest.approx(250.0 + 9 * 125_000.0)
    assert result["delay"] > 0.1  # a full queue: 400 kB ahead of each byte = 0.32 s
    assert result["metric"] == pytest.approx(
        math.log(result["throughput"]) - math.log(result["delay"])
    )
    assert len(result["episodes"]) == 2


def test_oracle_builds_no_queue_and_its_delay_is_the_path_delay():
    kwargs = {"topology": "dumbbell", "traffic": "incast", "episode_s": 2.0}
    result = evaluate_controller(kwargs, OracleController())
    assert result["delay"] == pytest.approx(BASE, rel=1e-9)
    assert result["throughput"] == pytest.approx((250.0 + 19 * 125_000.0) / 2.0, rel=1e-6)
    zero_delay = evaluate_controller(kwargs, OracleController(), delta=0.0)
    assert zero_delay["metric"] == pytest.approx(math.log(zero_delay["throughput"]))


@pytest.mark.parametrize(
    "topology, pattern", [("dumbbell", "incast"), ("fat_tree", "hotspot"), ("fat_tree", "random0")]
)
def test_oracle_beats_the_others_on_congested_patterns(topology, pattern):
    kwargs = {"topology": topology, "traffic": pattern, "episode_s": 3.0}
    scores = {
        type(c).__name__: evaluate_controller(kwargs, c)["metric"]
        for c in [
            OracleController(),
            ProportionalFairController(),
            MaxMinFairController(),
            AIMDController(),
            UniformController(),
        ]
    }
    assert scores["OracleController"] >= max(scores.values()) - 1e-6  # ties: float32 actions
    assert scores["OracleController"] > scores["UniformController"] + 1.0


# AIMD ------------------------------------------------------------------------------------------
def test_aimd_adds_then_halves_on_congestion():
    env = env_for(topology="dumbbell", traffic="incast")
    aimd = AIMDController(alpha=0.25, beta=0.5, mark_fraction=0.05, initial=0.5)
    aimd.reset(env)
    np.testing.assert_allclose(aimd.act(env), 0.5)  # nothing observed yet
    env.step(np.ones(4, dtype=np.float32))  # rates in force: 0.001, no queue
    np.testing.assert_allclose(aimd.act(env), 0.75)  # all hosts add alpha
    env.step(np.ones(4, dtype=np.float32))  # full rate: s1->s2 queue 125 kB
    np.testing.assert_allclose(aimd.act(env), [0.375, 0.375, 1.0, 1.0])  # senders marked
