"""The checks a spec's names and small values pass before they are used: printable text, env
ids, run names and output folders, module paths, thread and layer counts. Each raises
ValueError with what is expected, which the spec models report at the field.
"""

from __future__ import annotations

import os
import re
import unicodedata

MAX_WIDTH = 8192  # one hidden layer


def printable(text: str) -> str:
    bad = next((c for c in text if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp")), None)
    if bad is not None:
        raise ValueError(f"must not contain the control character {bad!r}")
    return text


def env_id(text: str) -> str:
    printable(text)
    if text.count(":") > 1:
        raise ValueError("an env id has at most one ':' ('package.module:Env-v0')")
    return text


def run_name(text: str) -> str:
    printable(text)
    if "/" in text or "\\" in text or text in (".", "..") or not text.strip():
        raise ValueError(
            "a run name becomes a folder under train.out: no '/' or '\\', not '.' or '..'"
        )
    return text


def threads(n: int) -> int:
    cores = os.cpu_count() or 1
    if n > cores:
        raise ValueError(f"this machine has {cores} cores; torch_threads must be ≤ {cores}")
    return n


def hidden_sizes(sizes: list[int]) -> list[int]:
    bad = next((n for n in sizes if not 1 <= n <= MAX_WIDTH), None)
    if bad is not None:
        raise ValueError(f"a hidden layer has 1 to {MAX_WIDTH} units; got {bad}")
    return sizes


MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def module(text: str) -> str:
    if not MODULE.match(text):
        raise ValueError(
            "must be a module name (ASCII dotted identifiers), e.g. my_package.metrics"
        )
    return text


#: the kernel's and devices' file systems: nothing a run writes belongs there
SYSTEM_FOLDERS = ("/proc", "/sys", "/dev")


def out_folder(text: str) -> str:
    """``train.out``: a folder a run directory can be made in (not under /proc, /sys, /dev)."""
    printable(text)
    where = os.path.realpath(os.path.expanduser(text))
    if any(where == f or where.startswith(f + "/") for f in SYSTEM_FOLDERS):
        raise ValueError(f"a run directory cannot be made under {where}: choose another folder")
    return text
