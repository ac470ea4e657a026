"""Where a benchmark number came from: the commit (and whether the measured code had
uncommitted changes), the machine, the software."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

from metricwrap.train.software import cpu_model  # the benches' machine line names the CPU

ROOT = Path(__file__).resolve().parents[1]


def git_commit(*paths: str) -> str:
    """Short HEAD, flagged when any of ``paths`` (the measured code) has uncommitted changes."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=False
        ).stdout.strip()

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    changed = (
        git("diff", "--name-only", "HEAD", "--", *paths)
        + "\n"
        + git("ls-files", "--others", "--exclude-standard", "--", *paths)
        if paths
        else ""
    )
    dirty = sorted({line for line in changed.splitlines() if line.strip()})
    return f"{commit} (with uncommitted changes in {', '.join(dirty)})" if dirty else commit


def machine() -> str:
    import numpy
    import torch

    return (
        f"{platform.node()}, {cpu_model()}, nproc={os.cpu_count()}, Python "
        f"{platform.python_version()}, numpy {numpy.__version__}, torch {torch.__version__}"
    )
