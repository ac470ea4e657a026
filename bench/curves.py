"""Aggregated learning curves of the results pages, from the raw runs under ``bench/runs/``.

    .venv/bin/python -m bench.curves                      # every page whose runs are here
    .venv/bin/python -m bench.curves --page iroko_tuned_main

Raw runs are not committed; a page's bench command (its ``- command:`` line) writes them under
``bench/runs/``. This script reduces them to what a page's claim needs, one compact file per
page beside it, ``bench/results/<page>.curves.csv``, and ends the page with a section naming
that file and the run folders it was made from. One row per (arm, evaluation):

    arm, eval, env_steps, env_steps_min, env_steps_max, seeds, metric_mean, metric_se

``arm`` is the folder (under ``bench/runs/``) that holds an experiment's seeds, ``eval`` the
evaluation's index, ``env_steps`` the mean over seeds of the env steps at it and its range over
seeds (every step counted: random fill, training, candidates, selection; LR4GPM's seeds reach
an evaluation at different counts), ``seeds`` how many seeds reached it, and
the metric is the mean ± standard error over those seeds (s.e. empty for one seed). Seeds are
aligned by evaluation index, so a seed that stopped early drops out of the later rows.

Example:
    >>> import tempfile
    >>> root = Path(tempfile.mkdtemp())
    >>> for seed, values in ((0, ("1.0", "3.0")), (1, ("2.0", "5.0"))):
    ...     (root / "arm" / f"seed{seed}").mkdir(parents=True)
    ...     text = f"env_steps,metric\\n0,{values[0]}\\n10,\\n20,{values[1]}\\n"
    ...     _ = (root / "arm" / f"seed{seed}" / "metrics.csv").write_text(text)
    >>> [(r["arm"], r["eval"], r["env_steps"], r["seeds"], r["metric_mean"], r["metric_se"])
    ...  for r in aggregate(root, ["arm"])]
    [('arm', 0, 0, 2, '1.5', '0.5'), ('arm', 1, 20, 2, '4', '1')]

(a standard error of 1: the seeds' values 3 and 5 have s.d. √2, over √2 seeds)
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "bench/runs"
RESULTS = ROOT / "bench/results"
SEED = re.compile(r"seed\d+")
FIELDS = (
    "arm", "eval", "env_steps", "env_steps_min", "env_steps_max", "seeds", "metric_mean",
    "metric_se",
)  # fmt: skip

#: each results page (relative to bench/results, no suffix) → the run folders it reads
#: (globs relative to bench/runs)
PAGES: dict[str, tuple[str, ...]] = {
    "driving_comparison": ("driving",),
    "driving_defaults": ("driving-300k", "driving-probes"),
    "driving_tune_100k": ("driving_tune/lr4gpm-100k", "driving_tune/ppo_rg2-100k"),
    "driving_tune_confirm": ("driving_tune/confirm-300k",),
    "iroko_comparison": ("iroko",),
    "iroko_exact_probe": ("iroko_tuned/probes",),
    "iroko_tune": ("iroko_tune/metricwrap", "iroko_tune/ppo_engineered"),
    "iroko_tune_shared": ("iroko_tune/shared-200k/lr4gpm", "iroko_tune/shared-200k/ppo_engineered"),
    "iroko_tune_shared_confirm": ("iroko_tune/shared-200k/confirm",),
    "iroko_tuned_decompose": ("iroko_tuned/decompose-100k",),
    "iroko_tuned_distributions": ("iroko_tuned/distributions-40k",),
    "iroko_tuned_main": ("iroko_tuned/main-120k",),
    "iroko_tuned_omega": ("iroko_tuned/omega-120k",),
    "iroko_tuned_shared": ("iroko_tuned/shared-200k",),
    "reacher_fairness_decompose": ("reacher_fairness_decompose",),
    "reacher_learning": ("reacher",),
    "selection_probe_halfcheetah_auto": ("selection_probe/halfcheetah-auto-*",),
    "selection_probe_reacher_learned": ("selection_probe/reacher-learned-*",),
    "smarts_comparison": ("smarts",),
    "reproduce/ablation-all-60k": (
        "reproduce/driving-lr4gpm-60k",
        "reproduce/driving-no-*-60k",
        "reproduce/driving-diversity-*-60k",
    ),
    "reproduce/ablation-defaults-all-75k": ("reproduce/driving-defaults-*-75k",),
    "reproduce/ablation-diversity-all-75k": ("reproduce/driving-hybrid-*-75k",),
    "reproduce/estimators-driving-60k": (
        "reproduce/driving-lr4gpm-60k",
        "reproduce/driving-lr4gpm-paper-60k",
    ),
    "reproduce/estimators-iroko-100k": ("reproduce/iroko-lr4gpm-*100k",),
    "reproduce/estimators-iroko-lr3e-4-100k": ("reproduce/iroko-lr3e-4-*-100k",),
    "reproduce/estimators-reacher-200k": ("reproduce/reacher-polynomial-*-200k",),
    **{
        f"reproduce/mujoco-{env}-{budget}": (f"reproduce/{env}-*-{budget}",)
        for env in ("halfcheetah", "hopper", "reacher", "walker2d")
        for budget in ("300k", "1M")
    },
    "reproduce/mujoco-walker2d-500k": ("reproduce/walker2d-*-500k",),
}


def evaluations(run: Path) -> list[tuple[int, float]]:
    """(env steps, metric) at each evaluation of a run (rows with a metric)."""
    with open(run / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [(int(r["env_steps"]), float(r["metric"])) for r in rows if r["metric"]]


def arms(root: Path, globs: list[str]) -> dict[str, list[Path]]:
    """Arm (its folder relative to ``root``) → its runs: a run is a folder with a metrics.csv;
    a run named ``seed<k>`` belongs to its parent's arm, any other run is an arm of one."""
    grouped: dict[str, list[Path]] = {}
    for pattern in globs:
        for top in sorted(root.glob(pattern)):
            for csv_path in sorted(top.rglob("metrics.csv")):
                run = csv_path.parent
                arm = run.parent if SEED.fullmatch(run.name) else run
                runs = grouped.setdefault(arm.relative_to(root).as_posix(), [])
                if run not in runs:
                    runs.append(run)
    return grouped


