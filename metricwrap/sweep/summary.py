"""Aggregate a sweep: one row per configuration with the final metric's mean ± standard error
over seeds, written as ``summary.csv`` / ``summary.json``, printed with rich, and drawn as
learning curves (``curves.png``).

Each finished trial leaves ``outcome.json`` in its run directory (written atomically after
training): the sweep's "completed" marker, and what the summary is rebuilt from.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

OUTCOME_FILE = "outcome.json"
DONE, FAILED, INTERRUPTED = "done", "failed", "interrupted"


@dataclass
class TrialOutcome:
    """What became of one trial. ``final`` is the metric of the last evaluation (as
    :func:`metricwrap.train.train` returns it); ``objective`` the mean of the last ``k``
    evaluations (less noisy; what ``metricwrap tune`` maximises)."""

    label: str
    seed: int
    run_dir: str
    status: str
    overrides: dict[str, Any] = field(default_factory=dict)
    final: float | None = None
    objective: float | None = None
    env_steps: int | None = None
    error: str | None = None

    def save(self) -> None:
        path = Path(self.run_dir) / OUTCOME_FILE
        tmp = path.with_name(f".{OUTCOME_FILE}.tmp")
        tmp.write_text(json.dumps(asdict(self), indent=2) + "\n")
        os.replace(tmp, path)

    @classmethod
    def load(cls, run_dir: str | Path) -> TrialOutcome | None:
        """The outcome a trial left in ``run_dir`` (None if it left none), its ``run_dir`` the
        folder it was read from: a sweep folder moved or cloned elsewhere keeps its trials,
        whatever path they were written at."""
        path = Path(run_dir) / OUTCOME_FILE
        try:
            return cls(**{**json.loads(path.read_text()), "run_dir": str(run_dir)})
        except (OSError, ValueError, TypeError):
            return None


def read_evaluations(run_dir: str | Path) -> list[float]:
    """The metric of every evaluated row of a run's metrics.csv, in order."""
    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        return []
    with open(path) as fh:
        return [float(row["metric"]) for row in csv.DictReader(fh) if row.get("metric")]


def objective_of(evaluations: list[float], last: int) -> float | None:
    """Mean of the last ``last`` evaluations: ``(1/k) Σ_{i > n−k} ρ_i``."""
    tail = evaluations[-last:]
    return float(np.mean(tail)) if tail else None


@dataclass
class ConfigSummary:
    """One configuration over its seeds."""

    label: str
    overrides: dict[str, Any]
    n: int  # seeds that finished
    mean: float | None  # mean final metric over them
    se: float | None  # standard error s/√n (None below two seeds)
    objective: float | None  # mean over seeds of the last-k objective
    failed: int  # seeds that stopped with an error
    errors: list[str]
    unfinished: int = 0  # seeds stopped at a checkpoint (a signal, a killed sweep): --resume


def summarize(outcomes: list[TrialOutcome]) -> list[ConfigSummary]:
    """Group by configuration (in order of first appearance) and aggregate the done seeds."""
    groups: dict[str, list[TrialOutcome]] = {}
    for o in outcomes:
        groups.setdefault(o.label, []).append(o)
    rows = []
    for label, group in groups.items():
        done = [o for o in group if o.status == DONE and o.final is not None]
        finals = np.array([o.final for o in done], dtype=float)
        objectives = [o.objective for o in done if o.objective is not None]
        # se = s / √n with the sample standard deviation s (ddof = 1)
        se = float(finals.std(ddof=1) / math.sqrt(len(finals))) if len(finals) > 1 else None
        errors = list(dict.fromkeys(o.error for o in group if o.status == FAILED and o.error))
        rows.append(
            ConfigSummary(
                label=label,
                overrides=group[0].overrides,
                n=len(done),
                mean=float(finals.mean()) if len(finals) else None,
                se=se,
                objective=float(np.mean(objectives)) if objectives else None,
                failed=sum(o.status == FAILED for o in group),
                errors=errors,
                unfinished=sum(o.status == INTERRUPTED for o in group),
            )
        )
    return rows


CSV_COLUMNS = [
    "label",
    "n",
    "mean",
    "se",
    "objective",
    "failed",
    "unfinished",
    "error",
    "overrides",
]


def write_summary(
    rows: list[ConfigSummary], outcomes: list[TrialOutcome], out: str | Path
) -> tuple[Path, Path]:
    """``out/summary.csv`` (one row per configuration) and ``out/summary.json`` (the same
    rows and every trial)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out / "summary.csv", out / "summary.json"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            w.writerow(
                [
                    r.label,
                    r.n,
                    _cell(r.mean),
                    _cell(r.se),
                    _cell(r.objective),
                    r.failed,
                    r.unfinished,
                    " | ".join(r.errors),
                    json.dumps(r.overrides),
                ]
            )
    json_path.write_text(
        json.dumps(
            {"configurations": [asdict(r) for r in rows], "trials": [asdict(o) for o in outcomes]},
            indent=2,
        )
        + "\n"
    )
    return csv_path, json_path


def print_summary(
    rows: list[ConfigSummary], console: Any, title: str = "sweep", last: int = 3
) -> None:
    from rich.table import Table

    table = Table(title=f"{title}: final metric over seeds (mean ± s.e.)")
    for name, justify in [
        ("configuration", "left"),
        ("n", "right"),
        ("mean", "right"),
        ("± s.e.", "right"),
        (f"mean of last {last} evals", "right"),
        ("failed", "right"),
        ("unfinished", "right"),
        ("error", "left"),
    ]:
        table.add_column(name, justify=justify, overflow="fold")
    best = max((r.mean for r in rows if r.mean is not None), default=None)
    for r in rows:
        style = "bold green" if best is not None and r.mean == best else None
        table.add_row(
            r.label,
            str(r.n),
            _show(r.mean),
            _show(r.se),
            _show(r.objective),
            str(r.failed) if r.failed else "",
            str(r.unfinished) if r.unfinished else "",
            "; ".join(r.errors),
            style=style,
        )
    console.print(table)


def plot_curves(
    outcomes: list[TrialOutcome], out: str | Path, title: str | None = None
) -> Path | None:
    """Learning curves of every done trial, one curve per configuration, to ``out``."""
    from ..plot import plot_runs

    runs = {
        Path(o.run_dir): o.label
        for o in outcomes
        if o.status == DONE and read_evaluations(o.run_dir)
    }
    if not runs:
        return None
    out = Path(out)
    plot_runs(list(runs), out, title, labels=runs)
    return out


def _cell(v: float | None) -> str:
    return "" if v is None else repr(v)


def _show(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"
