"""Network namespaces owned by one emulated network: names, entering, clean-up, the sweep.

Every namespace the emulation creates is named ``mwemu-{pid}-{n}-{node}``: ``mwemu-`` marks it
as ours, ``{pid}`` is the process that owns it and ``{n}`` counts the networks that process
built, so two envs (in one process or in several) never share a name. The namespaces are
bind-mounted under ``/var/run/netns`` exactly like ``ip netns add`` does, so ``ip netns list``
shows them and ``ip netns del`` removes them.

Clean-up, three layers deep:

* ``NamespaceSet.remove()`` (the env's ``close``) deletes every namespace of the set; deleting
  a namespace destroys its interfaces, and so both ends of every veth pair.
* The set registers itself for ``atexit`` and for ``SIGTERM`` / ``SIGHUP`` (whose default
  action would skip ``atexit``); ``SIGINT`` raises ``KeyboardInterrupt``, which ``atexit``
  covers.
* ``sweep()`` removes namespaces left by a process that no longer runs (``SIGKILL`` leaves
  them behind: nothing runs in a killed process). Every new network runs it first.

Python 3.11 has no ``os.setns``: ``entered(name)`` calls ``setns(2)`` through ctypes on the
calling thread only (a namespace is a per-thread property) and always returns the thread to
the namespace it came from. Sockets and ``/proc/sys/net`` files opened inside keep belonging
to the namespace they were opened in.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import re
import signal
import threading
from collections.abc import Iterator

BASE = "mwemu-"
NETNS_DIR = "/var/run/netns"  # where `ip netns` and pyroute2 keep them
CLONE_NEWNET = 0x40000000
_NAME = re.compile(rf"{BASE}(\d+)-(\d+)-(.+)")
_counter = iter(range(1 << 30))
_live: set[NamespaceSet] = set()  # strong: a set is dropped only by its remove()
_handlers_installed = False
_lock = threading.Lock()


def new_prefix(pid: int | None = None) -> str:
    """A name prefix no other network of any process has: ``mwemu-{pid}-{n}-``.

    Example:
        >>> new_prefix(pid=42).startswith("mwemu-42-")
        True
    """
    return f"{BASE}{os.getpid() if pid is None else pid}-{next(_counter)}-"


def owner_pid(name: str) -> int | None:
    """The pid encoded in one of our namespace names, ``None`` for any other name.

    Example:
        >>> owner_pid("mwemu-42-0-s1"), owner_pid("mynet")
        (42, None)
    """
    m = _NAME.fullmatch(name)
    return int(m[1]) if m else None


def list_namespaces(prefix: str = BASE) -> list[str]:
    """Names under ``/var/run/netns`` starting with ``prefix`` (sorted)."""
    try:
        return sorted(n for n in os.listdir(NETNS_DIR) if n.startswith(prefix))
    except FileNotFoundError:
        return []


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def _setns(fd: int) -> None:
    if _libc().setns(fd, CLONE_NEWNET) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, f"setns failed: {os.strerror(errno)}")


@contextlib.contextmanager
def entered(name: str) -> Iterator[None]:
    """Run the block with the calling thread inside namespace ``name``; always come back."""
    home = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
    target = os.open(os.path.join(NETNS_DIR, name), os.O_RDONLY)
    try:
        _setns(target)
        try:
            yield
        finally:
            _setns(home)
    finally:
        os.close(target)
        os.close(home)


def write_sysctl(name: str, key: str, value: int | str) -> None:
    """``sysctl -w key=value`` inside namespace ``name`` (``key`` as ``net.ipv4.ip_forward``)."""
    path = "/proc/sys/" + key.replace(".", "/")
    with entered(name), open(path, "w") as f:
        f.write(str(value))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_namespace(name: str) -> None:
    """``ip netns del name``: unmount and unlink; a missing namespace is not an error."""
    from pyroute2 import netns

    with contextlib.suppress(FileNotFoundError):
        netns.remove(name)


def sweep(prefix: str = BASE) -> list[str]:
    """Remove our namespaces whose owning process is gone; return the names removed.

    Namespaces of a running process (this one included) are left alone.
    """
    removed = []
    for name in list_namespaces(prefix):
        pid = owner_pid(name)
        if pid is not None and pid != os.getpid() and not _alive(pid):
            remove_namespace(name)
            removed.append(name)
    return removed


class NamespaceSet:
    """The namespaces of one emulated network, removed on ``remove()``, exit or signal.

    Args:
        prefix: from ``new_prefix()``; every namespace is ``prefix + node``.
    """

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.owner = os.getpid()
        self.names: list[str] = []
        with _lock:
            _live.add(self)
        _install_handlers()

    def name(self, node: str) -> str:
        return self.prefix + node

    def create(self, node: str) -> str:
        """Create ``prefix + node`` (like ``ip netns add``) and return its name."""
        from pyroute2 import netns

        name = self.name(node)
        self.names.append(name)  # first: a half-made namespace is removed with the rest
        netns.create(name)
        return name

    def remove(self) -> None:
        """Delete every namespace of the set (idempotent; only in the process that made it).

        A forked child (pyroute2 forks helpers; multiprocessing forks workers) inherits the set
        and the ``atexit`` hook: it must not delete its parent's network when it exits.
        """
        if os.getpid() != self.owner:
            return
        while self.names:
            remove_namespace(self.names.pop())
        with _lock:
            _live.discard(self)


def remove_all_live() -> None:
    """Remove the namespaces of every set this process still holds (atexit, signals)."""
    with _lock:
        sets = list(_live)
    for s in sets:
        with contextlib.suppress(Exception):
            s.remove()


def _on_signal(signum, frame, previous=None):
    remove_all_live()
    if callable(previous):
        previous(signum, frame)
    else:  # SIG_DFL: die of the same signal, as the process would have without us
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)


def _install_handlers() -> None:
    global _handlers_installed
    if _handlers_installed:
        return
    _handlers_installed = True
    atexit.register(remove_all_live)
    if threading.current_thread() is not threading.main_thread():
        return  # signal handlers can only be set from the main thread; atexit still runs
    for signum in (signal.SIGTERM, signal.SIGHUP):
        previous = signal.getsignal(signum)
        if previous is signal.SIG_IGN:
            continue
        prev = previous if callable(previous) else None
        signal.signal(signum, lambda s, f, p=prev: _on_signal(s, f, p))