def _num(x: float) -> str:
    return f"{x:.6g}"


def aggregate(root: Path, globs: list[str]) -> list[dict]:
    """One row per (arm, evaluation index): mean ± s.e. of the metric over the seeds there."""
    out = []
    for arm, runs in arms(root, globs).items():
        curves = [evaluations(r) for r in runs]
        for k in range(max((len(c) for c in curves), default=0)):
            at = [c[k] for c in curves if len(c) > k]
            steps = np.array([s for s, _ in at], dtype=float)
            v = np.array([m for _, m in at], dtype=float)
            se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else None
            out.append({
                "arm": arm,
                "eval": k,
                "env_steps": int(round(steps.mean())),
                "env_steps_min": int(steps.min()),
                "env_steps_max": int(steps.max()),
                "seeds": len(v),
                "metric_mean": _num(v.mean()),
                "metric_se": "" if se is None else _num(se),
            })  # fmt: skip
    return out


HEADING = "## Curves and raw runs"


def section(page: str) -> list[str]:
    """The page's closing section: where its curves are and how its raw runs come back."""
    name = Path(page).name
    folders = ", ".join(f"`bench/runs/{g}`" for g in PAGES[page])
    return [
        HEADING,
        "",
        f"Mean ± s.e. over seeds at each evaluation, every arm: [`{name}.curves.csv`]"
        f"({name}.curves.csv) (`python -m bench.curves --page {page}`). The raw runs are not "
        f"committed: the command above (without `--aggregate`) writes them under {folders}, "
        "resuming what is there.",
    ]


def write(page: str, root: Path = RUNS) -> Path | None:
    """Write ``bench/results/<page>.curves.csv`` from its runs and end the page with
    :func:`section`; None (nothing written) when none of its runs are here."""
    rows = aggregate(root, list(PAGES[page]))
    if not rows:
        return None
    path = RESULTS / f"{page}.curves.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    md = RESULTS / f"{page}.md"
    text = md.read_text().split(f"\n{HEADING}\n")[0].rstrip("\n")
    md.write_text(text + "\n\n" + "\n".join(section(page)) + "\n")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--page", action="append", choices=sorted(PAGES), help="default: every page")
    args = ap.parse_args()
    for page in args.page or sorted(PAGES):
        path = write(page)
        print(f"{page}: {path.relative_to(ROOT) if path else 'no runs under bench/runs/'}")


if __name__ == "__main__":
    main()
