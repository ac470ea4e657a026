"""ECMP in the kernel: which path a flow takes, and steering a flow onto a chosen path.

A switch picks one of its equal-cost next hops by hashing the packet's 5-tuple (source and
destination address and port, protocol) with its own seed. The kernel says which next hop a
packet would take: ``ip route get DST from SRC iif IN ipproto udp sport S dport D`` inside the
switch's namespace (pyroute2 0.9 cannot encode the port attributes of that request, so this
module runs ``ip -batch``, one process per namespace and round).

* ``kernel_paths`` follows each flow hop by hop and returns the links it crosses.
* ``steer`` picks, for each flow, a UDP source port whose hashes lead the flow along a given
  path — the path the fluid env's ``choose_paths`` drew — so that both envs route the same
  flows over the same links. With ``P`` equal-cost paths about one source port in ``P``
  fits; 64 candidates per flow leave a miss probability of (1 − 1/P)^64 (1e-8 for P = 4)
  per round.
"""

from __future__ import annotations

import re
import subprocess
from collections import defaultdict

import numpy as np

from metricwrap.envs.iroko_emu.fabric import Fabric, iface_name, next_hops

_DEV = re.compile(r"\bdev (\S+)")
CANDIDATES = 64
PORTS = np.arange(32768, 61000)  # the kernel's ephemeral range: no listener collides


def _batch_choices(fabric: Fabric, queries: list[tuple[int, int, int, int, int, int]]) -> list[int]:
    """Next node for each ``(switch, from_node, src_host, dst_host, sport, dport)`` query."""
    names = fabric.topo.node_names
    by_node: dict[int, list[int]] = defaultdict(list)
    for i, q in enumerate(queries):
        by_node[q[0]].append(i)
    answer = [0] * len(queries)
    node_of_iface = {iface_name(n): k for k, n in enumerate(names)}
    for node, items in by_node.items():
        lines = []
        for i in items:
            _, from_node, src, dst, sport, dport = queries[i]
            lines.append(
                f"route get {fabric.host_addr[dst]} from {fabric.host_addr[src]} "
                f"iif {iface_name(names[from_node])} ipproto udp sport {sport} dport {dport}"
            )
        out = subprocess.run(
            ["ip", "-n", fabric.node_ns[node], "-o", "-batch", "-"],
            input="\n".join(lines) + "\n",
            capture_output=True,
            text=True,
            check=True,
        ).stdout.splitlines()
        if len(out) != len(items):
            raise RuntimeError(f"ip route get: {len(items)} queries, {len(out)} answers: {out}")
        for i, line in zip(items, out):
            answer[i] = node_of_iface[_DEV.search(line)[1]]
    return answer


def _links_of(fabric: Fabric, nodes: list[int]) -> tuple[int, ...]:
    topo = fabric.topo
    link_of = {(int(u), int(v)): k for k, (u, v) in enumerate(zip(topo.link_src, topo.link_dst))}
    return tuple(link_of[(a, b)] for a, b in zip(nodes, nodes[1:]))


def _nodes_of(topo, links: tuple[int, ...]) -> list[int]:
    return [int(topo.link_src[links[0]])] + [int(topo.link_dst[link]) for link in links]


def kernel_paths(
    fabric: Fabric, flows: np.ndarray, sports: np.ndarray, dports: np.ndarray
) -> list[tuple[int, ...]]:
    """The links each flow crosses, as the switches' kernels route it (host uplink first)."""
    topo = fabric.topo
    hops = next_hops(topo)
    nodes = [[int(s), int(topo.link_dst[topo.num_ports + s])] for s, _ in flows.tolist()]
    while True:
        asked, queries, done = [], [], True
        for f, (src, dst) in enumerate(flows.tolist()):
            here = nodes[f][-1]
            if here == dst:
                continue
            done = False
            options = hops[(here, dst)]
            if len(options) == 1:
                nodes[f].append(options[0])
                continue
            asked.append(f)
            queries.append((here, nodes[f][-2], src, dst, int(sports[f]), int(dports[f])))
        if done:
            return [_links_of(fabric, n) for n in nodes]
        for f, nxt in zip(asked, _batch_choices(fabric, queries)):
            nodes[f].append(nxt)


def steer(
    fabric: Fabric,
    flows: np.ndarray,
    targets: list[tuple[int, ...]],
    dports: np.ndarray,
    rng: np.random.Generator,
    rounds: int = 5,
) -> np.ndarray:
    """``(F,)`` UDP source ports that make the kernels route flow ``f`` along ``targets[f]``.

    Raises:
        RuntimeError: a flow found no fitting port in ``rounds`` rounds of candidates.
    """
    topo = fabric.topo
    hops = next_hops(topo)
    sports = np.zeros(len(flows), dtype=np.int64)
    todo = list(range(len(flows)))
    for _ in range(rounds):
        survivors = {f: list(rng.choice(PORTS, CANDIDATES, replace=False)) for f in todo}
        route = {f: _nodes_of(topo, targets[f]) for f in todo}
        depth = max(len(r) for r in route.values()) if todo else 0
        for k in range(1, depth - 1):  # decisions at every switch of the path
            queries, keys = [], []
            for f in todo:
                r = route[f]
                if k >= len(r) - 1 or len(hops[(r[k], r[-1])]) == 1:
                    continue
                for sport in survivors[f]:
                    queries.append((r[k], r[k - 1], r[0], r[-1], int(sport), int(dports[f])))
                    keys.append((f, sport))
            fits = defaultdict(list)
            for (f, sport), nxt in zip(keys, _batch_choices(fabric, queries)):
                if nxt == route[f][k + 1]:
                    fits[f].append(sport)
            for f in {f for f, _ in keys}:
                survivors[f] = fits[f]
        for f in list(todo):
            if survivors[f]:
                sports[f] = survivors[f][0]
                todo.remove(f)
        if not todo:
            return sports
    raise RuntimeError(f"no source port routes flows {todo} along their paths")
