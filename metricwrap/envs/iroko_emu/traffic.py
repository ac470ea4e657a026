"""Greedy UDP senders and receivers inside the namespaces, with kernel timestamps.

Each flow is one connected UDP socket in its source host's namespace and one bound socket in
its destination's, on ports of its own. A sender thread per flow — all in one forked process
— sends MTU-sized datagrams
(1472 bytes of payload: 1514-byte frames) as fast as its socket lets it: the socket blocks
while its buffer is full, so the host's tbf — the rate the controller set — paces the flow.
Each datagram carries ``(episode, seq)``.

Delay is measured by the kernel, not by Python: the sender socket asks for a software
transmit timestamp (``SO_TIMESTAMPING``: taken when the host's veth transmits the packet,
i.e. after the host's own queue), the receiver for an arrival timestamp
(``SO_TIMESTAMPNS``). Per packet, delay = arrival − transmit: the time spent in switch
queues. A small socket buffer would starve the host's tbf (the thread cannot refill it in
time), a large one queues at the host; with transmit timestamps the host queue does not
count, so the buffer is large (1 MiB) and senders stay greedy through scheduling hiccups.

``collect(boundary_ns)`` drains both sockets of every flow (no per-packet work happens in
Python between collections, apart from the send loop) and counts, per flow, the packets that
left the host / arrived up to ``boundary_ns``; later ones wait for the next collection.
Drops are the gaps in the sequence numbers at the receiver (one path, FIFO queues: packets
arrive in order), counted when the next packet arrives.

A ``kick(host)`` writes one 60-byte Ethernet frame of an unused EtherType on the host's
interface (``AF_PACKET``): enqueuing it makes the host's tbf look at its bucket again (see
``network``). The first switch discards it; it never reaches a switch queue.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import select
import signal
import socket
import struct
import threading
from dataclasses import dataclass

import numpy as np

from metricwrap.envs.iroko_emu.fabric import FRAME_BYTES, Fabric, iface_name
from metricwrap.envs.iroko_emu.netns import entered

PAYLOAD_BYTES = FRAME_BYTES - 14 - 20 - 8  # Ethernet, IPv4, UDP headers
SOCKET_BUFFER = 1 << 20
RECEIVE_BUFFER = 1 << 24
SO_SNDBUFFORCE = 32  # as root: past net.core.wmem_max
SO_RCVBUFFORCE = 33
SO_TIMESTAMPING = 37
SO_TIMESTAMPNS = 35
SOF_TX_SOFTWARE = 1 << 1
SOF_SOFTWARE = 1 << 4
SOF_OPT_ID = 1 << 7
SOF_OPT_TSONLY = 1 << 11
IP_RECVERR = 11
PR_SET_PDEATHSIG = 1
ETH_P_KICK = 0x88B5  # IEEE local experimental EtherType: no protocol handler takes it
_HEADER = struct.Struct("<IQ")  # episode, sequence number
_TIMESPEC = struct.Struct("<qq")
_EXT_ERR = struct.Struct("<IBBBBII")  # sock_extended_err


def _send_loop(sock: socket.socket, episode: int) -> None:
    """Send numbered MTU-sized datagrams until killed (in the sender process)."""
    buffer = bytearray(PAYLOAD_BYTES)
    seq = 0
    while True:
        _HEADER.pack_into(buffer, 0, episode, seq)
        try:
            sock.send(buffer)
        except BlockingIOError:  # the send timeout: the buffer is still full
            continue
        seq += 1


@dataclass
class FlowCounts:
    """Per-flow counts of one collection, ``(F,)`` each (bytes; delay in byte·seconds)."""

    sent: np.ndarray
    delivered: np.ndarray
    delay: np.ndarray
    dropped: np.ndarray


class _Flow:
    def __init__(self, index: int):
        self.index = index
        self.tx_ns = np.zeros(4096, dtype=np.int64)  # transmit stamp by sequence number
        self.tx_seen = 0  # stamps read so far (ids 0 .. tx_seen - 1)
        self.sent_upto = 0  # packets already counted as sent
        self.rx_seq: list[int] = []  # arrivals not yet counted
        self.rx_ns: list[int] = []
        self.next_seq = 0

    def store_tx(self, seq: int, ns: int) -> None:
        if seq >= len(self.tx_ns):
            grown = np.zeros(max(2 * len(self.tx_ns), seq + 1), dtype=np.int64)
            grown[: len(self.tx_ns)] = self.tx_ns
            self.tx_ns = grown
        self.tx_ns[seq] = ns
        self.tx_seen = max(self.tx_seen, seq + 1)


class Traffic:
    """The flows of one episode: sockets, sender threads, collection. ``stop()`` ends it.

    Args:
        fabric: the built network.
        flows: ``(F, 2)`` host pairs.
        sports, dports: ``(F,)`` UDP ports of each flow.
        episode: stamped into every datagram; a receiver ignores other episodes' packets.
    """

    def __init__(
        self,
        fabric: Fabric,
        flows: np.ndarray,
        sports: np.ndarray,
        dports: np.ndarray,
        episode: int,
    ):
        self.fabric, self.flows, self.episode = fabric, flows, episode
        self._sender_pid: int | None = None
        self._flows = [_Flow(f) for f in range(len(flows))]
        self._send: list[socket.socket] = []
        self._recv: list[socket.socket] = []
        self._kick: dict[int, socket.socket] = {}
        try:
            for f, (src, dst) in enumerate(flows.tolist()):
                self._recv.append(self._receiver(dst, int(dports[f])))
                self._send.append(self._sender(src, dst, int(sports[f]), int(dports[f])))
            for src in sorted(set(flows[:, 0].tolist())):
                self._kick[src] = self._kicker(src)
        except BaseException:
            self.stop()
            raise

    # Sockets, each opened inside its host's namespace ----------------------------------
    def _receiver(self, host: int, port: int) -> socket.socket:
        with entered(self.fabric.node_ns[host]):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RECEIVE_BUFFER)
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        sock.bind((self.fabric.host_addr[host], port))
        sock.setblocking(False)
        return sock

    def _sender(self, src: int, dst: int, sport: int, dport: int) -> socket.socket:
        with entered(self.fabric.node_ns[src]):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, SO_SNDBUFFORCE, SOCKET_BUFFER)
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RECEIVE_BUFFER)  # error queue
        flags = SOF_TX_SOFTWARE | SOF_SOFTWARE | SOF_OPT_ID | SOF_OPT_TSONLY
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPING, flags)
        # A blocking socket with a kernel send timeout: the thread wakes to check for stop.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, struct.pack("ll", 0, 200_000))
        sock.bind((self.fabric.host_addr[src], sport))
        sock.connect((self.fabric.host_addr[dst], dport))
        return sock

    def _kicker(self, host: int) -> socket.socket:
        with entered(self.fabric.node_ns[host]):
            sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_KICK))
        up = self.fabric.topo.num_ports + host
        sock.bind((iface_name(self.fabric.topo.node_names[self.fabric.topo.link_dst[up]]), 0))
        sock.setblocking(False)
        return sock

    # Running ---------------------------------------------------------------------------
    def start(self, timeout_s: float = 30.0) -> None:
        """Fork the sender process: one greedy thread per flow on the inherited sockets.

        A process of its own, so that the senders' thousands of wake-ups per second never
        compete with the env (and the agent) for this interpreter's lock. It dies with us
        (``PR_SET_PDEATHSIG``), and ``stop()`` kills it. Returns once every sender thread
        runs: a fork of a large interpreter (torch, simulators) under load can take ~1 s to
        get going, and an episode's first interval must not start before its traffic.
        The child never collects garbage: its cycle collector would touch every inherited
        object, copying the parent's pages, while it only ever runs the send loops.
        """
        parent = os.getpid()
        ready_r, ready_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns into the caller's code
            try:
                gc.disable()
                os.close(ready_r)
                ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
                if os.getppid() != parent:
                    os._exit(0)
                for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
                    signal.signal(signum, signal.SIG_DFL)
                threads = [
                    threading.Thread(target=_send_loop, args=(sock, self.episode), daemon=True)
                    for sock in self._send
                ]
                for thread in threads:
                    thread.start()
                os.write(ready_w, b"1")
                os.close(ready_w)
                for thread in threads:
                    thread.join()
            finally:
                os._exit(0)
        self._sender_pid = pid
        os.close(ready_w)
        try:
            ready, _, _ = select.select([ready_r], [], [], timeout_s)
            if not ready or os.read(ready_r, 1) != b"1":
                self.stop()
                raise RuntimeError(f"the sender process did not start within {timeout_s:g} s")
        finally:
            os.close(ready_r)

    def kick(self, host: int) -> None:
        """Enqueue one throw-away frame on host ``host``'s interface (see module doc)."""
        frame = b"\xff" * 6 + b"\x02" + b"\x00" * 5 + struct.pack("!H", ETH_P_KICK) + bytes(46)
        with contextlib.suppress(BlockingIOError):
            self._kick[host].send(frame)

    def collect(self, boundary_ns: int) -> FlowCounts:
        """Per-flow bytes sent, delivered, dropped and delay up to ``boundary_ns``."""
        num = len(self._flows)
        counts = FlowCounts(np.zeros(num), np.zeros(num), np.zeros(num), np.zeros(num))
        for flow, send, recv in zip(self._flows, self._send, self._recv):
            self._drain_arrivals(flow, recv)
            self._drain_stamps(flow, send)  # after arrivals: every arrival's stamp is in
            end = flow.sent_upto
            stamps = flow.tx_ns[flow.sent_upto : flow.tx_seen]
            end += int(np.searchsorted(stamps, boundary_ns, side="right"))
            counts.sent[flow.index] = (end - flow.sent_upto) * FRAME_BYTES
            flow.sent_upto = end

            seq = np.asarray(flow.rx_seq, dtype=np.int64)
            rx = np.asarray(flow.rx_ns, dtype=np.int64)
            now = rx <= boundary_ns
            seq_now = seq[now]
            flow.rx_seq, flow.rx_ns = seq[~now].tolist(), rx[~now].tolist()
            if len(seq_now):
                # delay = arrival − transmit (ns -> s), per packet; bytes · s summed
                wait = (rx[now] - flow.tx_ns[seq_now]) * 1e-9
                counts.delivered[flow.index] = len(seq_now) * FRAME_BYTES
                counts.delay[flow.index] = float(wait.sum()) * FRAME_BYTES
                gaps = int(seq_now[-1] + 1 - flow.next_seq) - len(seq_now)
                counts.dropped[flow.index] = gaps * FRAME_BYTES
                flow.next_seq = int(seq_now[-1]) + 1
        return counts

    def _drain_arrivals(self, flow: _Flow, sock: socket.socket) -> None:
        episode = self.episode
        while True:
            try:
                data, ancillary, _, _ = sock.recvmsg(_HEADER.size, 64)
            except BlockingIOError:
                return
            if len(data) < _HEADER.size:
                continue
            ep, seq = _HEADER.unpack_from(data)
            if ep != episode:
                continue  # a straggler of an earlier episode
            for level, kind, value in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack_from(value)
                    flow.rx_seq.append(seq)
                    flow.rx_ns.append(sec * 1_000_000_000 + nsec)

    def _drain_stamps(self, flow: _Flow, sock: socket.socket) -> None:
        while True:
            try:
                _, ancillary, _, _ = sock.recvmsg(0, 256, socket.MSG_ERRQUEUE | socket.MSG_DONTWAIT)
            except BlockingIOError:
                return
            stamp = seq = None
            for level, kind, value in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPING:
                    sec, nsec = _TIMESPEC.unpack_from(value)  # the software stamp comes first
                    stamp = sec * 1_000_000_000 + nsec
                elif level == socket.SOL_IP and kind == IP_RECVERR:
                    seq = _EXT_ERR.unpack_from(value)[6]  # ee_data: the datagram's OPT_ID
            if stamp is not None and seq is not None:
                flow.store_tx(seq, stamp)

    def stop(self) -> None:
        """Kill the sender process and close every socket."""
        if self._sender_pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self._sender_pid, signal.SIGKILL)
            with contextlib.suppress(ChildProcessError):
                os.waitpid(self._sender_pid, 0)
            self._sender_pid = None
        for sock in self._send + self._recv + list(self._kick.values()):
            sock.close()
        self._send, self._recv, self._kick = [], [], {}
