"""Shared machinery of the comparison benchmarks: run methods × seeds at equal total env steps
through `metricwrap train` (resumable: finished runs are kept, interrupted ones resumed),
then aggregate the run directories into a table and a learning-curve plot."""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# a run is finished when it has its policy.pt or its log says done (a clone has no policy.pt)
from metricwrap.train.rundir import is_finished as finished  # noqa: E402


@dataclass(frozen=True)
class Method:
    label: str  # also its runs' folder name
    spec: str
    sets: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if "/" in self.label:
            raise ValueError(f"method label {self.label!r}: a folder name, it cannot hold '/'")


def run_one(method: Method, seed: int, steps: int, out: Path) -> Path:
    run = out / method.label / f"seed{seed}"
    if finished(run):
        return run
    cmd = [str(ROOT / ".venv/bin/metricwrap"), "train", method.spec, "--no-progress"]
    if (run / "checkpoint.pt").exists():
        cmd += ["--resume", str(run)]
    else:
        cmd += ["--seed", str(seed), "--steps", str(steps), "--out", str(run)]
    for s in method.sets:
        cmd += ["--set", s]
    run.parent.mkdir(parents=True, exist_ok=True)
    with open(run.parent / f"seed{seed}.log", "a") as log:
        subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, check=True)
    return run


def run_matrix(
    methods: list[Method], seeds: list[int], steps: int, out: Path, workers: int = 2
) -> dict[str, list[Path]]:
    jobs = [(m, s) for s in seeds for m in methods]
    with ThreadPoolExecutor(workers) as pool:
        runs = list(pool.map(lambda job: run_one(job[0], job[1], steps, out), jobs))
    grouped: dict[str, list[Path]] = {}
    for (m, _), run in zip(jobs, runs):
        grouped.setdefault(m.label, []).append(run)
    return grouped


def curve(run: Path) -> list[tuple[int, float]]:
    """(env steps, metric) at each evaluation of a run."""
    with open(run / "metrics.csv") as fh:
        return [
            (int(r["env_steps"]), float(r["metric"])) for r in csv.DictReader(fh) if r["metric"]
        ]


def final_metrics(run: Path, last: int = 1) -> float:
    """Mean of the last ``last`` evaluated metrics of a run."""
    with open(run / "metrics.csv") as fh:
        vals = [float(r["metric"]) for r in csv.DictReader(fh) if r["metric"]]
    return float(np.mean(vals[-last:]))


def env_steps(run: Path) -> int:
    with open(run / "metrics.csv") as fh:
        return int(list(csv.DictReader(fh))[-1]["env_steps"])


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error over seeds (s.e. 0 for a single seed)."""
    v = np.asarray(values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def plot_grouped(
    grouped: dict[str, list[Path]],
    path: Path,
    title: str,
    references: dict[str, float] | None = None,
) -> None:
    """Every run's learning curve, labelled by its method, to ``path``."""
    from metricwrap.plot import plot_runs

    plot_runs(
        [r for runs in grouped.values() for r in runs],
        path,
        title,
        labels={r: label for label, runs in grouped.items() for r in runs},
        references=references,
    )


def one_experiment(runs: list[Path]) -> list[Path]:
    """The runs, once checked to be seeds of one experiment: their resolved specs agree on
    every key but ``train.seed`` and ``train.out`` (a field a run predates reads as what the
    code did before it, :data:`metricwrap.train.rundir.ABSENT_MEANS`). A table must never
    average two methods: a difference stops the aggregation, naming the runs and keys."""
    from metricwrap.train.rundir import changed_settings, completed, recorded_spec

    first = recorded_spec(runs[0]) if runs else {}
    for run in runs[1:]:
        changed = [k for k, _, _ in changed_settings(first, completed(recorded_spec(run)))]
        if changed:
            raise SystemExit(
                f"{runs[0]} and {run} ran with different settings ({', '.join(changed[:6])}): "
                "they are not seeds of one experiment — move one to its own folder"
            )
    return runs


def table(grouped: dict[str, list[Path]], last: int = 1) -> list[str]:
    lines = [
        "| method | final metric (mean ± s.e.) | s.d. | seeds | env steps (mean) |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, runs in grouped.items():
        v = np.array([final_metrics(r, last) for r in one_experiment(runs)])
        _, se = mean_se(v)
        sd = v.std(ddof=1) if len(v) > 1 else 0.0
        steps = int(np.mean([env_steps(r) for r in runs]))
        lines.append(f"| {label} | {v.mean():.4f} ± {se:.4f} | {sd:.4f} | {len(v)} | {steps:,} |")
    return lines


def header(title: str, command: str) -> list[str]:
    from bench.provenance import git_commit, machine

    return [
        f"# {title}",
        "",
        f"- command: `{command}`",
        f"- commit: {git_commit('agents', 'metrics', 'metricwrap', 'specs', 'bench/*.py')}",
        f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
        f"- machine: {machine()}",
        "",
    ]
