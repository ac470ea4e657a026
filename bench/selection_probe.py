"""Where metricwrap's default selection costs HalfCheetah its progress (issue 13): one
``outer`` field at a time away from the default, under ``reward.decompose: auto`` (ν is the
discounted return, so every arm trains on the exact reward and only the selection machinery
differs), then a results table.

    .venv/bin/python -m bench.selection_probe                # run (or resume) the arms, aggregate
    .venv/bin/python -m bench.selection_probe --only cand1   # one arm (two drivers, two cores)
    .venv/bin/python -m bench.selection_probe --aggregate

The arms, each differing from the default in the one field named:

- ``default``: the race of 8 candidates within 20 % of the steps, each candidate updated on a
  random half-window of the last training rollout, the winner's episodes reused;
- ``cand1``: ``outer.candidates=1`` — the one candidate update is kept every iteration, no race
  and no selection steps (isolates the extra update on already-used data);
- ``cand0``: ``outer.candidates=0`` — no candidates at all: PPO on the exact reward, step for
  step (``tests/test_decompose.py`` pins that equality);
- ``noreuse``: ``outer.selection_reuse=false`` — the race as the default runs it, its episodes
  collected for the choice only.

Each run is ``metricwrap train specs/halfcheetah.yaml`` under
``bench/runs/selection_probe/<arm>-<budget>/seed<k>`` (resumed when interrupted; the commit,
date and machine each run started at go to the arm's ``provenance.jsonl``), every arm at one
commit (the ``default`` arm re-runs ``bench/runs/reproduce/halfcheetah-lr4gpm-default-auto-300k``'s
settings at it). Every env step is counted (training, selection; no random fill: nothing is
learned).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
from pathlib import Path

from bench.compare import ROOT, final_metrics, header, mean_se, one_experiment, plot_grouped
from bench.reproduce import budget, default_selection_sets, record_start

SPEC = "specs/halfcheetah.yaml"
OUT = ROOT / "bench/runs/selection_probe"
RESULT = ROOT / "bench/results/selection_probe_halfcheetah.md"
CURVES = RESULT.with_suffix(".png")
BASE = (*default_selection_sets(), "reward.decompose=auto")
ARMS = {
    "default": ("metricwrap default (race, half-window candidates, reuse)", ()),
    "cand1": ("outer.candidates=1 (the half-window update kept, no race)", ("outer.candidates=1",)),
    "cand0": ("outer.candidates=0 (PPO on the exact reward)", ("outer.candidates=0",)),
    "noreuse": ("outer.selection_reuse=false (the race, episodes not reused)",
                ("outer.selection_reuse=false",)),
}  # fmt: skip


def run_dir(arm: str, seed: int, steps: int) -> Path:
    return OUT / f"{arm}-{budget(steps)}" / f"seed{seed}"


def reached(run: Path) -> int:
    """Env steps at the run's last metrics row (0 when it has none)."""
    if not (run / "metrics.csv").exists():
        return 0
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    return int(rows[-1]["env_steps"]) if rows else 0


def train(arm: str, seed: int, steps: int) -> None:
    run = run_dir(arm, seed, steps)
    if reached(run) >= steps:
        return
    cmd = [str(ROOT / ".venv/bin/metricwrap"), "train", SPEC, "--no-progress"]
    if (run / "checkpoint.pt").exists():  # the run's recorded spec holds its settings
        cmd += ["--resume", str(run)]
    else:
        cmd += ["--seed", str(seed), "--out", str(run)]
        for s in (*BASE, *ARMS[arm][1], f"train.total_steps={steps}"):
            cmd += ["--set", s]
    record_start(run.parent, cmd)
    subprocess.run(cmd, cwd=ROOT, check=True)


def row(run: Path) -> dict[str, str]:
    with open(run / "metrics.csv") as fh:
        return [r for r in csv.DictReader(fh) if r["metric"]][-1]


def aggregate(seeds: list[int], steps: int) -> list[str]:
    rows = [
        "| arm | seeds done | final metric (mean ± s.e.) | last 3 | per seed (final) | "
        "train | select (reused) | selection share |",
        "|---|---:|---:|---:|---|---:|---:|---:|",
    ]
    grouped = {}
    for arm, (label, _) in ARMS.items():
        done = [run_dir(arm, s, steps) for s in seeds if reached(run_dir(arm, s, steps)) >= steps]
        partial = [
            f"seed {s} at {reached(run_dir(arm, s, steps)):,}"
            for s in seeds
            if 0 < reached(run_dir(arm, s, steps)) < steps
        ]
        more = f" (unfinished: {'; '.join(partial)})" if partial else ""
        if not done:
            rows.append(f"| {label} | 0{more} | – | – | – | – | – | – |")
            continue
        grouped[label] = one_experiment(done)
        last = [row(r) for r in done]
        final = mean_se([float(r["metric"]) for r in last])
        last3 = mean_se([final_metrics(r, last=3) for r in done])
        per_seed = ", ".join(f"{float(r['metric']):.0f}" for r in last)
        train_steps = mean_se([int(r["steps/train"]) for r in last])[0]
        select = mean_se([int(r["steps/select"]) for r in last])[0]
        reused = mean_se([float(r.get("steps/select_reused") or 0) for r in last])[0]
        share = select / mean_se([int(r["env_steps"]) for r in last])[0]
        rows.append(
            f"| {label} | {len(done)}{more} | {final[0]:.0f} ± {final[1]:.0f} | "
            f"{last3[0]:.0f} ± {last3[1]:.0f} | {per_seed} | {train_steps:,.0f} | "
            f"{select:,.0f} ({reused:,.0f}) | {share:.1%} |"
        )
    if grouped:
        plot_grouped(grouped, CURVES, f"HalfCheetah, decompose: auto, {steps:,} env steps")
    return rows + ["", f"![curves]({CURVES.name})"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seeds", default="1,2", help="comma-separated seeds")
    parser.add_argument("--aggregate", action="store_true", help="only write the table")
    parser.add_argument("--only", choices=sorted(ARMS), help="run this arm only")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    if not args.aggregate:
        for arm in [args.only] if args.only else ARMS:
            for seed in seeds:
                train(arm, seed, args.steps)
    lines = header(
        f"HalfCheetah: what metricwrap's default selection costs, decompose: auto, "
        f"{args.steps:,} env steps",
        f"python -m bench.selection_probe --steps {args.steps} --seeds {args.seeds}",
    )
    RESULT.write_text("\n".join(lines + aggregate(seeds, args.steps)) + "\n")
    print(RESULT.read_text())


if __name__ == "__main__":
    main()
