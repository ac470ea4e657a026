"""Build an Iroko topology out of network namespaces, veth pairs, routes and tbf queues.

One namespace per node of a ``topology.Topology`` (hosts and switches alike; a switch is an
IP router), one veth pair per duplex link, nothing in the host's own namespace: a veth pair is
created inside the namespace of one end with its peer placed straight into the other's.

* **Addresses.** Duplex link ``i`` is the /30 at ``10.0.0.0 + 4 i``; its first
  node gets ``.1``, the second ``.2``. A host's address is the one on its only link; hosts
  route everything to their switch. Neighbours are static (no ARP on the links).
* **Routing.** Each switch has, for each host, a route over every neighbour one hop closer to
  it (the topology's equal-cost shortest paths; a multipath route where there are several).
  The kernel picks a next hop by hashing the 5-tuple (``fib_multipath_hash_policy = 3``
  with the address, protocol and port fields; policy 1 — "layer 4" — uses the hash that
  the sending socket stamped on the packet when there is one: random per socket, unseeded,
  and different from what ``ip route get`` computes), with a different
  ``fib_multipath_hash_seed`` in every switch: with one seed everywhere, a flow's choice at
  the edge and at the aggregation level is the same hash modulo 2 and only half the core is
  ever used.
* **Queues.** Every switch port (a directed link leaving a switch) has a root
  ``tbf rate C burst 3·MTU limit queue_bytes``: a token bucket at the link's capacity in
  front of a byte FIFO of Iroko's queue size (tail drop). Every host uplink has a tbf at the
  host's rate (the action), a two-packet bucket and a queue longer than its senders' socket
  buffers, so a host never drops: its senders block instead.

Example (needs root; see ``capability``):
    >>> from metricwrap.envs.iroko.topology import dumbbell
    >>> fabric = Fabric.build(dumbbell(), capacity_Bps=1.25e6, queue_bytes=4e5)  # doctest: +SKIP
    >>> len(fabric.namespaces.names)  # doctest: +SKIP
    6
    >>> fabric.close()  # doctest: +SKIP
"""

from __future__ import annotations

import ipaddress
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from metricwrap.envs.iroko.topology import Topology
from metricwrap.envs.iroko_emu.netns import NamespaceSet, new_prefix, sweep, write_sysctl

FRAME_BYTES = 1514  # an MTU-sized IP packet on Ethernet: what tbf and the counters count
# Buckets, in whole frames plus a margin: the kernel keeps a bucket as a time and rounds it
# down (3028 bytes read back as 3027, less than two frames). Every late wake-up of a tbf's
# timer beyond its bucket's slack is throughput lost: a one-frame host bucket lost 9-12 % of a
# 0.6 rate on a slow VM, and a switch port at the full link rate with two frames lost 1-3 % of
# C. Two frames at a host and three at a switch port absorb a wake-up late by one packet time
# (two at a port): idle, the single-bottleneck test's bytes sent and delivered came within
# 1.5 % of the fluid env's (tests/envs/test_iroko_emu.py).
# Every `tc change` refills a host's bucket, so it stays small.
SWITCH_BURST = 3 * FRAME_BYTES + 100
HOST_BURST = 2 * FRAME_BYTES + 100
HOST_QUEUE_BYTES = 1 << 26
NUD_PERMANENT = 0x80
IFNAMSIZ = 15


def iface_name(neighbour: str) -> str:
    """Name of the interface toward ``neighbour`` (inside the node's own namespace).

    Example:
        >>> iface_name("s1")
        'to-s1'
    """
    name = f"to-{neighbour}"
    if len(name) > IFNAMSIZ:
        raise ValueError(f"interface name {name!r} is longer than {IFNAMSIZ} characters")
    return name


def link_addresses(pair: int) -> tuple[str, str]:
    """The two addresses of duplex link ``pair`` (its /30).

    Example:
        >>> link_addresses(0), link_addresses(65)
        (('10.0.0.1', '10.0.0.2'), ('10.0.1.5', '10.0.1.6'))
    """
    base = ipaddress.IPv4Address("10.0.0.0") + 4 * pair
    return str(base + 1), str(base + 2)


