"""The SMARTS loop: `lr4gpm` on the DAI-2020 competition metric vs PPO on SMARTS's default
reward (distance driven) and PPO on the two engineered rewards RG1/RG2 of the driving loop, at
equal total env steps (every step counted), through `metricwrap train`.

    METRICWRAP_CACHE_DIR=... nice .venv/bin/python -m bench.smarts_compare --seeds 3 --steps 8000
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.compare import ROOT, Method, finished, header, plot_grouped, run_matrix, table


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=8_000)
    ap.add_argument("--out", type=Path, default=ROOT / "bench/runs/smarts")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--eval-sets", type=int, default=3)
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="start no run: tabulate the finished ones and say which are not",
    )
    args = ap.parse_args()
    # Fewer evaluation sets than the specs' 5, for every method alike: a driving policy's
    # evaluation episodes run up to 600 steps at tens of steps/s.
    sets = (f"train.eval_sets={args.eval_sets}",)
    methods = [
        Method("lr4gpm", "specs/smarts.yaml", sets),
        Method("ppo_default_reward", "specs/smarts_default_reward.yaml", sets),
        Method("ppo_rg1", "specs/smarts_rg1.yaml", sets),
        Method("ppo_rg2", "specs/smarts_rg2.yaml", sets),
    ]
    seeds = list(range(args.seeds))
    missing = []
    if args.report_only:
        grouped = {}
        for m in methods:
            for seed in seeds:
                run = args.out / m.label / f"seed{seed}"
                if finished(run):
                    grouped.setdefault(m.label, []).append(run)
                else:
                    missing.append(f"{m.label} seed {seed}")
    else:
        grouped = run_matrix(methods, seeds, args.steps, args.out, args.workers)
    plot = ROOT / "bench/results/smarts_comparison.png"
    plot_grouped(grouped, plot, "SMARTS loop: DAI-2020 score")
    lines = header(
        "SMARTS loop: LR4GPM vs engineered-reward PPO vs default-reward PPO",
        f".venv/bin/python -m bench.smarts_compare --seeds {args.seeds} --steps {args.steps} "
        f"--eval-sets {args.eval_sets}",
    )
    lines += [
        "Metric: 0.4·A·(1 − B/B_max) + 0.1·(1 − C/W_road) + 0.5·D/L_route over sets of "
        f"n_η = 5 fresh episodes (mean over {args.eval_sets} sets); every env step the method "
        "used is counted. The env is metricwrap/SmartsLoop-v0 (SMARTS 2.0.1, SUMO traffic, "
        "our 3-lane loop); the specs are the driving loop's with the env swapped "
        "(specs/smarts*.yaml).",
        "",
    ]
    lines += table(grouped)
    if missing:
        lines += ["", "Not finished (not in the table): " + ", ".join(missing)]
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / "bench/results/smarts_comparison.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
