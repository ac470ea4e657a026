"""Iroko's two topologies as directed links, with every equal-cost shortest path (ECMP).

A topology is a set of nodes (hosts first, then switches) joined by full-duplex links; each
duplex link becomes two directed links. Links are numbered so that the queued ones come first:

* ``[0, P)`` — **switch ports**: a link leaving a switch. Each has a byte-limited FIFO egress
  queue (the ``P`` switch interfaces whose statistics Iroko observes).
* ``[P, P + H)`` — **host uplinks**: link ``P + h`` carries host ``h``'s traffic to its switch.
  It has no queue: the host's rate limiter keeps it at or below the link's capacity, so nothing
  can build there (Iroko rate-limits at the host too).

Ports are sorted by *level*: along every shortest path the port levels strictly increase
(edge-up 0, aggregation-up 1, core-down 2, aggregation-down 3, edge-down 4 in the fat-tree), so
the simulator can push fluid through a whole path in one pass, level by level.

Host numbering follows Iroko's address order: fat-tree host ``h`` is Iroko's
``10.{h // 2 + 1}.0.{h % 2 + 1}``; dumbbell hosts 0, 1 hang off ``s1`` (Iroko's ``10.1.0.x``),
hosts 2, 3 off ``s2`` (``10.2.0.x``).
"""

from __future__ import annotations

import hashlib
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

TOPOLOGY_NAMES = ("fat_tree", "dumbbell")


@dataclass(frozen=True, eq=False)
class Topology:
    """A routed topology (``H`` hosts, ``P`` switch ports, ``L = P + H`` directed links).

    Attributes:
        name: ``"fat_tree"`` or ``"dumbbell"``.
        node_names: ``(N,)`` hosts first (``h0``...), then switches.
        link_src, link_dst: ``(L,)`` node index at each end of each directed link.
        reverse: ``(L,)`` index of the link going the other way.
        num_ports: ``P``; links ``[0, P)`` are queued switch ports.
        port_level: ``(P,)`` non-decreasing; strictly increasing along every path.
        host_edge, host_pod: ``(H,)`` edge-switch group and pod of each host (for the
            staggered traffic patterns; in the dumbbell both are the host's switch).
        paths: for every ordered host pair ``(s, d)``, the equal-cost shortest paths as tuples
            of link ids, host uplink first.
    """

    name: str
    node_names: tuple[str, ...]
    num_hosts: int
    link_src: np.ndarray
    link_dst: np.ndarray
    reverse: np.ndarray
    num_ports: int
    port_level: np.ndarray
    host_edge: np.ndarray
    host_pod: np.ndarray
    paths: dict[tuple[int, int], tuple[tuple[int, ...], ...]]

    @property
    def num_links(self) -> int:
        return len(self.link_src)

    def link_name(self, link: int) -> str:
        return f"{self.node_names[self.link_src[link]]}->{self.node_names[self.link_dst[link]]}"


def make_topology(name: str) -> Topology:
    """Build ``"fat_tree"`` (k = 4) or ``"dumbbell"``."""
    if name == "fat_tree":
        return fat_tree(4)
    if name == "dumbbell":
        return dumbbell()
    raise ValueError(f"topology={name!r} is not known; expected one of {TOPOLOGY_NAMES}")


def dumbbell(num_hosts: int = 4) -> Topology:
    """Two switches ``s1``–``s2`` joined by one bottleneck; hosts split evenly between them.

    Iroko's dumbbell has 4 hosts, two per switch. ``num_hosts`` (even) exists for tests.
    """
    if num_hosts < 2 or num_hosts % 2:
        raise ValueError(f"num_hosts={num_hosts!r} must be an even number >= 2")
    half = num_hosts // 2
    hosts = [f"h{i}" for i in range(num_hosts)]
    s1, s2 = num_hosts, num_hosts + 1
    edges = [(s1, s2)] + [(h, s1 if h < half else s2) for h in range(num_hosts)]
    group = np.array([0] * half + [1] * half)
    return _build("dumbbell", hosts, ["s1", "s2"], edges, group, group)