def next_hops(topo: Topology) -> dict[tuple[int, int], list[int]]:
    """``(switch, host) -> neighbours`` one hop closer to the host on a shortest path."""
    neighbours = [[] for _ in topo.node_names]
    for src, dst in zip(topo.link_src.tolist(), topo.link_dst.tolist()):
        neighbours[src].append(dst)
    hops = {}
    for d in range(topo.num_hosts):
        dist = {d: 0}
        queue = deque([d])
        while queue:  # BFS from d; other hosts never transit
            u = queue.popleft()
            if u < topo.num_hosts and u != d:
                continue
            for v in neighbours[u]:
                if v not in dist:
                    dist[v] = dist[u] + 1
                    queue.append(v)
        for u in range(topo.num_hosts, len(topo.node_names)):
            hops[(u, d)] = sorted(
                v
                for v in neighbours[u]
                if dist.get(v, -1) == dist[u] - 1 and (v >= topo.num_hosts or v == d)
            )
    return hops


@dataclass
class Fabric:
    """A built topology: its namespaces and the netlink handle of each.

    Attributes:
        ifindex: ``(L,)`` interface index of each directed link's sending end, in the
            namespace of the link's source node.
        host_addr: ``(H,)`` address of each host.
        node_ns: ``(N,)`` namespace name of each node.
        build_s: seconds the build took.
    """

    topo: Topology
    namespaces: NamespaceSet
    node_ns: list[str]
    ipr: list = field(repr=False)
    ifindex: np.ndarray
    link_addr: list[str]
    host_addr: list[str]
    capacity_Bps: float
    queue_bytes: float
    hash_seeds: list[int]
    build_s: float = 0.0
    _rates: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(
        cls,
        topo: Topology,
        capacity_Bps: float,
        queue_bytes: float,
        host_rate_Bps: float | None = None,
        hash_seed: int = 1,
    ) -> Fabric:
        """Create the namespaces, links, routes and queues of ``topo`` (see the module doc).

        Args:
            hash_seed: switch ``u`` gets ``fib_multipath_hash_seed = hash_seed + u``
                (``None``: leave every switch at the kernel's default).
        """
        from pyroute2 import IPRoute

        start = time.perf_counter()
        sweep()
        namespaces = NamespaceSet(new_prefix())
        ipr: list = []
        try:
            node_ns = [namespaces.create(n) for n in topo.node_names]
            switches = range(topo.num_hosts, len(node_ns))
            seeds = []
            for u, ns in enumerate(node_ns):
                for key in ("net.ipv6.conf.all.disable_ipv6", "net.ipv6.conf.default.disable_ipv6"):
                    write_sysctl(ns, key, 1)
                if u in switches:
                    write_sysctl(ns, "net.ipv4.ip_forward", 1)
                    write_sysctl(ns, "net.ipv4.conf.all.rp_filter", 0)
                    write_sysctl(ns, "net.ipv4.conf.default.rp_filter", 0)
                    # policy 3, fields 0x37: addresses, protocol and ports. Policy 1 would take
                    # the packet's socket hash (random per socket, unseeded) when it has one.
                    write_sysctl(ns, "net.ipv4.fib_multipath_hash_policy", 3)
                    write_sysctl(ns, "net.ipv4.fib_multipath_hash_fields", 0x37)
                    if hash_seed is not None:
                        seeds.append(hash_seed + u)
                        write_sysctl(ns, "net.ipv4.fib_multipath_hash_seed", hash_seed + u)
            ipr = [IPRoute(netns=ns, flags=0) for ns in node_ns]
            fabric = cls(
                topo=topo,
                namespaces=namespaces,
                node_ns=node_ns,
                ipr=ipr,
                ifindex=np.zeros(topo.num_links, dtype=np.int64),
                link_addr=[""] * topo.num_links,
                host_addr=[""] * topo.num_hosts,
                capacity_Bps=capacity_Bps,
                queue_bytes=queue_bytes,
                hash_seeds=seeds,
            )
            fabric._links()
            fabric._routes()
            fabric._queues(capacity_Bps if host_rate_Bps is None else host_rate_Bps)
        except BaseException:
            for handle in ipr:
                handle.close()
            namespaces.remove()
            raise
        fabric.build_s = time.perf_counter() - start
        return fabric

    # Construction ----------------------------------------------------------------------
    def _links(self) -> None:
        topo, names = self.topo, self.topo.node_names
        mac = {}
        pairs = [k for k in range(topo.num_links) if k < topo.reverse[k]]
        for i, link in enumerate(pairs):
            u, v, back = int(topo.link_src[link]), int(topo.link_dst[link]), topo.reverse[link]
            self.ipr[u].link(
                "add",
                ifname=iface_name(names[v]),
                kind="veth",
                peer={"ifname": iface_name(names[u]), "net_ns_fd": self.node_ns[v]},
            )
            addr_u, addr_v = link_addresses(i)
            for node, other, directed, addr in ((u, v, link, addr_u), (v, u, back, addr_v)):
                index = self.ipr[node].link_lookup(ifname=iface_name(names[other]))[0]
                self.ifindex[directed] = index
                self.link_addr[directed] = addr
                self.ipr[node].addr("add", index=index, address=addr, prefixlen=30)
                self.ipr[node].link("set", index=index, state="up")
                mac[directed] = self.ipr[node].get_links(index)[0].get_attr("IFLA_ADDRESS")
                if node < topo.num_hosts:
                    self.host_addr[node] = addr
        for link in range(topo.num_links):  # static neighbours: the peer of each sending end
            u, back = int(topo.link_src[link]), int(topo.reverse[link])
            self.ipr[u].neigh(
                "add",
                dst=self.link_addr[back],
                lladdr=mac[back],
                ifindex=int(self.ifindex[link]),
                state=NUD_PERMANENT,
            )
        for handle in self.ipr:
            handle.link("set", index=handle.link_lookup(ifname="lo")[0], state="up")

    def _routes(self) -> None:
        topo = self.topo
        for h in range(topo.num_hosts):
            up = topo.num_ports + h
            self.ipr[h].route("add", dst="0.0.0.0/0", gateway=self.link_addr[topo.reverse[up]])
        link_of = {
            (int(u), int(v)): k for k, (u, v) in enumerate(zip(topo.link_src, topo.link_dst))
        }
        for (u, d), hops in next_hops(topo).items():
            if hops == [d]:
                continue  # directly attached: the link's /30 already routes to it
            legs = [
                {
                    "gateway": self.link_addr[topo.reverse[link_of[(u, v)]]],
                    "oif": int(self.ifindex[link_of[(u, v)]]),
                }
                for v in hops
            ]
            dst = f"{self.host_addr[d]}/32"
            if len(legs) == 1:
                self.ipr[u].route("add", dst=dst, gateway=legs[0]["gateway"], oif=legs[0]["oif"])
            else:
                self.ipr[u].route("add", dst=dst, multipath=legs)

    def _queues(self, host_rate_Bps: float) -> None:
        for link in range(self.topo.num_ports):
            self._add_tbf(link, self.capacity_Bps, SWITCH_BURST, self.queue_bytes)
        for h in range(self.topo.num_hosts):
            self._add_tbf(self.topo.num_ports + h, host_rate_Bps, HOST_BURST, HOST_QUEUE_BYTES)

    def _add_tbf(self, link: int, rate_Bps: float, burst: int, limit: float, cmd="add") -> None:
        u = int(self.topo.link_src[link])
        self.ipr[u].tc(
            cmd,
            "tbf",
            int(self.ifindex[link]),
            handle="1:",
            rate=f"{round(rate_Bps * 8)}bit",
            burst=burst,
            limit=int(limit),
        )

    # Operation -------------------------------------------------------------------------
    def set_host_rate(self, host: int, rate_Bps: float) -> None:
        """``tc qdisc change`` of host ``host``'s tbf to ``rate_Bps`` (refills its bucket)."""
        from metricwrap.envs.iroko_emu.tbf import TbfRates

        if host not in self._rates:
            self._rates[host] = TbfRates(self.node_ns[host])
        link = int(self.ifindex[self.topo.num_ports + host])
        self._rates[host].change(link, rate_Bps, HOST_BURST, HOST_QUEUE_BYTES)

    def flush_queues(self, host_rate_Bps: float) -> None:
        """Empty every queue: delete and re-add each tbf (``replace`` would keep the packets)."""
        for link in range(self.topo.num_links):
            u = int(self.topo.link_src[link])
            self.ipr[u].tc("del", index=int(self.ifindex[link]), root=True)
        self._queues(host_rate_Bps)

    def close(self) -> None:
        """Close the netlink handles and delete every namespace (idempotent)."""
        for handle in [*self.ipr, *self._rates.values()]:
            handle.close()
        self.ipr, self._rates = [], {}
        self.namespaces.remove()
