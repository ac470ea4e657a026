"""reward.decompose on specs/reacher_fairness.yaml: `auto` vs `learned` vs PPO on the env's
summed reward, through `metricwrap sweep` (resumable), then a results table.

    .venv/bin/python -m bench.decompose_study            # run (or resume) the sweeps, aggregate
    .venv/bin/python -m bench.decompose_study --aggregate
    .venv/bin/python -m bench.decompose_study --only ppo   # one sweep (two drivers, two cores)

Each arm is one sweep folder under `bench/runs/reacher_fairness_decompose/` (one trial at a
time, `nice -n 10`; the commit, date and machine each sweep started at go to its
`provenance.jsonl`); the table is the final evaluation's ρ (mean ± s.e. over the seeds that
finished), with each arm's ν components and env steps by phase, every env step counted.
"""

from __future__ import annotations

import argparse
import csv
import subprocess

import numpy as np

from bench.compare import ROOT, final_metrics, header, mean_se, one_experiment, plot_grouped
from bench.reproduce import record_start

SPEC = "specs/reacher_fairness.yaml"
OUT = ROOT / "bench/runs/reacher_fairness_decompose"
RESULT = ROOT / "bench/results/reacher_fairness_decompose.md"
CURVES = RESULT.with_suffix(".png")
#: sweep folder → its fixed --set values (one value each: no grid, the trials' label is "base"),
#: one sweep per arm so that two drivers (`--only`) keep two cores busy
SWEEPS = {
    "auto": ["reward.decompose=auto"],
    "learned": ["reward.decompose=learned"],
    "ppo": ["train.method=ppo"],
}
ARMS = {
    "lr4gpm, decompose: auto": "auto",
    "lr4gpm, decompose: learned": "learned",
    "ppo (env's summed reward)": "ppo",
}


def sweep_command(name: str, steps: int, seeds: int, resume: bool) -> list[str]:
    out = OUT / f"{name}-{steps // 1000}k"
    cmd = ["nice", "-n", "10", str(ROOT / ".venv/bin/metricwrap"), "sweep", SPEC,
           "--seeds", str(seeds), "--max-concurrent", "1", "--num-cpus", "1",
           "--set", f"train.total_steps={steps}", "--out", str(out)]  # fmt: skip
    for s in SWEEPS[name]:
        cmd += ["--set", s]
    return cmd + (["--resume"] if resume else [])


def aggregate(steps: int) -> list[str]:
    """The table (final ρ and the mean of the last 3 evaluations, mean ± s.e. over the finished
    seeds; each arm's ν components and env steps by phase at its last row) and the learning
    curves (``reacher_fairness_decompose.png``); unfinished seeds are named with their last ρ."""
    rows = [
        "| arm | seeds done | final ρ (mean ± s.e.) | last 3 | per seed (final) | ν distance | "
        "ν control | env steps by phase (train / candidate / select / random) |",
        "|---|---:|---:|---:|---|---:|---:|---|",
    ]
    grouped = {}
    for arm, name in ARMS.items():
        runs = sorted((OUT / f"{name}-{steps // 1000}k" / "base").glob("seed*/metrics.csv"))
        done, finals, partial = [], [], []
        for path in runs:
            with open(path) as fh:
                last = [r for r in csv.DictReader(fh) if r["metric"]][-1]
            if int(last["env_steps"]) >= steps:
                done.append(path.parent)
                finals.append(last)
            else:
                at, rho = int(last["env_steps"]), float(last["metric"])
                partial.append(f"{path.parent.name} at {at:,}: ρ {rho:.3f}")
        more = f" (unfinished: {'; '.join(partial)})" if partial else ""
        if not finals:
            rows.append(f"| {arm} | 0{more} | – | – | – | – | – | – |")
            continue
        grouped[arm] = one_experiment(done)
        final = mean_se([float(r["metric"]) for r in finals])
        last3 = mean_se([final_metrics(r, last=3) for r in done])
        seeds = ", ".join(f"{float(r['metric']):.3f}" for r in finals)
        nu = {k: np.mean([float(r[f"nu/{k}"]) for r in finals]) for k in ("distance", "control")}
        phases = " / ".join(
            f"{np.mean([int(r[f'steps/{p}']) for r in finals]):,.0f}"
            for p in ("train", "candidate", "select", "random")
        )
        rows.append(
            f"| {arm} | {len(finals)}{more} | {final[0]:.3f} ± {final[1]:.3f} | "
            f"{last3[0]:.3f} ± {last3[1]:.3f} | {seeds} | {nu['distance']:.3f} | "
            f"{nu['control']:.3f} | {phases} |"
        )
    if grouped:
        plot_grouped(grouped, CURVES, f"Reacher fairness (GGF), {steps:,} env steps")
    return rows + ["", f"![curves]({CURVES.name})"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--aggregate", action="store_true", help="only write the table")
    parser.add_argument("--only", choices=sorted(SWEEPS), help="run this sweep only")
    args = parser.parse_args()
    if not args.aggregate:
        for name in [args.only] if args.only else SWEEPS:
            folder = OUT / f"{name}-{args.steps // 1000}k"
            cmd = sweep_command(name, args.steps, args.seeds, folder.exists())
            record_start(folder, cmd)
            subprocess.run(cmd, cwd=ROOT, check=True)
    lines = header(
        f"reward.decompose on Reacher fairness (GGF of two decomposable components), "
        f"{args.steps:,} env steps",
        f"python -m bench.decompose_study --steps {args.steps} --seeds {args.seeds}",
    )
    RESULT.write_text("\n".join(lines + aggregate(args.steps)) + "\n")
    print(RESULT.read_text())


if __name__ == "__main__":
    main()
