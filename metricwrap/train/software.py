"""What code a run ran: metricwrap's version (with its git commit where it runs from a
checkout, and whether that checkout had uncommitted changes), the libraries whose numbers
matter, the CPU. Written to ``run.json`` at a fresh start and to ``log.txt`` at every start and
resume, so that a run that spans two versions of the code says so.

Example:
    >>> info = software()
    >>> sorted(info) == ["cpu", "gymnasium", "metricwrap", "numpy", "python", "torch"]
    True
"""

from __future__ import annotations

import platform
import subprocess
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def software() -> dict[str, str]:
    """Versions of metricwrap (and its source commit), Python, numpy, torch, Gymnasium; the CPU."""

    def of(package: str) -> str:
        try:
            return version(package)
        except PackageNotFoundError:
            return "not installed"

    return {
        "metricwrap": of("metricwrap") + _source_commit(),
        "python": platform.python_version(),
        "numpy": of("numpy"),
        "torch": of("torch"),
        "gymnasium": of("gymnasium"),
        "cpu": cpu_model(),
    }


def describe(info: dict[str, str]) -> str:
    """One line of :func:`software`'s record, for a log.

    Example:
        >>> describe({"metricwrap": "0.1.0", "torch": "2.13.0"})
        'metricwrap 0.1.0, torch 2.13.0'
    """
    return ", ".join(f"{k} {v}" for k, v in info.items())


@cache
def _source_commit() -> str:
    """`` (git <commit>[, uncommitted changes])`` where the package runs from a git checkout
    (an editable install), else empty; the measured code is the package's folders
    (``metricwrap/`` and, beside it in a checkout, ``metrics/`` and ``agents/``, which install
    as ``metricwrap.metrics`` and ``metricwrap.agents``)."""
    here = Path(__file__).resolve().parents[1]
    folders = ["."] + [f"../{n}" for n in ("metrics", "agents") if (here.parent / n).is_dir()]

    def git(*args: str) -> str:
        try:
            done = subprocess.run(
                ["git", "-C", str(here), *args], capture_output=True, text=True, timeout=5
            )
        except (OSError, subprocess.SubprocessError):
            return ""
        return done.stdout.strip() if done.returncode == 0 else ""

    commit = git("rev-parse", "--short", "HEAD")
    if not commit:
        return ""
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", *folders)
    return f" (git {commit}{', uncommitted changes' if dirty else ''})"


@cache
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else what :mod:`platform` says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"
