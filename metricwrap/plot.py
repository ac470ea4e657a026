"""Learning curves across seeds: mean line, standard-error band (dark) and standard-deviation
band (light), as in the paper's figures, against total env steps (every step counted)."""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from .errors import UserError


def read_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, metric) of the evaluated rows of a run's metrics.csv."""
    path = Path(run) / "metrics.csv"
    if not path.exists():
        raise UserError(f"{run}: no metrics.csv")
    steps, values = [], []
    with open(path) as fh:
        for row in csv.DictReader(fh):
            if row.get("metric"):
                steps.append(float(row["env_steps"]))
                values.append(float(row["metric"]))
    return np.array(steps), np.array(values)


def label_of(run: Path) -> str:
    """Group runs by the folder above the run (``runs/<label>/<run>``) and their method."""
    name = Path(run).name
    method = name.split("-s")[0] if "-s" in name else name
    return f"{Path(run).parent.name}/{method}"


def aggregate(curves: list[tuple[np.ndarray, np.ndarray]], points: int = 50):
    """Interpolate every seed onto a common grid of env steps (up to the shortest run)."""
    end = min(s[-1] for s, _ in curves)
    grid = np.linspace(0, end, points)
    ys = np.stack([np.interp(grid, s, v) for s, v in curves])
    mean = ys.mean(0)
    sd = ys.std(0, ddof=1) if len(ys) > 1 else np.zeros_like(mean)
    se = sd / np.sqrt(len(ys))
    return grid, mean, se, sd


def plot_runs(
    runs: list[Path],
    out: Path,
    title: str | None = None,
    labels: dict[Path, str] | None = None,
    references: dict[str, float] | None = None,
) -> dict[str, dict[str, float]]:
    """Draw one curve per group of runs (and dashed lines for fixed ``references``, e.g.
    hand-made controllers); return the final mean ± se per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list] = defaultdict(list)
    for run in runs:
        s, v = read_curve(run)
        if len(s) == 0:
            raise UserError(f"{run}: metrics.csv has no evaluated rows yet")
        groups[(labels or {}).get(run) or label_of(run)].append((s, v))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    summary = {}
    for label, curves in sorted(groups.items()):
        grid, mean, se, sd = aggregate(curves)
        (line,) = ax.plot(grid, mean, label=f"{label} (n={len(curves)})")
        ax.fill_between(grid, mean - sd, mean + sd, color=line.get_color(), alpha=0.12)
        ax.fill_between(grid, mean - se, mean + se, color=line.get_color(), alpha=0.3)
        finals = np.array([v[-1] for _, v in curves])
        summary[label] = {
            "mean": float(finals.mean()),
            "n": len(finals),
            "se": float(finals.std(ddof=1) / np.sqrt(len(finals))) if len(finals) > 1 else 0.0,
        }
    for name, value in (references or {}).items():
        ax.axhline(value, linestyle="--", linewidth=1, color="gray")
        ax.annotate(name, (0, value), fontsize=7, color="dimgray", va="bottom")
    ax.set_xlabel("env steps (all steps the method used)")
    ax.set_ylabel("metric ρ(E[ν])")
    ax.set_title(title or "learning curves (mean, ± s.e. dark, ± s.d. light)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary
