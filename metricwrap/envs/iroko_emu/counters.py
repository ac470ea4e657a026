"""The kernel's counters of every switch port, read over netlink.

Each switch port's tbf keeps, since it was added, the bytes it transmitted, the packets it
dropped (tail drop: a frame that does not fit the byte FIFO) and its backlog now. One
``RTM_GETQDISC`` dump per switch namespace reads all of its ports. The dump is sent and parsed
here, on a raw netlink socket opened inside each namespace, reading only the two statistics
records needed: pyroute2 decodes every attribute of every qdisc, which took 30–60 ms for the
fat-tree's 20 switches on a loaded 2-core machine (a third to a half of an interval); this
takes a few.
"""

from __future__ import annotations

import socket
import struct
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from metricwrap.envs.iroko_emu.fabric import FRAME_BYTES, Fabric
from metricwrap.envs.iroko_emu.netns import entered

TC_H_ROOT = 0xFFFFFFFF
NETLINK_ROUTE = 0
RTM_NEWQDISC, RTM_GETQDISC = 36, 38
NLMSG_ERROR, NLMSG_DONE = 2, 3
NLM_F_REQUEST, NLM_F_DUMP = 0x1, 0x300
TCA_STATS2 = 7
TCA_STATS_BASIC, TCA_STATS_QUEUE = 1, 3
_NLMSG = struct.Struct("=IHHII")  # len, type, flags, seq, pid
_TCMSG = struct.Struct("=BBHiIII")  # family, pad, pad, ifindex, handle, parent, info
_RTATTR = struct.Struct("=HH")  # len, type
_BASIC = struct.Struct("=QI")  # bytes, packets
_QUEUE = struct.Struct("=IIIII")  # qlen, backlog, drops, requeues, overlimits


@dataclass
class PortSample:
    """Cumulative counters of the ``P`` switch ports at one instant, ``(P,)`` each."""

    sent_bytes: np.ndarray
    dropped_bytes: np.ndarray
    backlog_bytes: np.ndarray


def _attrs(data: bytes, start: int, end: int):
    """``(type, value_start, value_end)`` of each rtattr in ``data[start:end]``."""
    while start + 4 <= end:
        length, kind = _RTATTR.unpack_from(data, start)
        if length < 4:
            return
        yield kind & 0x7FFF, start + 4, start + length
        start += (length + 3) & ~3


def parse_qdisc_dump(data: bytes) -> tuple[dict[int, tuple[int, int, int]], bool]:
    """Root qdiscs' ``ifindex -> (bytes sent, packets dropped, backlog bytes)`` in one
    ``recv`` of a dump, and whether the dump is done."""
    stats, offset, done = {}, 0, False
    while offset + _NLMSG.size <= len(data):
        length, kind, _, _, _ = _NLMSG.unpack_from(data, offset)
        if kind == NLMSG_DONE:
            done = True
        elif kind == NLMSG_ERROR:
            raise OSError(f"netlink error in the qdisc dump: {data[offset : offset + length]!r}")
        elif kind == RTM_NEWQDISC:
            _, _, _, ifindex, _, parent, _ = _TCMSG.unpack_from(data, offset + _NLMSG.size)
            if parent == TC_H_ROOT:
                sent = dropped = backlog = 0
                body = offset + _NLMSG.size + _TCMSG.size
                for akind, a0, a1 in _attrs(data, body, offset + length):
                    if akind != TCA_STATS2:
                        continue
                    for skind, s0, _ in _attrs(data, a0, a1):
                        if skind == TCA_STATS_BASIC:
                            sent = _BASIC.unpack_from(data, s0)[0]
                        elif skind == TCA_STATS_QUEUE:
                            _, backlog, dropped, _, _ = _QUEUE.unpack_from(data, s0)
                stats[ifindex] = (sent, dropped, backlog)
        offset += (length + 3) & ~3
    return stats, done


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
        self._sockets = {}
        for node in self._by_node:
            with entered(fabric.node_ns[node]):
                sock = socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, NETLINK_ROUTE)
            sock.bind((0, 0))
            self._sockets[node] = sock
        self._seq = 0

    def _dump(self, node: int) -> dict[int, tuple[int, int, int]]:
        sock = self._sockets[node]
        self._seq += 1
        request = _TCMSG.pack(socket.AF_UNSPEC, 0, 0, 0, 0, 0, 0)
        header = _NLMSG.pack(
            _NLMSG.size + len(request), RTM_GETQDISC, NLM_F_REQUEST | NLM_F_DUMP, self._seq, 0
        )
        sock.send(header + request)
        stats, done = {}, False
        while not done:
            part, done = parse_qdisc_dump(sock.recv(1 << 16))
            stats.update(part)
        return stats

    def read(self) -> PortSample:
        num = self.fabric.topo.num_ports
        sample = PortSample(np.zeros(num), np.zeros(num), np.zeros(num))
        for node, ports in self._by_node.items():
            stats = self._dump(node)
            for port, index in ports:
                sent, dropped, backlog = stats[index]
                sample.sent_bytes[port] = sent
                sample.dropped_bytes[port] = dropped * FRAME_BYTES
                sample.backlog_bytes[port] = backlog
        return sample

    def close(self) -> None:
        for sock in self._sockets.values():
            sock.close()
        self._sockets = {}
