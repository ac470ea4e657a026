"""IrokoEmuEnv on real namespaces: teardown, conservation, agreement with the fluid env, and
the pitfalls of the Linux stack (tbf rate-increase stall, bucket refills, ECMP hash seeds,
no propagation delay on veth). Tests marked ``emu`` need root and ``metricwrap[emu]``; they
skip with the reason where either is missing. About 20 s in all."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from metricwrap.envs.iroko import IrokoEnv
from metricwrap.envs.iroko.env import INFO_KEYS
from metricwrap.envs.iroko.topology import choose_paths, dumbbell, fat_tree, routing_matrix
from metricwrap.envs.iroko.traffic import make_flows
from metricwrap.envs.iroko_emu import capability, netns
from metricwrap.envs.iroko_emu.fabric import iface_name, link_addresses
from metricwrap.errors import UserError

MISSING = capability.missing()
emu = pytest.mark.skipif(bool(MISSING), reason="needs " + "; ".join(MISSING))
pytestmark = pytest.mark.emu
C = 1.25e6  # 10 Mbit/s in bytes/s
FRAME = 1514


def host_links() -> list[str]:
    return sorted(os.listdir("/sys/class/net"))


def ours(pid: int) -> list[str]:
    return netns.list_namespaces(f"{netns.BASE}{pid}-")


# Without root ---------------------------------------------------------------------------
def test_missing_capabilities_are_named_in_one_user_error(monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(capability, "_capabilities", lambda: 0)
    monkeypatch.setitem(sys.modules, "pyroute2", None)  # import pyroute2 -> ImportError
    monkeypatch.setattr(capability.shutil, "which", lambda name: None)
    capability._cached.cache_clear()
    try:
        lacks = capability.missing()
        assert lacks == [
            "pyroute2 (pip install 'metricwrap[emu]')",
            "root, or CAP_NET_ADMIN and CAP_SYS_ADMIN (run as root)",
            "the `ip` command (apt-get install iproute2)",
        ]
        from metricwrap.envs.iroko_emu import IrokoEmuEnv

        before = netns.list_namespaces()
        with pytest.raises(UserError) as error:
            IrokoEmuEnv(topology="dumbbell")
        assert "\n" not in str(error.value) and "metricwrap[emu]" in str(error.value)
        assert netns.list_namespaces() == before  # nothing was built
    finally:
        capability._cached.cache_clear()


def test_bad_arguments_fail_before_the_capability_check():
    from metricwrap.envs.iroko_emu import IrokoEmuEnv

    with pytest.raises(ValueError, match="ecmp"):
        IrokoEmuEnv(topology="dumbbell", ecmp="random")


def test_names_fit_the_kernel_limits():
    assert netns.owner_pid(netns.new_prefix(pid=7) + "s1") == 7
    assert netns.new_prefix() != netns.new_prefix()
    for topo in (dumbbell(), fat_tree(4)):
        assert all(len(iface_name(n)) <= 15 for n in topo.node_names)
    assert link_addresses(47) == ("10.0.0.189", "10.0.0.190")


# Build and teardown -----------------------------------------------------------------------
@emu
def test_dumbbell_build_and_close_leave_nothing_and_never_touch_the_host():
    from metricwrap.envs.iroko_emu.fabric import Fabric

    links = host_links()
    fabric = Fabric.build(dumbbell(), C, 4e5)
    try:
        assert ours(os.getpid()) == sorted(fabric.node_ns) and len(fabric.node_ns) == 6
        assert host_links() == links  # no interface appeared in the host's namespace
        tbfs = [q for h in fabric.ipr for q in h.get_qdiscs() if q.get_attr("TCA_KIND") == "tbf"]
        assert len(tbfs) == 10  # 6 switch ports + 4 host uplinks
    finally:
        fabric.close()
    assert ours(os.getpid()) == [] and host_links() == links


EXIT_WITHOUT_CLOSE = """
from metricwrap.envs.iroko_emu import IrokoEmuEnv
env = IrokoEmuEnv(topology="dumbbell", traffic="incast")
env.reset(seed=0)
print("ready", flush=True)
"""  # and exit without close(): atexit must clean up


def fork_fabric() -> int:
    """A child process (forked: no second torch import) that builds a dumbbell and waits."""
    from metricwrap.envs.iroko_emu.fabric import Fabric

    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            Fabric.build(dumbbell(), C, 4e5)
            os.write(write, b"r")
            signal.pause()
        finally:
            os._exit(1)
    os.close(write)
    assert os.read(read, 1) == b"r"
    os.close(read)
    return pid


@emu
def test_namespaces_go_on_exit_on_signal_and_after_sigkill_by_the_sweep():
    exiting = subprocess.Popen([sys.executable, "-c", EXIT_WITHOUT_CLOSE], stdout=subprocess.PIPE)
    terminated, killed = fork_fabric(), fork_fabric()
    assert len(ours(terminated)) == 6 and len(ours(killed)) == 6
    os.kill(terminated, signal.SIGTERM)
    os.kill(killed, signal.SIGKILL)
    assert os.waitpid(terminated, 0)[1] == signal.SIGTERM  # it died of the signal...
    assert ours(terminated) == []  # ...after removing its namespaces
    os.waitpid(killed, 0)
    assert len(ours(killed)) == 6  # nothing runs in a killed process: the namespaces stay...
    removed = netns.sweep()  # ...until the next env's sweep
    assert len([n for n in removed if netns.owner_pid(n) == killed]) == 6
    assert ours(killed) == []
    assert exiting.communicate(timeout=60)[0] == b"ready\n" and exiting.returncode == 0
    assert ours(exiting.pid) == []


@emu
def test_fat_tree_routes_every_pair_and_ecmp_needs_distinct_hash_seeds():
    from metricwrap.envs.iroko_emu.fabric import Fabric
    from metricwrap.envs.iroko_emu.routing import kernel_paths, steer

    topo = fat_tree(4)
    fabric = Fabric.build(topo, C, 4e5)
    try:
        assert len(fabric.node_ns) == 36  # 4 core, 8 aggregation, 8 edge switches, 16 hosts
        qdiscs = sum(
            len([q for q in h.get_qdiscs() if q.get_attr("TCA_KIND") == "tbf"]) for h in fabric.ipr
        )
        assert qdiscs == 96  # 80 switch ports + 16 host uplinks
        pairs = np.array([(s, d) for s in range(16) for d in range(16) if s != d])
        ports = np.arange(len(pairs)) + 40000
        paths = kernel_paths(fabric, pairs, ports, ports)
        for (s, d), path in zip(pairs.tolist(), paths):  # the kernel's path is a shortest one
            assert path in topo.paths[(s, d)]

        def cores_used() -> int:  # 64 flows h0 -> h15 (another pod), distinct source ports
            flows = np.tile([0, 15], (64, 1))
            sports = np.arange(64) + 33000
            chosen = kernel_paths(fabric, flows, sports, np.full(64, 20000))
            return len({topo.node_names[topo.link_dst[p[2]]] for p in chosen})

        assert cores_used() == 4

        # Packets go where `ip route get` says (hash policy 3: addresses, protocol, ports)...
        flows = make_flows("stag_prob_0_2_3", topo, 0)
        targets = choose_paths(topo, flows, 0)
        dports = 20000 + np.arange(len(flows))
        sports = steer(fabric, flows, targets, dports, np.random.default_rng(0))
        on_paths = routing_matrix(targets, topo.num_links)[:, : topo.num_ports].any(axis=0)
        carried = ports_carrying(fabric, flows, sports, dports)
        assert np.array_equal(carried, on_paths)
        # ...which policy 1 breaks: it takes the sending socket's own random hash instead
        for ns in fabric.node_ns[16:]:
            netns.write_sysctl(ns, "net.ipv4.fib_multipath_hash_policy", 1)
        assert not np.array_equal(ports_carrying(fabric, flows, sports, dports), on_paths)
        for ns in fabric.node_ns[16:]:
            netns.write_sysctl(ns, "net.ipv4.fib_multipath_hash_policy", 3)

        for ns in fabric.node_ns[16:]:  # every switch back to the kernel's default seed
            netns.write_sysctl(ns, "net.ipv4.fib_multipath_hash_seed", 0)
        assert cores_used() == 2  # the same hash at edge and aggregation: half the core
    finally:
        fabric.close()


def ports_carrying(fabric, flows, sports, dports) -> np.ndarray:
    """``(P,)`` which switch ports transmit anything while the flows send: 0.3 s after every
    flow has delivered a packet (on a loaded machine a sender thread may start late), 10 s at
    most."""
    from metricwrap.envs.iroko_emu.counters import PortCounters
    from metricwrap.envs.iroko_emu.traffic import Traffic

    fabric.flush_queues(C)  # no packet left over from an earlier run
    counters = PortCounters(fabric)
    before = counters.read().sent_bytes
    traffic = Traffic(fabric, flows, sports, dports, episode=1)
    traffic.start()
    delivered = np.zeros(len(flows))
    deadline = time.monotonic() + 10.0
    while not delivered.all() and time.monotonic() < deadline:
        time.sleep(0.05)
        delivered += traffic.collect(time.time_ns()).delivered
    time.sleep(0.3)
    traffic.stop()
    after = counters.read().sent_bytes
    counters.close()
    return after > before


# Traffic ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def emu_env():
    if MISSING:
        pytest.skip("needs " + "; ".join(MISSING))
    from metricwrap.envs.iroko_emu import IrokoEmuEnv

    env = IrokoEmuEnv(topology="dumbbell", traffic="incast", episode_s=3.0)
    yield env
    env.close()


def run(env, actions):
    env.reset(seed=0)
    rows = []
    for a in actions:
        _, reward, _, truncated, info = env.step(np.asarray(a, dtype=np.float32))
        rows.append({**info, "reward": reward})
    return rows


@emu
def test_same_spaces_and_info_keys_as_the_fluid_env(emu_env):
    fluid = IrokoEnv(topology="dumbbell", traffic="incast", episode_s=3.0)
    assert emu_env.observation_space == fluid.observation_space
    assert emu_env.action_space == fluid.action_space
    obs, info = emu_env.reset(seed=0)
    assert obs.shape == fluid.reset(seed=0)[0].shape and set(info) == set(INFO_KEYS)
    assert [tuple(p) for p in emu_env.flow_paths] == [tuple(p) for p in fluid.flow_paths]


def skip_if_the_kernel_fell_behind(env, rows) -> None:
    """Skip a real-time comparison where this machine could not keep real time.

    Every tbf of the fabric is read from the kernel (``tc -s -j``). One that still has a
    backlog has been busy since the second interval (the first at the test's rates), so it
    should have sent at its configured rate since then; the time is counted up to the moment
    its read starts, so a slow read cannot make it look behind. Below 97.5 % its timers fired
    late by more than the comparison's 3 % can absorb — a machine too loaded for a real-time
    emulation (two training runs beside the test on a 2-core VM: 95–98 %; idle: 98–100 %),
    not a fault of the env: the env's own counting, a wrong rate or an idle sender still fail.
    """
    import json

    start_ns = env.sim._boundary - sum(r["interval_s"] for r in rows) * 1e9
    for namespace in env.fabric.node_ns:
        busy_s = (time.time_ns() - start_ns) * 1e-9 - rows[0]["interval_s"]
        out = subprocess.run(
            ["ip", "netns", "exec", namespace, "tc", "-s", "-j", "qdisc", "show"],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        for tbf in [q for q in json.loads(out) if q["kind"] == "tbf" and q["backlog"] > 0]:
            share = tbf["bytes"] / (tbf["options"]["rate"] * busy_s)
            if share < 0.975:  # the kernel alone short of the 3 % tolerance below
                pytest.skip(
                    f"the kernel fell behind real time: the tbf of {namespace} {tbf['dev']} "
                    f"sent {share:.1%} of its rate with {tbf['backlog']} bytes queued (load "
                    f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores); the comparison "
                    "needs a machine with an idle core"
                )


@emu
def test_single_bottleneck_agrees_with_the_fluid_env_and_conserves_bytes(emu_env):
    """Incast at 0.6 + 0.6 of a 10 Mbit/s bottleneck for 3 s: the queue fills after 1.6 s."""
    actions = [np.full(4, 0.6)] * 30
    emu_rows = run(emu_env, actions)
    skip_if_the_kernel_fell_behind(emu_env, emu_rows)
    fluid_rows = run(IrokoEnv(topology="dumbbell", traffic="incast", episode_s=3.0), actions)

    def total(rows, key):
        return sum(r[key] for r in rows)

    sent, delivered = total(emu_rows, "bytes_sent"), total(emu_rows, "bytes_delivered")
    dropped, backlog = total(emu_rows, "bytes_dropped"), emu_rows[-1]["backlog_bytes"]
    # per interval and in total, nothing arrives that was not sent
    assert np.all(
        np.cumsum([r["bytes_delivered"] for r in emu_rows])
        <= np.cumsum([r["bytes_sent"] for r in emu_rows])
    )
    # sent = delivered + dropped + queued, up to the packets that moved while the counters
    # were read (a few ms after the boundary; more on a loaded machine)
    assert abs(sent - delivered - dropped - backlog) <= 30 * FRAME, (sent, delivered, dropped)
    # against the fluid env (4.35 MB sent, 3.625 MB delivered, 0.325 MB dropped, 400 KB
    # queued at the end): bytes within 3 % (the first interval's rate change costs ~8
    # packets); the byte-weighted delay within 6 % — real time: on a machine loaded 5× its
    # cores the measured delay came 3.2 % under the fluid env's
    for key, rel in (("bytes_sent", 0.03), ("bytes_delivered", 0.03), ("delay_bytes", 0.06)):
        emu_total, fluid_total = total(emu_rows, key), total(fluid_rows, key)
        assert emu_total == pytest.approx(fluid_total, rel=rel), (key, emu_total, fluid_total)
    # drops depend on when the queue fills (real time): 10.1 % off once under a load of ~5
    assert dropped == pytest.approx(total(fluid_rows, "bytes_dropped"), rel=0.2)
    assert backlog == pytest.approx(4e5, abs=3 * FRAME)
    # one `tc change` per sending host: unchanged rates are not re-applied (bucket refills)
    assert emu_env.sim.rate_changes == 2


@emu
def test_unloaded_path_has_only_the_fixed_delay(emu_env):
    """0.3 + 0.3 of the bottleneck: no queue; veth adds no propagation delay, so the measured
    delay is the fluid env's fixed per-path delay (3 links × (0.05 ms + 1.2 ms)) plus the
    kernel's forwarding time (well under 0.5 ms)."""
    rows = run(emu_env, [np.full(4, 0.3)] * 10)[2:]
    delay = sum(r["delay_bytes"] for r in rows) / sum(r["bytes_delivered"] for r in rows)
    fixed = 3 * (0.05e-3 + 1500 / C)
    assert fixed <= delay < fixed + 0.5e-3
    assert max(r["backlog_bytes"] for r in rows) <= 2 * FRAME


@emu
def test_rate_increase_is_kicked_out_of_the_tbf_stall(emu_env, monkeypatch):
    """At 10 kbit/s a throttled tbf sleeps ~1.2 s per packet and a rate change does not wake
    it: without the kick, the interval after raising both hosts to 1.0 carries nothing."""
    actions = [emu_env.action_space.low] * 5 + [np.ones(4)] * 3  # in force from interval 6
    full = 2 * C * 0.1 * 2  # two hosts at 10 Mbit/s for the two intervals 6 and 7
    kicked = sum(r["bytes_sent"] for r in run(emu_env, actions)[6:])
    assert kicked >= 0.85 * full
    from metricwrap.envs.iroko_emu.traffic import Traffic

    monkeypatch.setattr(Traffic, "kick", lambda self, host: None)
    stalled = sum(r["bytes_sent"] for r in run(emu_env, actions)[6:])
    assert stalled <= 0.2 * full
