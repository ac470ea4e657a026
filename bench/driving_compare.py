"""The driving loop: `lr4gpm` on the DAI-2020 competition metric vs PPO on highway-env's default
reward, PPO on two engineered rewards (ours, in the competition teams' style), `single_reward`
and `reinforce`, at equal total env steps (every step counted).

    .venv/bin/python -m bench.driving_compare --seeds 3 --steps 100000
    .venv/bin/python -m bench.driving_compare --study defaults --seeds 3 --steps 300000

``--study paper`` (the default) is the paper's LR4GPM (`specs/driving_paper.yaml`: every component
learned, n_η fresh episodes per candidate); ``--study defaults`` is metricwrap's LR4GPM
(`specs/driving_hybrid.yaml`: time and distance exact, safe and lane learned, the candidates
raced within 20 % of the steps; `specs/driving.yaml`, the arm `lr4gpm_decomposed`: the same
with safe written as a sum too, so that only lane is learned) against the same baselines, in
its own run folder and results file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.compare import ROOT, Method, finished, header, plot_grouped, run_matrix, table
from bench.reproduce import shares


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--study", choices=["paper", "defaults"], default="paper")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--only",
        default=None,
        help="comma-separated method labels to run (the table still lists every method with a "
        "finished run in the folder, with its seed count)",
    )
    ap.add_argument("--aggregate", action="store_true", help="only tabulate the runs there")
    args = ap.parse_args()
    baselines = [
        Method("ppo_rg1", "specs/driving_rg1.yaml"),
        Method("ppo_rg2", "specs/driving_rg2.yaml"),
        Method("single_reward", "specs/driving_paper.yaml", ("train.method=single_reward",)),
        Method("reinforce", "specs/driving_paper.yaml", ("train.method=reinforce",)),
    ]
    if args.study == "paper":
        methods = [
            Method("lr4gpm", "specs/driving_paper.yaml"),
            Method("ppo_default_reward", "specs/driving_default_reward.yaml"),
            *baselines,
        ]
        out, stem = ROOT / "bench/runs/driving", "driving_comparison"
    else:
        methods = [
            Method("lr4gpm_hybrid", "specs/driving_hybrid.yaml"),
            Method("lr4gpm_decomposed", "specs/driving.yaml"),
            *baselines,
        ]
        out, stem = ROOT / f"bench/runs/driving-{args.steps // 1000}k", "driving_defaults"
    seeds, out = list(range(args.seeds)), args.out or out
    chosen = [m for m in methods if args.only is None or m.label in args.only.split(",")]
    chosen = [] if args.aggregate else chosen
    run_matrix(chosen, seeds, args.steps, out, args.workers)
    runs = {m.label: [out / m.label / f"seed{s}" for s in seeds] for m in methods}
    grouped = {label: ok for label, rs in runs.items() if (ok := [r for r in rs if finished(r)])}
    plot = ROOT / f"bench/results/{stem}.png"
    plot_grouped(grouped, plot, "Driving loop: DAI-2020 score")
    study = "" if args.study == "paper" else f" --study {args.study}"
    study += f" --only {args.only}" if args.only else ""
    study += " --aggregate" if args.aggregate else ""
    lines = header(
        "Driving loop: LR4GPM vs engineered-reward PPO vs single reward vs REINFORCE",
        f".venv/bin/python -m bench.driving_compare{study} --seeds {args.seeds} "
        f"--steps {args.steps}",
    )
    lines += [
        "Metric: 0.4·A·(1 − B/B_max) + 0.1·(1 − C/W_road) + 0.5·D/L_route over sets of "
        "n_η = 5 fresh episodes (mean over 5 sets); every env step the method used is "
        "counted. RG1/RG2 are our engineered rewards in the DAI-2020 teams' style "
        "(the teams' own are not public): see specs/driving_rg1.yaml, specs/driving_rg2.yaml.",
        "",
    ]
    lines += table(grouped)
    lines += ["", "The mean of each run's last three evaluations (the curves are noisy):", ""]
    lines += table(grouped, last=3)
    lines += ["", *step_shares(grouped), "", f"![curves]({plot.name})", ""]
    (ROOT / f"bench/results/{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def step_shares(grouped: dict[str, list[Path]]) -> list[str]:
    """Where each LR4GPM-family run's env steps went: the random fill and the selection
    (candidate rollouts and evaluations), and how much of the selection also trained."""
    lines = [
        "| method | random fill | selection | of which reused for training |",
        "|---|---:|---:|---:|",
    ]
    for label, runs in grouped.items():
        fill, select, reused = (np.mean(v) for v in zip(*(shares(r) for r in runs)))
        if fill or select:
            lines.append(f"| {label} | {fill:.1%} | {select:.1%} | {reused:.1%} |")
    return lines


if __name__ == "__main__":
    main()
