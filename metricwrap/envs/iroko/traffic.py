"""Iroko's traffic patterns as seeded generators of long-lived greedy flows.

Iroko replays traffic files (``dc_gym/inputs/``) in which every flow starts at 0 s, lasts the
whole episode and is as large as possible; we generate the same kinds of matrices from a seed.
A flow is a ``(src, dst)`` host pair; senders are greedy (UDP-like): each host transmits at the
rate its controller allows, split evenly over its flows.

Pattern names (``n`` hosts):

* ``incast`` — host ``i`` sends to host ``i + n/2`` for ``i < n/2``: in the dumbbell every flow
  crosses the one bottleneck (Iroko's ``dumbbell/incast_*`` files).
* ``stride{k}`` — host ``i`` sends to host ``(i + k) mod n`` (Iroko: stride1/2/4/8).
* ``random``, ``random{v}`` — each host sends to a uniformly chosen other host.
* ``random_bij``, ``random{v}_bij`` — a random permutation without fixed points.
* ``random_{m}_flows`` — each host sends to ``m`` distinct random other hosts.
* ``hotspot`` — one random hot host; every other host sends to it (many to one).
* ``stag_prob_{v}_{e}_{p}`` — Hedera's staggered pattern: each host sends one flow, with
  probability ``e/10`` to a host under the same edge switch, ``p/10`` to a host elsewhere in
  its pod, otherwise to another pod (Iroko: stag_prob_{0,1,2}_{2,5}_3). An empty category
  (no pod level in the dumbbell) passes its probability on to the remaining ones.
* ``all_to_all`` (also ``all-to-all``) — every host sends to every other host.

The variant number ``v`` (Iroko's file index) is mixed into the seed, so ``random0`` and
``random1`` differ under the same seed; the deterministic patterns ignore the seed.
"""

from __future__ import annotations

import re

import numpy as np

from metricwrap.envs.iroko.topology import Topology

PATTERN_HELP = (
    "incast, stride{k}, random, random{v}, random_bij, random{v}_bij, random_{m}_flows, "
    "hotspot, stag_prob_{v}_{e}_{p}, all_to_all"
)

_STRIDE = re.compile(r"stride(\d+)")
_RANDOM = re.compile(r"random(\d*)")
_RANDOM_BIJ = re.compile(r"random(\d*)_bij")
_RANDOM_FLOWS = re.compile(r"random_(\d+)_flows")
_STAG = re.compile(r"stag_prob_(\d+)_(\d)_(\d)")


def check_pattern(pattern: str, num_hosts: int) -> None:
    """Raise ``ValueError`` naming ``traffic`` when ``pattern`` is unknown or does not fit."""
    if pattern in ("incast", "hotspot", "all_to_all", "all-to-all"):
        return
    if m := _STRIDE.fullmatch(pattern):
        k = int(m[1])
        if not 0 < k % num_hosts:
            raise ValueError(
                f"traffic={pattern!r}: stride {k} maps hosts onto themselves with "
                f"{num_hosts} hosts; use a stride that is not a multiple of {num_hosts}"
            )
        return
    if _RANDOM.fullmatch(pattern) or _RANDOM_BIJ.fullmatch(pattern):
        return
    if m := _RANDOM_FLOWS.fullmatch(pattern):
        if not 1 <= int(m[1]) <= num_hosts - 1:
            raise ValueError(
                f"traffic={pattern!r}: each host can reach at most {num_hosts - 1} other hosts"
            )
        return
    if m := _STAG.fullmatch(pattern):
        if int(m[2]) + int(m[3]) > 10:
            raise ValueError(
                f"traffic={pattern!r}: edge and pod probabilities {m[2]}/10 + {m[3]}/10 exceed 1"
            )
        return
    raise ValueError(f"traffic={pattern!r} is not known; expected one of {PATTERN_HELP}")


def make_flows(pattern: str, topo: Topology, seed: int) -> np.ndarray:
    """Flows of ``pattern`` on ``topo``.

    Returns:
        ``(F, 2)`` int64 ``(src, dst)`` pairs, sorted by source then destination; never
        ``src == dst``.
    """
    n = topo.num_hosts
    check_pattern(pattern, n)
    hosts = np.arange(n)
    if pattern == "incast":
        pairs = np.stack([hosts[: n // 2], hosts[: n // 2] + n // 2], axis=1)
    elif pattern == "hotspot":
        hot = int(np.random.default_rng([seed, 0]).integers(n))
        others = hosts[hosts != hot]
        pairs = np.stack([others, np.full(n - 1, hot)], axis=1)
    elif pattern in ("all_to_all", "all-to-all"):
        src, dst = np.meshgrid(hosts, hosts, indexing="ij")
        keep = src != dst
        pairs = np.stack([src[keep], dst[keep]], axis=1)
    elif m := _STRIDE.fullmatch(pattern):
        pairs = np.stack([hosts, (hosts + int(m[1])) % n], axis=1)
    elif m := _RANDOM_BIJ.fullmatch(pattern):
        pairs = np.stack([hosts, _derangement(n, _rng(seed, m[1]))], axis=1)
    elif m := _RANDOM.fullmatch(pattern):
        pairs = _random_destinations(n, 1, _rng(seed, m[1]))
    elif m := _RANDOM_FLOWS.fullmatch(pattern):
        pairs = _random_destinations(n, int(m[1]), _rng(seed, "0"))
    else:
        m = _STAG.fullmatch(pattern)
        pairs = _staggered(topo, int(m[2]) / 10, int(m[3]) / 10, _rng(seed, m[1]))
    pairs = np.asarray(pairs, dtype=np.int64)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _rng(seed: int, variant: str) -> np.random.Generator:
    return np.random.default_rng([seed, int(variant or 0)])


def _derangement(n: int, rng: np.random.Generator) -> np.ndarray:
    """A uniform random permutation with no fixed point (rejection: about e tries)."""
    while True:
        perm = rng.permutation(n)
        if np.all(perm != np.arange(n)):
            return perm


def _random_destinations(n: int, m: int, rng: np.random.Generator) -> np.ndarray:
    """Each host to ``m`` distinct other hosts, uniformly: ``(n * m, 2)``."""
    pairs = []
    for src in range(n):
        others = np.delete(np.arange(n), src)
        pairs += [(src, int(dst)) for dst in rng.choice(others, size=m, replace=False)]
    return np.array(pairs)


def _staggered(topo: Topology, p_edge: float, p_pod: float, rng: np.random.Generator) -> np.ndarray:
    """One flow per host: same edge w.p. ``p_edge``, same pod w.p. ``p_pod``, else elsewhere."""
    pairs = []
    for src in range(topo.num_hosts):
        same_edge = topo.host_edge == topo.host_edge[src]
        same_pod = topo.host_pod == topo.host_pod[src]
        not_src = np.arange(topo.num_hosts) != src
        groups = [same_edge & not_src, same_pod & ~same_edge, ~same_pod]
        weights = np.array([p_edge, p_pod, 1.0 - p_edge - p_pod])
        weights *= np.array([g.any() for g in groups])
        if weights.sum() == 0.0:
            weights = np.array([g.any() for g in groups], dtype=float)
        group = groups[rng.choice(3, p=weights / weights.sum())]
        pairs.append((src, int(rng.choice(np.flatnonzero(group)))))
    return np.array(pairs)