def fat_tree(k: int = 4) -> Topology:
    """The k-ary fat-tree of Al-Fares et al. (Iroko uses k = 4: 16 hosts, 20 switches).

    ``k`` pods of ``k/2`` edge and ``k/2`` aggregation switches, ``(k/2)^2`` core switches,
    ``k/2`` hosts per edge switch. Aggregation switch ``i`` of every pod connects to core
    switches ``i*k/2 ... i*k/2 + k/2 - 1``.
    """
    if k < 2 or k % 2:
        raise ValueError(f"k={k!r} must be an even number >= 2")
    half = k // 2
    num_hosts = k**3 // 4
    hosts = [f"h{i}" for i in range(num_hosts)]
    core = [f"c{i}" for i in range(half * half)]
    agg = [f"a{i}" for i in range(k * half)]
    edge = [f"e{i}" for i in range(k * half)]
    core0, agg0, edge0 = num_hosts, num_hosts + len(core), num_hosts + len(core) + len(agg)
    edges = []
    for h in range(num_hosts):
        edges.append((h, edge0 + h // half))
    for pod in range(k):
        for e in range(half):
            for a in range(half):
                edges.append((edge0 + pod * half + e, agg0 + pod * half + a))
        for a in range(half):
            for c in range(half):
                edges.append((agg0 + pod * half + a, core0 + a * half + c))
    host_edge = np.arange(num_hosts) // half
    host_pod = host_edge // half
    return _build("fat_tree", hosts, core + agg + edge, edges, host_edge, host_pod)


def choose_paths(topo: Topology, flows: np.ndarray, salt: int) -> list[tuple[int, ...]]:
    """ECMP: each flow takes one of its pair's equal-cost paths by a deterministic hash.

    The hash covers ``(salt, src, dst, flow index)`` like a switch hashing a 5-tuple, so two
    flows between the same pair may diverge. ``blake2b`` is stable across processes (Python's
    ``hash`` is not).

    Args:
        flows: ``(F, 2)`` ``(src, dst)`` host pairs.
        salt: per-episode seed of the hash.
    Returns:
        ``F`` paths as tuples of link ids.
    """
    chosen = []
    for i, (src, dst) in enumerate(flows.tolist()):
        options = topo.paths[(src, dst)]
        digest = hashlib.blake2b(f"{salt}:{src}:{dst}:{i}".encode(), digest_size=8).digest()
        chosen.append(options[int.from_bytes(digest, "little") % len(options)])
    return chosen


def routing_matrix(paths: Sequence[Sequence[int]], num_links: int) -> np.ndarray:
    """``(F, L)`` float 0/1 matrix: ``R[f, l] = 1`` when flow ``f`` crosses link ``l``."""
    matrix = np.zeros((len(paths), num_links))
    for f, path in enumerate(paths):
        matrix[f, list(path)] = 1.0
    return matrix


def _build(
    name: str,
    hosts: list[str],
    switches: list[str],
    edges: list[tuple[int, int]],
    host_edge: np.ndarray,
    host_pod: np.ndarray,
) -> Topology:
    num_hosts = len(hosts)
    num_nodes = num_hosts + len(switches)
    directed = [(u, v) for u, v in edges] + [(v, u) for u, v in edges]
    neighbours: list[list[int]] = [[] for _ in range(num_nodes)]
    raw_id = {}
    for i, (u, v) in enumerate(directed):
        neighbours[u].append(v)
        raw_id[(u, v)] = i
    node_paths = {
        (s, d): path_list
        for s in range(num_hosts)
        for d, path_list in _shortest_paths_from(s, neighbours, num_hosts).items()
    }
    raw_paths = {
        pair: [tuple(raw_id[(p[j], p[j + 1])] for j in range(len(p) - 1)) for p in plist]
        for pair, plist in node_paths.items()
    }
    is_port = np.array([u >= num_hosts for u, _ in directed])
    raw_level = _port_levels(raw_paths, is_port)
    ports = sorted(np.flatnonzero(is_port).tolist(), key=lambda i: (raw_level[i], i))
    uplinks = [raw_id[(h, neighbours[h][0])] for h in range(num_hosts)]
    order = ports + uplinks
    new_id = {old: new for new, old in enumerate(order)}
    src = np.array([directed[old][0] for old in order])
    dst = np.array([directed[old][1] for old in order])
    reverse = np.array([new_id[raw_id[(directed[old][1], directed[old][0])]] for old in order])
    paths = {
        pair: tuple(tuple(new_id[link] for link in path) for path in plist)
        for pair, plist in raw_paths.items()
    }
    return Topology(
        name=name,
        node_names=tuple(hosts + switches),
        num_hosts=num_hosts,
        link_src=src,
        link_dst=dst,
        reverse=reverse,
        num_ports=len(ports),
        port_level=np.array([raw_level[i] for i in ports]),
        host_edge=np.asarray(host_edge),
        host_pod=np.asarray(host_pod),
        paths=paths,
    )


def _shortest_paths_from(
    src: int, neighbours: list[list[int]], num_hosts: int
) -> dict[int, list[tuple[int, ...]]]:
    """All shortest node paths from host ``src`` to every other host (BFS, hosts never transit)."""
    dist = {src: 0}
    parents: dict[int, list[int]] = {src: []}
    queue = deque([src])
    while queue:
        u = queue.popleft()
        if u < num_hosts and u != src:
            continue
        for v in neighbours[u]:
            if v not in dist:
                dist[v] = dist[u] + 1
                parents[v] = [u]
                queue.append(v)
            elif dist[v] == dist[u] + 1:
                parents[v].append(u)

    def unroll(node: int) -> list[tuple[int, ...]]:
        if node == src:
            return [(src,)]
        return [p + (node,) for parent in parents[node] for p in unroll(parent)]

    return {d: sorted(unroll(d)) for d in range(num_hosts) if d != src and d in dist}


def _port_levels(paths: dict, is_port: np.ndarray) -> np.ndarray:
    """Longest-path layering of the port graph (port -> next port on some path)."""
    pairs = {
        (a, b)
        for plist in paths.values()
        for path in plist
        for a, b in zip([p for p in path if is_port[p]], [p for p in path if is_port[p]][1:])
    }
    level = np.zeros(len(is_port), dtype=np.int64)
    for _ in range(len(is_port) + 1):
        changed = False
        for a, b in pairs:
            if level[b] <= level[a]:
                level[b] = level[a] + 1
                changed = True
        if not changed:
            return level
    raise RuntimeError("the port graph has a cycle: paths cannot be processed level by level")
