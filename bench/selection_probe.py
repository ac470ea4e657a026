"""What metricwrap's default selection costs or gives a MuJoCo env (issue 13): one field at a
time away from the default (the selection's, or the reward fit's loss), then a results table.
Under ``reward.decompose: auto`` (the default here: ν is the discounted return, so every arm
trains on the exact reward) only the selection machinery differs between the arms;
``--decompose learned`` runs them as the "metricwrap default" column does.

    .venv/bin/python -m bench.selection_probe                # HalfCheetah, auto, seeds 1-2
    .venv/bin/python -m bench.selection_probe --only cand1   # one arm (two drivers, two cores)
    .venv/bin/python -m bench.selection_probe --env hopper --decompose learned --seeds 0,1,2 \
        --arms default,noreuse
    .venv/bin/python -m bench.selection_probe --env reacher --decompose learned --seeds 0,1 \
        --arms default,rrd --only rrd
    .venv/bin/python -m bench.selection_probe --aggregate

The arms, each differing from the default in the one field named:

- ``default``: the race of 8 candidates within 20 % of the steps, each candidate updated on a
  random half-window of the last training rollout, the winner's episodes reused;
- ``cand1``: ``outer.candidates=1`` — the one candidate update is kept every iteration, no race
  and no selection steps (isolates the extra update on already-used data);
- ``cand0``: ``outer.candidates=0`` — no candidates at all: PPO on the exact reward, step for
  step (``tests/test_decompose.py`` pins that equality);
- ``noreuse``: ``outer.selection_reuse=false`` — the race as the default runs it, its episodes
  collected for the choice only;
- ``rrd``: ``reward.fit_loss=rrd`` — randomized return decomposition (Ren et al. 2022) beside the
  paper's set loss in every reward fit; it differs from ``default`` only under
  ``--decompose learned`` (under ``auto`` a fully decomposable ν fits nothing).

Each run is ``metricwrap train specs/<env>.yaml`` under
``bench/runs/selection_probe/<env>-<decompose>-<arm>-<budget>/seed<k>`` (resumed when
interrupted; the commit, date and machine each run started at go to the arm's
``provenance.jsonl``), the arms of one table at one commit. Every env step is counted: the
random fill (none under ``auto``: nothing is learned), training and selection.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.compare import (
    ROOT,
    final_metrics,
    finished,
    header,
    mean_se,
    one_experiment,
    plot_grouped,
)
from bench.reproduce import budget, default_selection_sets, record_start

OUT = ROOT / "bench/runs/selection_probe"
RESULTS = ROOT / "bench/results"
ARMS = {
    "default": ("metricwrap default (race, half-window candidates, reuse)", ()),
    "cand1": ("outer.candidates=1 (the half-window update kept, no race)", ("outer.candidates=1",)),
    "cand0": ("outer.candidates=0 (PPO on the exact reward)", ("outer.candidates=0",)),
    "noreuse": ("outer.selection_reuse=false (the race, episodes not reused)",
                ("outer.selection_reuse=false",)),
    "rrd": ("reward.fit_loss=rrd (RRD beside the set loss)", ("reward.fit_loss=rrd",)),
}  # fmt: skip


@dataclass(frozen=True)
class Probe:
    env: str
    decompose: str
    steps: int

    def run_dir(self, arm: str, seed: int) -> Path:
        return OUT / f"{self.env}-{self.decompose}-{arm}-{budget(self.steps)}" / f"seed{seed}"

    def sets(self, arm: str) -> tuple[str, ...]:
        """The arm's ``--set`` values: metricwrap's default selection, ``reward.decompose``,
        the arm's one field, the budget."""
        given = (*default_selection_sets(), f"reward.decompose={self.decompose}", *ARMS[arm][1])
        keyed = dict(s.split("=", 1) for s in given)  # the arm's field replaces the default's
        return (*(f"{k}={v}" for k, v in keyed.items()), f"train.total_steps={self.steps}")

    @property
    def result(self) -> Path:
        return RESULTS / f"selection_probe_{self.env}_{self.decompose}.md"


def reached(run: Path) -> int:
    """Env steps at an unfinished run's last metrics row (0 when it has none)."""
    if not (run / "metrics.csv").exists():
        return 0
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    return int(rows[-1]["env_steps"]) if rows else 0


def train(probe: Probe, arm: str, seed: int) -> None:
    run = probe.run_dir(arm, seed)
    if finished(run):
        return
    spec = f"specs/{probe.env}.yaml"
    cmd = [str(ROOT / ".venv/bin/metricwrap"), "train", spec, "--no-progress"]
    if (run / "checkpoint.pt").exists():  # the run's recorded spec holds its settings
        cmd += ["--resume", str(run)]
    else:
        cmd += ["--seed", str(seed), "--out", str(run)]
        for s in probe.sets(arm):
            cmd += ["--set", s]
    record_start(run.parent, cmd)
    subprocess.run(cmd, cwd=ROOT, check=True)


