"""Change a tbf's rate over a raw netlink socket (what ``tc qdisc change ... tbf`` sends).

pyroute2 builds a 256-entry rate table in Python for every change (about 3 ms on a loaded
machine: 50 ms an interval when AIMD moves all 16 fat-tree hosts); the kernel needs none when
the rate names its link layer, and takes the bucket size directly (``TCA_TBF_BURST``), so a
change is one small message and its acknowledgement.
"""

from __future__ import annotations

import os
import socket
import struct

from metricwrap.envs.iroko_emu.netns import entered

NETLINK_ROUTE = 0
RTM_NEWQDISC = 36
NLMSG_ERROR = 2
NLM_F_REQUEST, NLM_F_ACK = 0x1, 0x4
TC_H_ROOT = 0xFFFFFFFF
ROOT_HANDLE = 0x10000  # "1:"
TCA_KIND, TCA_OPTIONS = 1, 2
TCA_TBF_PARMS, TCA_TBF_BURST = 1, 6
TC_LINKLAYER_ETHERNET = 1
_NLMSG = struct.Struct("=IHHII")
_TCMSG = struct.Struct("=BBHiIII")
_RATESPEC = struct.Struct("=BBHhHI")  # cell_log, linklayer, overhead, cell_align, mpu, rate


def _attr(kind: int, payload: bytes) -> bytes:
    length = 4 + len(payload)
    return struct.pack("=HH", length, kind) + payload + bytes(-length % 4)


def tbf_change_message(ifindex: int, rate_Bps: int, burst: int, limit: int, seq: int) -> bytes:
    """The ``RTM_NEWQDISC`` request changing root tbf ``1:`` of ``ifindex``.

    Example (16 header + 20 tcmsg + 8 kind + 4 options + 40 parameters + 8 burst bytes):
        >>> len(tbf_change_message(2, 1_250_000, 3028, 400_000, seq=1))
        96
    """
    rate = _RATESPEC.pack(0, TC_LINKLAYER_ETHERNET, 0, 0, 0, rate_Bps)
    qopt = rate + bytes(_RATESPEC.size) + struct.pack("=III", limit, 0, 0)  # no peak rate
    options = _attr(TCA_TBF_PARMS, qopt) + _attr(TCA_TBF_BURST, struct.pack("=I", burst))
    body = (
        _TCMSG.pack(socket.AF_UNSPEC, 0, 0, ifindex, ROOT_HANDLE, TC_H_ROOT, 0)
        + _attr(TCA_KIND, b"tbf\0")
        + _attr(TCA_OPTIONS, options)
    )
    flags = NLM_F_REQUEST | NLM_F_ACK
    return _NLMSG.pack(_NLMSG.size + len(body), RTM_NEWQDISC, flags, seq, 0) + body


class TbfRates:
    """Changes root tbfs inside one namespace (a netlink socket opened in it)."""

    def __init__(self, namespace: str):
        with entered(namespace):
            self._sock = socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, NETLINK_ROUTE)
        self._sock.bind((0, 0))
        self._seq = 0

    def change(self, ifindex: int, rate_Bps: float, burst: int, limit: int) -> None:
        """Set the rate (bytes/s, rounded) of the root tbf of ``ifindex``; raise if refused."""
        self._seq += 1
        self._sock.send(tbf_change_message(ifindex, round(rate_Bps), burst, limit, self._seq))
        reply = self._sock.recv(4096)
        _, kind, _, _, _ = _NLMSG.unpack_from(reply)
        code = struct.unpack_from("=i", reply, _NLMSG.size)[0] if kind == NLMSG_ERROR else 0
        if code:
            raise OSError(-code, f"tbf change on ifindex {ifindex}: {os.strerror(-code)}")

    def close(self) -> None:
        self._sock.close()
