"""Stopping a run when asked: SIGINT (Ctrl-C) or SIGTERM (a scheduler's pre-emption).

The first signal asks the run to stop at the end of the iteration in progress: the loop saves
a checkpoint there, logs how to continue, releases the run directory and exits with 128 + the
signal's number (130, 143) — nothing trained is lost. A second signal stops at once
(KeyboardInterrupt; the run resumes from its last checkpoint).

Outside the main thread (a sweep's trial, which Ray runs in a thread of its worker) signals
are the host's to handle and nothing is installed: there the request is a *flag file* that
the sweep's driver writes when it is signalled (:class:`SweepStop`), read once an iteration —
the trial then stops the same way, at its next checkpoint.
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any

from ..errors import UserError

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Stopped(UserError):
    """The run stopped on a signal, its checkpoint saved; the exit status is 128 + signal."""

    def __init__(self, signum: int, message: str):
        super().__init__(message)
        self.exit_code = 128 + signum


class StopRequest:
    """While entered, :meth:`asked` gives the first SIGINT or SIGTERM received (None: none),
    or the signal a driver wrote to ``flag`` (a file) for this run to stop on.

    Example:
        >>> import os
        >>> with StopRequest(say=print) as stop:
        ...     os.kill(os.getpid(), signal.SIGTERM)
        ...     stop.name
        stopping after this iteration's checkpoint (SIGTERM); a second signal stops at once
        'SIGTERM'

        A flag file asks as a signal does (a sweep's trial, where signals are the driver's):

        >>> import tempfile
        >>> flag = Path(tempfile.mkdtemp()) / "stop"
        >>> stop = StopRequest(say=print, flag=flag)
        >>> stop.asked() is None
        True
        >>> _ = flag.write_text("2")  # what SweepStop writes on SIGINT
        >>> stop.asked(), stop.name
        (2, 'SIGINT')
    """

    def __init__(self, say: Any = None, flag: str | Path | None = None):
        self.signum: int | None = None
        self.flag = None if flag is None else Path(flag)
        self._say = say or (lambda line: print(line, file=sys.stderr, flush=True))
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in SIGNALS}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    def asked(self) -> int | None:
        """The signal to stop on, or None; a flag file is read here (one stat a call)."""
        if self.signum is None and self.flag is not None and self.flag.exists():
            self.signum = read_flag(self.flag)
        return self.signum

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt  # asked twice: at once
        self.signum = signum
        self._first()

    def _first(self) -> None:
        """What the first signal does besides being noted: say so."""
        self._say(
            f"stopping after this iteration's checkpoint ({self.name}); a second signal "
            "stops at once"
        )


class SweepStop(StopRequest):
    """The sweep driver's side: the first SIGINT or SIGTERM writes its number to ``flag``,
    which every running trial reads at the end of its iteration (:meth:`StopRequest.asked`)
    and stops there, its checkpoint saved; trials not started yet do not start. A second
    signal stops the driver at once (KeyboardInterrupt; Ray's workers go with it, each trial
    keeping its last checkpoint). The flag is removed on exit, so ``--resume`` runs on."""

    def __init__(self, flag: str | Path, say: Any = None):
        super().__init__(say, flag)
        assert self.flag is not None
        self.flag.unlink(missing_ok=True)  # left by a driver killed before its exit

    def __exit__(self, *exc: Any) -> None:
        super().__exit__(*exc)
        assert self.flag is not None
        self.flag.unlink(missing_ok=True)

    def _first(self) -> None:
        assert self.flag is not None
        self.flag.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.flag.with_name(self.flag.name + ".tmp")
        tmp.write_text(str(self.signum))
        tmp.replace(self.flag)  # a trial never reads a half-written flag
        self._say(
            f"stopping the sweep ({self.name}): each running trial stops after its "
            "iteration's checkpoint and no new one starts; a second signal stops at once"
        )


def read_flag(flag: Path) -> int:
    """The signal number a flag file holds (SIGTERM where it holds none: written by hand)."""
    try:
        return int(flag.read_text().strip())
    except (OSError, ValueError):
        return int(signal.SIGTERM)
