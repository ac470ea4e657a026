"""The kernel's counters of every switch port, read over netlink.

Each switch port's tbf keeps, since it was added, the bytes it transmitted, the packets it
dropped (tail drop: a frame that does not fit the byte FIFO) and its backlog now. One
``RTM_GETQDISC`` dump per switch namespace reads all of its ports (about 0.5 ms each, so
20 ms for the fat-tree's 20 switches out of a 100 ms interval).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from metricwrap.envs.iroko_emu.fabric import FRAME_BYTES, Fabric

TC_H_ROOT = 0xFFFFFFFF


@dataclass
class PortSample:
    """Cumulative counters of the ``P`` switch ports at one instant, ``(P,)`` each."""

    sent_bytes: np.ndarray
    dropped_bytes: np.ndarray
    backlog_bytes: np.ndarray


class PortCounters:
    """Reads ``PortSample``s of a fabric's switch ports.

    Drops are counted in packets by the kernel; every data frame is ``FRAME_BYTES`` long, so
    dropped bytes = dropped packets × ``FRAME_BYTES``.
    """

    def __init__(self, fabric: Fabric):
        self.fabric = fabric
        topo = fabric.topo
        self._by_node: dict[int, list[tuple[int, int]]] = defaultdict(list)
        for port in range(topo.num_ports):
            self._by_node[int(topo.link_src[port])].append((port, int(fabric.ifindex[port])))

    def read(self) -> PortSample:
        num = self.fabric.topo.num_ports
        sample = PortSample(np.zeros(num), np.zeros(num), np.zeros(num))
        for node, ports in self._by_node.items():
            stats = {}
            for msg in self.fabric.ipr[node].get_qdiscs():
                if msg["parent"] == TC_H_ROOT:
                    stats[msg["index"]] = msg.get_attr("TCA_STATS2")
            for port, index in ports:
                s2 = stats[index]
                basic, queue = s2.get_attr("TCA_STATS_BASIC"), s2.get_attr("TCA_STATS_QUEUE")
                sample.sent_bytes[port] = basic["bytes"]
                sample.dropped_bytes[port] = queue["drops"] * FRAME_BYTES
                sample.backlog_bytes[port] = queue["backlog"]
        return sample
