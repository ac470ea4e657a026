"""Checkpoints that survive ``kill -9`` and say when they are damaged.

A checkpoint file is one header line ``metricwrap-checkpoint sha256=<hex> bytes=<n>`` followed
by the ``torch.save`` payload. It is written to a temporary file, fsynced, then renamed; the
checkpoint it replaces is kept as ``<name>.prev`` first, so a crash between the two renames, a
truncated file or a flipped bit still leaves one good checkpoint: :func:`load_latest` verifies
the checksum and falls back to the previous one.

They hold only tensors, numbers, strings, lists and dicts, so they load with
``torch.load(weights_only=True)``, which executes no code.

Example:
    >>> import tempfile, torch
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "checkpoint.pt"
    >>> save_atomic({"iteration": 1, "w": torch.zeros(2)}, path)
    >>> save_atomic({"iteration": 2, "w": torch.ones(2)}, path)
    >>> _ = path.write_bytes(path.read_bytes()[:-3])  # torn
    >>> state, used, problems = load_latest(path)
    >>> state["iteration"], used.name, problems[0].split(": ")[-1].startswith("truncated")
    (1, 'checkpoint.pt.prev', True)
"""

from __future__ import annotations

import hashlib
import io
import os
import re
from pathlib import Path
from typing import Any

import torch

from ..errors import RunError

MAGIC = b"metricwrap-checkpoint"
_HEADER = re.compile(rb"^metricwrap-checkpoint sha256=([0-9a-f]{64}) bytes=(\d+)\n")


class DamagedCheckpoint(RunError):
    """A checkpoint file that is missing, torn, altered or not a checkpoint."""


def previous(path: Path) -> Path:
    return path.with_name(path.name + ".prev")


def save_atomic(state: dict[str, Any], path: Path, keep_previous: bool = True) -> None:
    """Write ``state`` to ``path`` so that a crash leaves a good checkpoint: the new one, or
    the one it replaces (kept as ``<name>.prev``; without ``keep_previous`` a crash leaves the
    old file or the new one whole, never part of either)."""
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    header = b"%s sha256=%s bytes=%d\n" % (
        MAGIC,
        hashlib.sha256(payload).hexdigest().encode(),
        len(payload),
    )
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(header + payload)
        fh.flush()
        os.fsync(fh.fileno())
    if keep_previous and path.exists():
        os.replace(path, previous(path))
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def load(path: Path) -> dict[str, Any]:
    """The verified state in ``path``; raises DamagedCheckpoint naming what is wrong."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise DamagedCheckpoint(f"{path}: no such checkpoint") from None
    match = _HEADER.match(data)
    if match is None:
        if data.startswith(b"PK"):  # a checkpoint of an earlier version: a bare torch file
            return _torch_load(data, path)
        why = "empty" if not data else "not a metricwrap checkpoint"
        raise DamagedCheckpoint(f"{path}: {why}")
    payload = data[match.end() :]
    if len(payload) != int(match[2]):
        raise DamagedCheckpoint(f"{path}: truncated ({len(payload)} of {int(match[2])} bytes)")
    if hashlib.sha256(payload).hexdigest().encode() != match[1]:
        raise DamagedCheckpoint(f"{path}: checksum mismatch (the file was altered)")
    return _torch_load(payload, path)


def _torch_load(payload: bytes, path: Path) -> dict[str, Any]:
    try:
        return torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable payload is a damaged file
        raise DamagedCheckpoint(f"{path}: unreadable ({type(err).__name__})") from None


def load_latest(path: Path) -> tuple[dict[str, Any], Path, list[str]]:
    """The newest good checkpoint among ``path`` and ``<path>.prev``.

    Returns (state, the file used, what was wrong with the ones skipped). Raises
    DamagedCheckpoint listing both problems when neither is good.
    """
    problems: list[str] = []
    for candidate in (Path(path), previous(Path(path))):
        try:
            return load(candidate), candidate, problems
        except DamagedCheckpoint as err:
            problems.append(str(err))
    raise DamagedCheckpoint("no good checkpoint: " + "; ".join(problems))


def exists(path: Path) -> bool:
    """Whether ``path`` or its previous copy is on disk (good or not)."""
    return Path(path).exists() or previous(Path(path)).exists()
