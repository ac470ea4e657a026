"""Fluid simulator, topologies and traffic: exact hand-computed numbers and conservation."""

import numpy as np
import pytest

from metricwrap.envs.iroko.sim import FluidNetwork
from metricwrap.envs.iroko.topology import choose_paths, dumbbell, fat_tree, routing_matrix
from metricwrap.envs.iroko.traffic import check_pattern, make_flows

C = 1.25e6  # 10 Mbit/s in bytes/s
QMAX = 4e5


def network(topo, pattern, seed=0, base_delay=0.0):
    flows = make_flows(pattern, topo, seed)
    paths = choose_paths(topo, flows, salt=seed)
    port_paths = [[link for link in path if link < topo.num_ports] for path in paths]
    net = FluidNetwork(
        port_paths,
        topo.port_level,
        np.full(topo.num_ports, C),
        np.full(topo.num_ports, QMAX),
        np.full(len(flows), base_delay),
    )
    return net, flows, paths


# Topologies -------------------------------------------------------------------------------
def test_fat_tree_shape_and_ecmp_path_sets():
    topo = fat_tree(4)
    assert topo.num_hosts == 16
    assert topo.num_ports == 80  # 8 edge x 4 + 8 agg x 4 + 4 core x 4 switch interfaces
    assert topo.num_links == 96
    assert np.bincount(topo.port_level).tolist() == [16, 16, 16, 16, 16]
    assert len(topo.paths[(0, 1)]) == 1 and len(topo.paths[(0, 1)][0]) == 2  # same edge
    assert len(topo.paths[(0, 2)]) == 2 and len(topo.paths[(0, 2)][0]) == 4  # same pod
    assert len(topo.paths[(0, 15)]) == 4 and len(topo.paths[(0, 15)][0]) == 6  # other pod
    names = [topo.link_name(link) for link in topo.paths[(0, 15)][0]]
    assert names[0] == "h0->e0" and names[-1] == "e7->h15"
    for plist in topo.paths.values():  # levels strictly increase along every path
        for path in plist:
            levels = topo.port_level[[link for link in path if link < topo.num_ports]]
            assert np.all(np.diff(levels) > 0)


def test_dumbbell_links_and_reverse():
    topo = dumbbell()
    names = [topo.link_name(link) for link in range(topo.num_links)]
    assert names[:2] == ["s1->s2", "s2->s1"]
    assert topo.num_ports == 6 and names[6:] == ["h0->s1", "h1->s1", "h2->s2", "h3->s2"]
    assert names[topo.reverse[names.index("s1->h0")]] == "h0->s1"
    assert routing_matrix(topo.paths[(0, 2)], topo.num_links).tolist() == [
        [1, 0, 0, 0, 1, 0, 1, 0, 0, 0]
    ]


def test_ecmp_hash_is_deterministic_and_salted():
    topo = fat_tree(4)
    flows = make_flows("all_to_all", topo, 0)
    assert choose_paths(topo, flows, 7) == choose_paths(topo, flows, 7)
    assert choose_paths(topo, flows, 7) != choose_paths(topo, flows, 8)


def test_ecmp_spreads_stride_traffic_over_the_core():
    topo = fat_tree(4)
    net, flows, _ = network(topo, "stride8")
    res = net.step(np.full(len(flows), 0.1 * C), 0.1, 2)
    core_ports = [
        p for p in range(topo.num_ports) if topo.node_names[topo.link_src[p]].startswith("c")
    ]
    busy_cores = {topo.link_src[p] for p in core_ports if res.port_sent[p] > 0}
    assert len(busy_cores) > 1


# Traffic ---------------------------------------------------------------------------------
def test_deterministic_patterns():
    topo = fat_tree(4)
    assert make_flows("stride4", topo, 0)[:3].tolist() == [[0, 4], [1, 5], [2, 6]]
    assert make_flows("incast", dumbbell(), 0).tolist() == [[0, 2], [1, 3]]
    assert len(make_flows("all_to_all", topo, 0)) == 240
    hot = make_flows("hotspot", topo, 3)
    assert len(hot) == 15 and len(set(hot[:, 1])) == 1


def test_random_patterns_are_seeded():
    topo = fat_tree(4)
    bij = make_flows("random0_bij", topo, 5)
    assert sorted(bij[:, 1].tolist()) == list(range(16)) and np.all(bij[:, 0] != bij[:, 1])
    assert np.array_equal(make_flows("random0", topo, 5), make_flows("random0", topo, 5))
    assert not np.array_equal(make_flows("random0", topo, 5), make_flows("random0", topo, 6))
    assert not np.array_equal(make_flows("random0", topo, 5), make_flows("random1", topo, 5))
    assert len(make_flows("random_3_flows", topo, 0)) == 48


def test_staggered_probabilities():
    topo = fat_tree(4)
    same_edge = same_pod = total = 0
    for seed in range(200):
        flows = make_flows("stag_prob_0_5_3", topo, seed)
        e = topo.host_edge[flows[:, 0]] == topo.host_edge[flows[:, 1]]
        p = topo.host_pod[flows[:, 0]] == topo.host_pod[flows[:, 1]]
        same_edge += e.sum()
        same_pod += (p & ~e).sum()
        total += len(flows)
    assert abs(same_edge / total - 0.5) < 0.03 and abs(same_pod / total - 0.3) < 0.03


