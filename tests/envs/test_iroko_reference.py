"""Reference controllers: analytic allocations, cvxpy cross-checks, the paper's metric."""

import math

import cvxpy as cp
import numpy as np
import pytest

from metricwrap.envs.iroko import (
    AIMDController,
    DCTCPController,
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


# DCTCP -----------------------------------------------------------------------------------------
def test_dctcp_alpha_and_rates_by_hand_on_dumbbell_incast():
    """Senders h0, h1 share s1->s2 (K = 0.05 * 400 kB = 20 kB); h2, h3 have no flows."""
    env = env_for(topology="dumbbell", traffic="incast")
    dctcp = DCTCPController(increase=0.25, initial=0.5)  # g = 1/16, α₀ = 1
    dctcp.reset(env)
    np.testing.assert_array_equal(dctcp.act(env), 0.5)  # nothing observed yet
    full = np.ones(4, dtype=np.float32)
    env.step(full)  # rates in force 0.001: no queue, F = 0
    np.testing.assert_array_equal(dctcp.act(env), 0.75)  # every host adds 0.25
    np.testing.assert_array_equal(dctcp.alpha, 15 / 16)  # α = (1 − g)·1
    env.step(full)  # full rate: s1->s2 holds 125 kB > K, both senders' only flow marked, F = 1
    rates = dctcp.act(env)
    a1 = 15 / 16 * 15 / 16 + 1 / 16  # 241/256
    np.testing.assert_array_equal(dctcp.alpha, [a1, a1, 225 / 256, 225 / 256])
    r1 = 0.75 * (1 - a1 / 2)  # 0.39697265625, exact
    np.testing.assert_array_equal(rates, [r1, r1, 1.0, 1.0])  # receivers add, capped at 1
    env.step(full)  # 250 kB queued
    a2 = 15 / 16 * a1 + 1 / 16  # 3871/4096
    r2 = r1 * (1 - a2 / 2)  # 7026759/2^25, exact in float32
    np.testing.assert_array_equal(dctcp.act(env), np.float32([r2, r2, 1.0, 1.0]))
    np.testing.assert_array_equal(dctcp.alpha[:2], a2)
    env.step(full)  # 375 kB
    a3 = 15 / 16 * a2 + 1 / 16
    r3 = r2 * (1 - a3 / 2)
    np.testing.assert_allclose(dctcp.act(env), [r3, r3, 1.0, 1.0], rtol=1e-7)
    env.step(full)  # 500 kB offered to a 400 kB queue: 50 kB lost per flow, so halve
    np.testing.assert_array_equal(env.last_result.flow_dropped, [50_000.0, 50_000.0])
    np.testing.assert_allclose(dctcp.act(env), [r3 / 2, r3 / 2, 1.0, 1.0], rtol=1e-7)
    np.testing.assert_allclose(dctcp.alpha[:2], 15 / 16 * a3 + 1 / 16, rtol=1e-15)
    np.testing.assert_allclose(dctcp.alpha[2:], (15 / 16) ** 5, rtol=1e-15)  # F = 0 throughout


def test_dctcp_marked_fraction_is_the_share_of_a_hosts_bytes_on_marked_paths():
    """all_to_all on the dumbbell at full rate: each host's 3 flows carry 1/3 each; the two
    that cross s1<->s2 (4/3 offered: 41.7 kB queued > K) are marked, the local one is not."""
    env = env_for(topology="dumbbell", traffic="all_to_all")
    dctcp = DCTCPController(increase=0.25, initial=0.5)
    dctcp.reset(env)
    env.step(np.ones(4, dtype=np.float32))
    dctcp.act(env)
    env.step(np.ones(4, dtype=np.float32))
    np.testing.assert_allclose(env.last_result.backlog[:2], 125_000 / 3)
    rates = dctcp.act(env)
    alpha = 15 / 16 * 15 / 16 + 1 / 16 * 2 / 3  # F = 2/3
    np.testing.assert_allclose(dctcp.alpha, alpha, rtol=1e-15)
    np.testing.assert_allclose(rates, 0.75 * (1 - alpha / 2), rtol=1e-7)  # 0.40478515625


def test_dctcp_refuses_a_gain_outside_the_unit_interval():
    with pytest.raises(ValueError, match=r"g=0 must be in \(0, 1\]"):
        DCTCPController(g=0)


def test_dctcp_and_aimd_metrics_on_the_fat_tree():
    """Two 10-s episodes of make run's traffic (the metric in bytes/s and s): DCTCP's gentler
    cut keeps the ports above K longer — more throughput, more delay — and scores below AIMD
    at the same K and increase (the spec's protocol: docs/RESULTS.md, Iroko)."""
    kwargs = {"topology": "fat_tree", "traffic": "stag_prob_0_2_3", "episode_s": 10.0}
    aimd = evaluate_controller(kwargs, AIMDController(), episodes=2, seed=0)
    dctcp = evaluate_controller(kwargs, DCTCPController(), episodes=2, seed=0)
    assert aimd["metric"] == pytest.approx(20.624400151382993, abs=1e-9)
    assert dctcp["metric"] == pytest.approx(20.388368770091866, abs=1e-9)
    assert dctcp["throughput"] > aimd["throughput"] and dctcp["delay"] > aimd["delay"]
