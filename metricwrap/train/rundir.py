"""The run directory: resolved spec, metrics.csv, TensorBoard events, checkpoints, policy.

RUN/spec.yaml        the resolved spec (every default filled in); --resume reloads it
RUN/metrics.csv      one row per outer iteration; never a torn row
RUN/tb/              TensorBoard events
RUN/checkpoint.pt    the last good checkpoint (atomic)
RUN/policy.pt        the final policy
RUN/log.txt          a readable log, including why a run stopped
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path
from typing import Any

from ..spec import Spec


class MetricsLog:
    """Append-only CSV; each row is one ``write`` of a whole line, fsynced.

    Columns are the given ones, then every new key a row brings, in order of first appearance:
    a key no earlier row had extends the header (the file is rewritten atomically, earlier rows
    padded with empty cells), so every stat a method or backend returns reaches the file. A
    resumed run reads its columns back from the file's header.
    """

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, list(columns)
        if not path.exists() or path.stat().st_size == 0:
            self._write_raw(",".join(self.columns) + "\n", mode="w")
            return
        header = path.read_text().split("\n", 1)[0]
        existing = next(csv.reader([header])) if header else []
        missing = [c for c in self.columns if c not in existing]
        self.columns = existing
        if missing:
            self._extend(missing)

    def append(self, row: dict[str, Any]) -> None:
        new = [k for k in row if k not in self.columns]
        if new:
            self._extend(new)
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            ["" if row.get(c) is None else _fmt(row[c]) for c in self.columns]
        )
        self._write_raw(buf.getvalue())

    def _extend(self, new: list[str]) -> None:
        """Add columns: rewrite the header, pad the complete rows (a torn last line is
        dropped)."""
        lines = self.path.read_text().split("\n")[:-1]
        self.columns = self.columns + new
        pad = "," * len(new)
        rows = [line + pad for line in lines[1:] if line]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("\n".join([",".join(self.columns), *rows]) + "\n")
        os.replace(tmp, self.path)

    def _write_raw(self, text: str, mode: str = "a") -> None:
        with open(self.path, mode) as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())

    def truncate_after(self, iteration: int) -> None:
        """Keep the header and rows with ``iteration ≤ iteration`` (and no torn last line)."""
        text = self.path.read_text()
        lines = text.split("\n")
        complete = lines[:-1]  # the part after the last newline is torn or empty
        header, rows = complete[0], complete[1:]
        kept = [r for r in rows if r and int(r.split(",", 1)[0]) <= iteration]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("\n".join([header, *kept]) + "\n")
        os.replace(tmp, self.path)

    def read(self) -> list[dict[str, str]]:
        with open(self.path) as fh:
            return list(csv.DictReader(fh))


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


class RunDir:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self._tb = None

    spec_file = property(lambda self: self.path / "spec.yaml")
    metrics_file = property(lambda self: self.path / "metrics.csv")
    checkpoint_file = property(lambda self: self.path / "checkpoint.pt")
    policy_file = property(lambda self: self.path / "policy.pt")
    log_file = property(lambda self: self.path / "log.txt")

    @staticmethod
    def default_path(spec: Spec, seed: int) -> Path:
        name = spec.name or (Path(spec.source.file).stem if spec.source else "run")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        return Path(spec.train.out) / str(name) / f"{spec.train.method}-s{seed}-{stamp}"

    def write_spec(self, spec: Spec, seed: int) -> None:
        """The resolved spec, with the seed this run uses, so that --resume needs nothing else."""
        from ruamel.yaml import YAML

        y = YAML()
        y.default_flow_style = False
        buf = io.StringIO()
        doc = json.loads(spec.model_dump_json())
        doc["train"]["seed"] = seed
        y.dump(doc, buf)
        tmp = self.spec_file.with_name(".spec.yaml.tmp")
        tmp.write_text(buf.getvalue())
        os.replace(tmp, self.spec_file)

    def log(self, message: str) -> None:
        with open(self.log_file, "a") as fh:
            fh.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")

    def tensorboard(self, purge_step: int | None = None):
        if self._tb is None:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.path / "tb"), purge_step=purge_step)
        return self._tb

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None
