"""Can this machine run the emulation? Say what is missing, in one line, before touching it.

Needed: Linux; pyroute2 (``pip install 'metricwrap[emu]'``); root, or the capabilities
CAP_NET_ADMIN (links, routes, queues) and CAP_SYS_ADMIN (namespaces are created with
``unshare`` and bind mounts); the ``ip`` command (iproute2; ``routing`` asks the kernel's
ECMP choice with it); a kernel that creates network namespaces and tbf queues — probed by
creating a throw-away namespace with a tbf on its loopback, never in the host's namespace.
The ``tc`` command is not needed: queues are set over netlink.
"""

from __future__ import annotations

import functools
import os
import shutil
import sys

from metricwrap.errors import UserError

CAP_NET_ADMIN, CAP_SYS_ADMIN = 12, 21


class EmulationUnavailable(UserError):
    """This machine cannot run ``metricwrap/IrokoEmu-v0``; the message says why."""


def _capabilities() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("CapEff:"):
                return int(line.split()[1], 16)
    return 0


def missing() -> list[str]:
    """What this process lacks to run the emulation (empty: nothing).

    Example:
        >>> isinstance(missing(), list)
        True
    """
    if not sys.platform.startswith("linux"):
        return [f"Linux network namespaces (this is {sys.platform})"]
    lacks = []
    try:
        import pyroute2  # noqa: F401
    except ImportError:
        lacks.append("pyroute2 (pip install 'metricwrap[emu]')")
    caps = _capabilities()
    if os.geteuid() != 0 and not (caps >> CAP_NET_ADMIN & 1 and caps >> CAP_SYS_ADMIN & 1):
        lacks.append("root, or CAP_NET_ADMIN and CAP_SYS_ADMIN (run as root)")
    if shutil.which("ip") is None:
        lacks.append("the `ip` command (apt-get install iproute2)")
    if not lacks:
        kernel = _probe_kernel()
        if kernel:
            lacks.append(kernel)
    return lacks


def _probe_kernel() -> str | None:
    """Create a namespace with a tbf on its loopback, remove it; the failure if any."""
    from pyroute2 import IPRoute

    from metricwrap.envs.iroko_emu.netns import NamespaceSet, new_prefix

    probe = NamespaceSet(new_prefix())
    try:
        try:
            name = probe.create("probe")
        except OSError as error:
            return f"a network namespace ({error})"
        with IPRoute(netns=name, flags=0) as ipr:
            lo = ipr.link_lookup(ifname="lo")[0]
            ipr.link("set", index=lo, state="up")
            try:
                ipr.tc("add", "tbf", lo, handle="1:", rate="10mbit", burst=3028, limit=400000)
            except Exception as error:  # NetlinkError: the kernel refused the qdisc
                return f"the kernel's tbf queue (sch_tbf: {error})"
    finally:
        probe.remove()
    return None


@functools.cache
def _cached() -> tuple[str, ...]:
    return tuple(missing())


def require() -> None:
    """Raise ``EmulationUnavailable`` naming everything missing (checked once per process)."""
    lacks = _cached()
    if lacks:
        raise EmulationUnavailable(
            "metricwrap/IrokoEmu-v0 needs " + "; ".join(lacks) + ". The fluid simulation "
            "metricwrap/Iroko-v0 runs anywhere."
        )
