"""The run directory: resolved spec, metrics.csv, TensorBoard events, checkpoints, policy.

RUN/spec.yaml        the resolved spec (every default filled in); --resume reloads it
RUN/run.json         the manifest: the resolved spec the run started with, its seed, when,
                     and the software it started on (:func:`.software.software`)
RUN/metrics.csv      one row per outer iteration; never a torn row, never a repeated one
RUN/tb/              TensorBoard events
RUN/checkpoint.pt    the last checkpoint (atomic, with a checksum); checkpoint.pt.prev the one
                     before it, used when the last is damaged
RUN/policy.pt        the final policy
RUN/log.txt          a readable log, including why a run stopped and, at every start and
                     resume, the code it ran (metricwrap's version and git commit)
RUN/.lock            held (flock) by the one `train` writing the directory

Integrity (see :meth:`RunDir.begin`): spec.yaml and run.json are written before the trainer
is even built, so a run killed at any moment is either resumable or reported as never
started; on resume the spec (RUN/spec.yaml as it is now, with any ``--set``) must equal the one
the run started with except for the keys in :data:`RESUMABLE`; metrics.csv is cut back to the
checkpoint's iteration; a second `train` on the same directory is refused.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path
from typing import Any

from ..errors import RunError, UserError
from ..spec import Spec
from . import checkpoint
from .software import software

# The keys a resume may change: how far to go and how to run, never what is learned.
RESUMABLE = ("train.total_steps", "train.torch_threads", "train.out", "description")
MANIFEST_FORMAT = 1


class MetricsLog:
    """Append-only CSV; each row is one ``write`` of a whole line, fsynced.

    Columns are the given ones, then every new key a row brings, in order of first appearance:
    a key no earlier row had extends the header (the file is rewritten atomically, earlier rows
    padded with empty cells), so every stat a method or backend returns reaches the file. A
    resumed run reads its columns back from the file's header, whose first columns must be
    the given ones (else the file is another run's: a RunError).
    """

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, list(columns)
        if not path.exists() or path.stat().st_size == 0:
            self._write_raw(",".join(self.columns) + "\n", mode="w")
            return
        header = path.read_text().split("\n", 1)[0]
        existing = next(csv.reader([header])) if header else []
        if existing[: len(self.columns)] != self.columns:
            # the run's own columns (steps, the metric, its ν components) come first; stats
            # follow in the order they appeared
            raise RunError(
                f"{path} has other columns than this run writes (the metric changed?); "
                f"rows would not line up — start a new run directory"
            )
        self.columns = existing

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


def is_finished(path: Path) -> bool:
    """Whether ``path`` holds a finished run: its policy.pt, or a log.txt that says ``done:``
    (a copy without the heavy files, e.g. a run's log kept without its checkpoints). Creates
    nothing."""
    path = Path(path)
    if (path / "policy.pt").exists():
        return True
    try:
        lines = (path / "log.txt").read_text().splitlines()
    except (FileNotFoundError, NotADirectoryError):
        return False
    # "YYYY-MM-DD HH:MM:SS message"
    return any(line.split(" ", 2)[-1].startswith("done: ") for line in lines)


class RunDir:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self._tb = None
        self._lock: Any = None  # the open lock file while this process holds the directory

    spec_file = property(lambda self: self.path / "spec.yaml")
    metrics_file = property(lambda self: self.path / "metrics.csv")
    checkpoint_file = property(lambda self: self.path / "checkpoint.pt")
    policy_file = property(lambda self: self.path / "policy.pt")
    best_file = property(lambda self: self.path / "best.pt")
    log_file = property(lambda self: self.path / "log.txt")
    manifest_file = property(lambda self: self.path / "run.json")
    lock_file = property(lambda self: self.path / ".lock")

    @staticmethod
    def default_path(spec: Spec, seed: int, file: str = "<spec>") -> Path:
        """``train.out``/NAME/METHOD-sSEED-STAMP; NAME is ``name``, else the spec file's stem."""
        name = spec.name or (Path(file).stem if file != "<spec>" else "run")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        return Path(spec.train.out) / str(name) / f"{spec.train.method}-s{seed}-{stamp}"

    def write_spec(self, spec: Spec, seed: int) -> None:
        """The resolved spec, with the seed this run uses, so that --resume needs nothing else;
        then the manifest (run.json) holding the same resolved spec, to compare on resume."""
        from ruamel.yaml import YAML

        y = YAML()
        y.default_flow_style = False
        buf = io.StringIO()
        doc = resolved(spec, seed)
        y.dump(doc, buf)
        _write_atomic(self.spec_file, buf.getvalue())
        manifest = {
            "format": MANIFEST_FORMAT,
            "seed": seed,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "software": software(),
            "resolved": doc,
        }
        _write_atomic(self.manifest_file, json.dumps(manifest, indent=1) + "\n")

    def read_manifest(self) -> dict[str, Any] | None:
        try:
            return json.loads(self.manifest_file.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as err:
            raise RunError(f"{self.manifest_file} is unreadable ({err})") from None

    def begin(self, spec: Spec, seed: int, resume: bool) -> dict[str, Any] | None:
        """Take the directory for this process and return the state to resume (or None).

        - the lock: a second `train` on the directory is refused;
        - resume: the spec (with the seed the caller asks for) must match the manifest except
          for :data:`RESUMABLE`; the newest good checkpoint is used (checkpoint.pt, else
          checkpoint.pt.prev, each verified by its checksum);
        - a fresh start (no checkpoint): spec.yaml and run.json are written now, before the
          first env step, and a metrics.csv left by an earlier attempt is cleared (the same
          seed writes the same rows again: kept, they would be duplicated);
        - a fresh start over a directory that has a checkpoint is refused (use --resume), and
          so is any start without a checkpoint over a finished run (:meth:`finished`): its
          metrics.csv is the run's record, not an earlier attempt's.
        """
        self.lock()
        if resume:
            manifest = self.read_manifest()
            if manifest is not None:
                check_resumable(manifest["resolved"], resolved(spec, seed), self.path)
            if checkpoint.exists(self.checkpoint_file):
                try:
                    state, used, problems = checkpoint.load_latest(self.checkpoint_file)
                except checkpoint.DamagedCheckpoint as err:
                    raise RunError(
                        f"{err} — the run cannot be resumed; start it again without --resume "
                        f"(after removing {self.path}) or restore a copy"
                    ) from None
                for problem in problems:
                    self.log(f"skipped a damaged checkpoint: {problem}; resuming from {used}")
                return state
            if self.finished():
                raise UserError(
                    f"{self.path} holds a finished run without its checkpoint (checkpoint.pt), "
                    f"so it cannot be continued; its files are kept — choose another --out"
                )
            self.log("no checkpoint found: starting from scratch")
        elif checkpoint.exists(self.checkpoint_file):
            raise UserError(
                f"{self.path} already holds a run with a checkpoint; continue it with "
                f"--resume {self.path}, or choose another --out"
            )
        elif self.finished():
            raise UserError(
                f"{self.path} already holds a finished run; choose another --out, or remove "
                f"the directory to run it again"
            )
        if self.metrics_file.exists():
            self.metrics_file.unlink()
        self.write_spec(spec, seed)
        return None

    def finished(self) -> bool:
        """:func:`is_finished` of this directory."""
        return is_finished(self.path)

    def lock(self) -> None:
        """An exclusive, non-blocking lock on RUN/.lock for the life of this RunDir."""
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock (documented)
            return
        while True:
            fh = open(self.lock_file, "a+")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                fh.close()
                raise UserError(
                    f"{self.path} is in use by another metricwrap train ({holder}); wait for "
                    f"it to finish or choose another --out"
                ) from None
            # the holder before us removes the file as it unlocks: a lock on the file it
            # removed holds nothing, so take the one on the path
            try:
                if os.path.samestat(os.fstat(fh.fileno()), os.stat(self.lock_file)):
                    break
            except FileNotFoundError:
                pass
            fh.close()
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._lock = fh

    def unlock(self) -> None:
        """Release the directory: the lock file goes, then the lock (closing the file)."""
        if self._lock is not None:
            self.lock_file.unlink(missing_ok=True)
            self._lock.close()
            self._lock = None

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
        self.unlock()


def resolved(spec: Spec, seed: int) -> dict[str, Any]:
    """The resolved spec as plain JSON data, with the seed the run uses."""
    doc = json.loads(spec.model_dump_json())
    doc["train"]["seed"] = seed
    return doc


#: Fields added to the spec after runs were recorded without them, each with the value that
#: reproduces what the code did before the field existed. A recorded spec that lacks one is
#: read as if it held this value (:func:`completed`); any other absent key is a difference,
#: since what older code did in its place is not known.
ABSENT_MEANS: dict[str, Any] = {
    "code": [],
    "env.wrappers": [],
    "outer.selection_budget": None,  # n_η fresh episodes per candidate (Algorithm 1)
    "outer.selection_reuse": False,
    "outer.candidate_episodes": False,
    "reward.decompose": "learned",  # r_ψ learned every component, as in the paper
    "reward.fit_loss": "sets",
    "reward.rrd": {"subsequence": 32, "weight": 1.0},  # unread under fit_loss: sets
}


def recorded_spec(run_dir: Path | str) -> dict[str, Any]:
    """The resolved spec a run recorded (its ``spec.yaml``) as plain data; RunError naming
    the file when it is unreadable or not a mapping (a hand edit, a truncated copy)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    path = Path(run_dir) / "spec.yaml"
    try:
        doc = YAML(typ="safe").load(path.read_text())
    except (OSError, UnicodeDecodeError, YAMLError) as err:
        raise RunError(f"{path} is unreadable ({type(err).__name__}: {err})") from None
    if not isinstance(doc, dict):
        raise RunError(f"{path} does not hold a resolved spec (a mapping); it holds {doc!r:.60}")
    return doc


def completed(doc: dict[str, Any]) -> dict[str, Any]:
    """A recorded resolved spec with the fields it predates filled in from
    :data:`ABSENT_MEANS`, so that it compares with today's resolution of the same settings.

    Example:
        >>> completed({"reward": {"learning_rate": 0.01}})["reward"]["decompose"]
        'learned'
    """
    out = json.loads(json.dumps(doc))
    for key, value in ABSENT_MEANS.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {}) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf not in node:
            node[leaf] = json.loads(json.dumps(value))
    return out


def differences(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """Dotted keys where two resolved specs differ, with both values.

    Example:
        >>> differences({"train": {"seed": 0, "total_steps": 5}}, {"train": {"seed": 1,
        ...              "total_steps": 5}})
        [('train.seed', 0, 1)]
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[tuple[str, Any, Any]] = []
        for key in sorted(set(a) | set(b), key=str):
            out += differences(a.get(key), b.get(key), f"{prefix}{key}.")
        return out
    return [] if a == b else [(prefix.rstrip("."), a, b)]


def changed_settings(before: dict[str, Any], now: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """Where a recorded run's resolved spec (``before``, completed from :data:`ABSENT_MEANS`)
    and another resolution differ as experiments: every key but ``train.seed`` and
    ``train.out``, which differ between the seeds of one experiment.

    Example (a run recorded before ``reward.decompose`` existed learned its reward):
        >>> now = completed({"train": {"seed": 1, "out": "b"}, "reward": {"decompose": "auto"}})
        >>> changed_settings({"train": {"seed": 0, "out": "a"}, "reward": {}}, now)
        [('reward.decompose', 'learned', 'auto')]
    """
    ignored = ("train.seed", "train.out")
    return [d for d in differences(completed(before), now) if d[0] not in ignored]


def check_resumable(
    started: dict[str, Any], now: dict[str, Any], where: Path | str, what: str = ""
) -> None:
    """Refuse a resume whose spec differs from the one the run started with (UserError); a
    field the run predates counts as what the code did before it (:data:`ABSENT_MEANS`)."""
    changed = [d for d in differences(completed(started), now) if d[0] not in RESUMABLE]
    if not changed:
        return
    shown = ", ".join(f"{k} ({a!r} → {b!r})" for k, a, b in changed[:6])
    more = f" and {len(changed) - 6} more" if len(changed) > 6 else ""
    raise UserError(
        f"{where}: {what or 'the spec'} differs from the one the run started with at "
        f"{shown}{more}; a resume may change only {', '.join(RESUMABLE)} — start a new run "
        f"to change the rest"
    )


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
