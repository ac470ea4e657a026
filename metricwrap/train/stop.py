"""Stopping a run when asked: SIGINT (Ctrl-C) or SIGTERM (a scheduler's pre-emption).

The first signal asks the run to stop at the end of the iteration in progress: the loop saves
a checkpoint there, logs how to continue, releases the run directory and exits with 128 + the
signal's number (130, 143) — nothing trained is lost. A second signal stops at once
(KeyboardInterrupt; the run resumes from its last checkpoint). Outside the main thread (a
sweep's worker) signals are the host's to handle and nothing is installed.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

from ..errors import UserError

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Stopped(UserError):
    """The run stopped on a signal, its checkpoint saved; the exit status is 128 + signal."""

    def __init__(self, signum: int, message: str):
        super().__init__(message)
        self.exit_code = 128 + signum


class StopRequest:
    """While entered, :attr:`signum` holds the first SIGINT or SIGTERM received (None: none).

    Example:
        >>> import os
        >>> with StopRequest(say=print) as stop:
        ...     os.kill(os.getpid(), signal.SIGTERM)
        ...     stop.name
        stopping after this iteration's checkpoint (SIGTERM); a second signal stops at once
        'SIGTERM'
    """

    def __init__(self, say: Any = None):
        self.signum: int | None = None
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

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt  # asked twice: at once
        if self.signum is None:
            self.signum = signum
            self._say(
                f"stopping after this iteration's checkpoint ({self.name}); a second signal "
                "stops at once"
            )
