"""The driving loop: `lr4gpm` on the DAI-2020 competition metric vs PPO on highway-env's default
reward, PPO on two engineered rewards (ours, in the competition teams' style), `single_reward`
and `reinforce`, at equal total env steps (every step counted).

    .venv/bin/python -m bench.driving_compare --seeds 3 --steps 100000
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.compare import ROOT, Method, header, plot_grouped, run_matrix, table


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--out", type=Path, default=ROOT / "bench/runs/driving")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    methods = [
        Method("lr4gpm", "specs/driving.yaml"),
        Method("ppo_default_reward", "specs/driving_default_reward.yaml"),
        Method("ppo_rg1", "specs/driving_rg1.yaml"),
        Method("ppo_rg2", "specs/driving_rg2.yaml"),
        Method("single_reward", "specs/driving.yaml", ("train.method=single_reward",)),
        Method("reinforce", "specs/driving.yaml", ("train.method=reinforce",)),
    ]
    grouped = run_matrix(methods, list(range(args.seeds)), args.steps, args.out, args.workers)
    plot = ROOT / "bench/results/driving_comparison.png"
    plot_grouped(grouped, plot, "Driving loop: DAI-2020 score")
    lines = header(
        "Driving loop: LR4GPM vs engineered-reward PPO vs single reward vs REINFORCE",
        f".venv/bin/python -m bench.driving_compare --seeds {args.seeds} --steps {args.steps}",
    )
    lines += [
        "Metric: 0.4·A·(1 − B/B_max) + 0.1·(1 − C/W_road) + 0.5·D/L_route over sets of "
        "n_η = 5 fresh episodes (mean over 5 sets); every env step the method used is "
        "counted. RG1/RG2 are our engineered rewards in the DAI-2020 teams' style "
        "(the teams' own are not public): see specs/driving_rg1.yaml, specs/driving_rg2.yaml.",
        "",
    ]
    lines += table(grouped)
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / "bench/results/driving_comparison.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