@pytest.mark.parametrize("bad", ["stride16", "stag_prob_0_8_3", "random_16_flows", "ring"])
def test_bad_patterns_name_the_argument(bad):
    with pytest.raises(ValueError, match=f"traffic={bad!r}"):
        check_pattern(bad, 16)


# Simulator: exact dynamics -------------------------------------------------------------------
@pytest.mark.parametrize("substeps", [1, 4, 7])
def test_bottleneck_fills_at_rate_minus_capacity_then_drops_excess(substeps):
    """Two hosts at C into one port of capacity C: queue += C*T per 0.1 s until 400 KB."""
    net, _, _ = network(dumbbell(), "incast")
    expected_q = [125_000, 250_000, 375_000, 400_000, 400_000, 400_000]
    expected_drop = [0, 0, 0, 100_000, 125_000, 125_000]
    for q, drop in zip(expected_q, expected_drop):
        res = net.step(np.full(2, C), 0.1, substeps)
        np.testing.assert_allclose(res.backlog, [q, 0, 0, 0, 0, 0], atol=1e-6)
        np.testing.assert_allclose(res.port_dropped[0], drop, atol=1e-6)
        np.testing.assert_allclose(res.port_sent[0], 125_000)  # exactly the capacity
        np.testing.assert_allclose(res.flow_delivered, [62_500, 62_500])


def test_delay_of_a_filling_queue_by_hand():
    """One sub-step: 250 kB arrive at an empty port; q' = 125 kB; FIFO wait (0 + q')/2C = 0.05 s
    for every admitted byte; 125 kB leave carrying 125e3 * 0.05 byte-s, plus base delay."""
    net, _, _ = network(dumbbell(), "incast", base_delay=0.00375)
    res = net.step(np.full(2, C), 0.1, 1)
    assert res.flow_delay.sum() == pytest.approx(125e3 * 0.05 + 125e3 * 0.00375, rel=1e-12)
    res = net.step(np.full(2, 0.25 * C), 0.1, 1)
    # Second interval: 62.5 kB arrive, 125 kB served, q 125 kB -> 62.5 kB; wait 93.75e3/C s.
    admitted_delay = 62.5e3 * (125e3 + 62.5e3) / (2 * C)
    held_delay = 125e3 * 0.05  # the 125 kB still queued, each byte having waited 0.05 s
    pool = 125e3 + 62.5e3
    served = 125e3 / pool
    expected = (held_delay + admitted_delay) * served + 125e3 * 0.00375
    assert res.flow_delay.sum() == pytest.approx(expected, rel=1e-12)


def test_service_never_exceeds_capacity_and_idle_ports_pass_traffic_through():
    topo = fat_tree(4)
    net, flows, _ = network(topo, "all_to_all")
    rng = np.random.default_rng(0)
    for _ in range(20):
        res = net.step(rng.uniform(0, C / 15 * 4, len(flows)), 0.1, 2)
        assert np.all(res.port_sent <= C * 0.1 * (1 + 1e-12))
    light, _, _ = network(topo, "stride1")
    res = light.step(np.full(16, 0.5 * C), 0.1, 2)  # no port above capacity: no queue
    assert res.backlog.max() == 0.0 and res.port_dropped.max() == 0.0
    np.testing.assert_allclose(res.flow_delivered, 0.5 * C * 0.1)


@pytest.mark.parametrize(
    "topo, pattern",
    [
        (dumbbell(), "incast"),
        (dumbbell(), "all_to_all"),
        (fat_tree(4), "all_to_all"),
        (fat_tree(4), "hotspot"),
        (fat_tree(4), "random1"),
        (fat_tree(4), "stag_prob_1_2_3"),
    ],
)
def test_bytes_are_conserved_every_step(topo, pattern):
    net, flows, _ = network(topo, pattern, seed=3)
    rng = np.random.default_rng(1)
    backlog, flow_backlog = np.zeros(topo.num_ports), np.zeros(len(flows))
    dropped = 0.0
    for _step in range(40):
        per_host = C * rng.uniform(0.7, 1.0, topo.num_hosts)
        counts = np.bincount(flows[:, 0], minlength=topo.num_hosts)
        res = net.step(per_host[flows[:, 0]] / counts[flows[:, 0]], 0.1, 3)
        scale = C * 0.1
        # per port: arrived = sent + dropped + change in backlog
        np.testing.assert_allclose(
            res.port_arrived - res.port_sent - res.port_dropped,
            res.backlog - backlog,
            atol=1e-9 * scale,
        )
        # per flow and overall: sent = delivered + dropped + change in in-network backlog
        now = net.flow_backlog()
        np.testing.assert_allclose(
            res.flow_sent - res.flow_delivered - res.flow_dropped,
            now - flow_backlog,
            atol=1e-9 * scale,
        )
        assert res.flow_dropped.sum() == pytest.approx(res.port_dropped.sum(), abs=1e-9 * scale)
        # the per-flow contents of each port add up to its backlog
        np.testing.assert_allclose(
            np.bincount(net.entry_port, net.content, topo.num_ports), res.backlog, atol=1e-9 * scale
        )
        assert net.content.min() >= 0.0
        backlog, flow_backlog = res.backlog, now
        dropped += res.port_dropped.sum()
    assert dropped > 0  # the run reached overload (ECMP hashing overloads some uplinks)