def row(run: Path) -> dict[str, str]:
    with open(run / "metrics.csv") as fh:
        return [r for r in csv.DictReader(fh) if r["metric"]][-1]


def heldout(run: Path, last: int = 10) -> float | None:
    """The reward fit's error on held-out sets, the mean of the run's last ``last`` fits (None
    where nothing is learned)."""
    with open(run / "metrics.csv") as fh:
        errors = [float(r["reward/heldout"]) for r in csv.DictReader(fh) if r.get("reward/heldout")]
    return float(np.mean(errors[-last:])) if errors else None


def aggregate(probe: Probe, arms: list[str], seeds: list[int]) -> list[str]:
    rows = [
        "| arm | seeds done | final metric (mean ± s.e.) | last 3 | per seed (final) | "
        "random fill | train | select (reused) | selection share | held-out fit error |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    grouped = {}
    for arm in arms:
        label, runs = ARMS[arm][0], {s: probe.run_dir(arm, s) for s in seeds}
        done = [run for run in runs.values() if finished(run)]
        partial = [
            f"seed {s} at {reached(run):,}"
            for s, run in runs.items()
            if not finished(run) and reached(run)
        ]
        more = f" (unfinished: {'; '.join(partial)})" if partial else ""
        if not done:
            rows.append(f"| {label} | 0{more} | – | – | – | – | – | – | – | – |")
            continue
        grouped[label] = one_experiment(done)
        last = [row(r) for r in done]
        final = mean_se([float(r["metric"]) for r in last])
        last3 = mean_se([final_metrics(r, last=3) for r in done])
        d = 1 if abs(final[0]) >= 100 else 3  # Reacher's scores need more digits than HalfCheetah's
        per_seed = ", ".join(f"{float(r['metric']):.{d}f}" for r in last)
        errors = [e for e in map(heldout, done) if e is not None]
        fit = f"{np.mean(errors):.4f}" if errors else "–"
        fill, train_steps, select, reused, total = (
            float(np.mean([float(r.get(k) or 0) for r in last]))
            for k in ("steps/random", "steps/train", "steps/select", "steps/select_reused",
                      "env_steps")
        )  # fmt: skip
        share = select / total
        rows.append(
            f"| {label} | {len(done)}{more} | {final[0]:.{d}f} ± {final[1]:.{d}f} | "
            f"{last3[0]:.{d}f} ± {last3[1]:.{d}f} | {per_seed} | {fill:,.0f} | "
            f"{train_steps:,.0f} | {select:,.0f} ({reused:,.0f}) | {share:.1%} | {fit} |"
        )
    curves = probe.result.with_suffix(".png")
    if grouped:
        title = f"{probe.env}, decompose: {probe.decompose}, {probe.steps:,} env steps"
        plot_grouped(grouped, curves, title)
    return rows + ["", f"![curves]({curves.name})"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="halfcheetah", help="specs/<env>.yaml")
    parser.add_argument("--decompose", choices=("auto", "learned"), default="auto")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seeds", default="1,2", help="comma-separated seeds")
    parser.add_argument(
        "--arms",
        help="comma-separated arms (default: all; under auto all but rrd, which fits nothing)",
    )
    parser.add_argument("--aggregate", action="store_true", help="only write the table")
    parser.add_argument("--only", choices=sorted(ARMS), help="run this arm only")
    args = parser.parse_args()
    probe = Probe(args.env, args.decompose, args.steps)
    if not (ROOT / f"specs/{args.env}.yaml").exists():
        found = ", ".join(sorted(p.stem for p in (ROOT / "specs").glob("*.yaml")))
        raise SystemExit(f"--env: no specs/{args.env}.yaml (there are: {found})")
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.arms is None:
        args.arms = ",".join(a for a in ARMS if a != "rrd" or args.decompose == "learned")
    arms = args.arms.split(",")
    unknown = sorted(set(arms) - set(ARMS))
    if unknown:
        raise SystemExit(f"--arms: no arm {', '.join(unknown)} ({', '.join(ARMS)})")
    if not args.aggregate:
        for arm in [args.only] if args.only else arms:
            for seed in seeds:
                train(probe, arm, seed)
    lines = header(
        f"{args.env}: what metricwrap's default selection costs, decompose: {args.decompose}, "
        f"{args.steps:,} env steps",
        f"python -m bench.selection_probe --env {args.env} --decompose {args.decompose} "
        f"--steps {args.steps} --seeds {args.seeds} --arms {args.arms}",
    )
    probe.result.write_text("\n".join(lines + aggregate(probe, arms, seeds)) + "\n")
    print(probe.result.read_text())


if __name__ == "__main__":
    main()
